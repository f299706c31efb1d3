"""A finished ``kgrl train`` folder, opened once: its config, task, knowledge, state choice and
metrics, and each of its policies with where it learned to put the pen down and lift it.

Drawing, evaluation, robustness and deploy take a :class:`RunFolder` (or the
:class:`LoadedPolicy` it gives) instead of reading the folder's files piecemeal. Opening
checks that the files belong together — the knowledge against ``config.json``, ``policy.npz``
and the networks against the knowledge and the digests ``metrics.json`` recorded — so a
folder mixed from two runs is refused by name, not drawn.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path
from typing import NamedTuple

import numpy as np

from kgrl.errors import RunFolderError
from kgrl.io import load_npz, read_json
from kgrl.task.line import LineConfig

FINAL = "final"
"""The sampled policy's name among a run's policies (``--style sampled``)."""


class Learned(NamedTuple):
    """Where a policy's drawing starts and ends, as its run learned them (never searched at
    drawing time): ``start`` the pen-down point (units), ``stop`` the policy steps after
    which the pen lifts (None: a run from before the stop was learned — its whole budget)."""

    start: np.ndarray
    stop: int | None


class LoadedPolicy(NamedTuple):
    """A run's policy with what drawing it needs."""

    task: object  # the run's kgrl.task.Task
    know: object  # its kgrl.knowledge.Knowledge, ``start`` = the policy's learned pen-down point
    policy: object  # a kgrl.task.policy.Policy, or a MemoryPolicy (the phase state)
    description: str  # e.g. "BC policy (fourier)"
    stop: int | None = None  # the learned stop: policy steps after which the pen lifts (None: older run)
    line: LineConfig = LineConfig()  # how its episode becomes its drawing (overlap, smoothing)


def digest(path: Path) -> str:
    """SHA-256 of a file (``metrics.json`` records the policy files' at training time)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class RunFolder:
    """A finished run folder (see the module docstring): :meth:`open` it, then
    :meth:`load` a policy.

    Attributes:
        path: the folder.
        config: its :class:`~kgrl.experiments.run.RunConfig` (any version, migrated).
        task: the :class:`~kgrl.task.Task` it was trained on.
        know: the :class:`~kgrl.knowledge.Knowledge` (``start``: the demonstrations' start).
        choice: the :class:`~kgrl.learn.rl_config.StateChoice` it learned with.
        metrics: ``metrics.json``.
    """

    def __init__(self, path, config, task, know, choice, metrics: dict):
        self.path, self.config, self.task, self.know = Path(path), config, task, know
        self.choice, self.metrics = choice, metrics

    @classmethod
    def open(cls, path: str | Path) -> RunFolder:
        from kgrl.experiments.run import CHOICE_FILE, check_knowledge, load_metrics, load_run_config, task_of
        from kgrl.knowledge.extract import Knowledge
        from kgrl.learn.rl_config import StateChoice, choose_state

        path = Path(path)
        cfg = load_run_config(path)
        metrics = load_metrics(path)
        know = Knowledge.load(path / "knowledge")
        check_knowledge(know, cfg, path / "knowledge")
        f = path / CHOICE_FILE
        if f.is_file():
            d = read_json(f)
            choice = StateChoice.from_dict(d, str(f)) if isinstance(d, dict) else None
            if choice is None:
                raise RunFolderError(f"{f}: expected an object (the state the run chose)")
        else:  # a run from before the record: the rule gives the same from the same knowledge
            choice = choose_state(cfg.rl, know)
        if choice.given != cfg.rl.state:
            raise RunFolderError(
                f"{f}: made for the state {choice.given!r}, but config.json gives {cfg.rl.state!r}: a folder "
                "mixed from two runs?"
            )
        if metrics.get("state", choice.state) != choice.state:
            raise RunFolderError(
                f"{path}/metrics.json: state {metrics.get('state')!r}, but the run chose {choice.state!r}"
            )
        return cls(path, cfg, task_of(cfg), know, choice, metrics)

    # -- what a policy learned -----------------------------------------------------------------
    def evaluation(self, which: str) -> dict:
        """``metrics.json``'s evaluation of policy ``which`` (a BC style, or :data:`FINAL`)."""
        m = self.metrics
        ev = m.get("final") if which == FINAL else (m.get("bc_styles") or {}).get(which)
        if not isinstance(ev, dict):
            raise RunFolderError(
                f"{self.path}/metrics.json: no evaluation of the {_name(which)} (a finished run has one)"
            )
        return ev

    def learned(self, which: str) -> Learned:
        """Where policy ``which`` puts the pen down and lifts it (``metrics.json``)."""
        f, ev = self.path / "metrics.json", self.evaluation(which)
        start = ev.get("start")
        try:
            p = np.asarray(start, dtype=np.float64).reshape(2)
        except (TypeError, ValueError):
            raise RunFolderError(f"{f}: {_name(which)}'s start {start!r} is not a point (x, y)") from None
        if not np.isfinite(p).all():
            raise RunFolderError(f"{f}: {_name(which)}'s start {start!r} is not finite")
        stop = ev.get("stop_step")
        if stop is not None and (not isinstance(stop, int) or isinstance(stop, bool) or stop < 0):
            raise RunFolderError(f"{f}: {_name(which)}'s stop_step {stop!r} is not a step count")
        return Learned(p, stop)

    # -- the policies --------------------------------------------------------------------------
    def load(self, style: str | None = None) -> LoadedPolicy:
        """The policy ``style`` (a BC style the run cloned, 'sampled' for the sampled policy;
        default: the run's first style) with its learned pen-down point and stop."""
        style = style or self.config.bc_styles[0]
        if style == "sampled":
            which, policy, what = FINAL, self.sampled_policy(), "sampled policy"
        else:
            which, policy, what = style, self.network_policy(style), f"BC policy ({style})"
        start, stop = self.learned(which)
        know = dataclasses.replace(self.know, start=start)
        return LoadedPolicy(self.task, know, policy, what, stop, self.config.eval.line)

    def phase_map(self):
        """The phase tracker the run drew with (None for the position state)."""
        if not self.choice.phase:
            return None
        from kgrl.learn.states import phase_map

        return phase_map(self.know, self.task.config, self.config.rl.phase)

    def _checked(self, name: str) -> Path:
        """File ``name`` of the folder (called once it has been read: a damaged file gets its
        own message first), checked against the digest ``metrics.json`` recorded."""
        f = self.path / name
        want = (self.metrics.get("files") or {}).get(name)
        if want is not None and digest(f) != want:
            raise RunFolderError(
                f"{f}: not the file this run wrote (its digest differs from metrics.json's): a folder mixed "
                "from two runs? Train again, or copy the run's own file back"
            )
        return f

    def sampled_policy(self):
        """The sampled policy itself, read between its sample states (``policy.npz``)."""
        from kgrl.learn.reader import FieldPolicy, PhaseFieldPolicy, PhaseReader, PolicyReader

        f = self.path / "policy.npz"
        pol = load_npz(f, keys=("points", "actions"))
        self._checked(f.name)
        pts, acts = pol["points"], pol["actions"]
        if pts.shape != acts.shape or pts.ndim != 2 or pts.shape[1:] != (2,):
            raise RunFolderError(f"{f}: points {pts.shape} and actions {acts.shape} must both be (n, 2)")
        n = len(self.know.points)
        if len(pts) < n or not np.array_equal(pts[:n], self.know.points):
            raise RunFolderError(
                f"{f}: its sample states are not this run's knowledge's: a folder mixed from two runs?"
            )
        saved = str(pol.get("state", "position"))
        if saved != self.choice.state:
            raise RunFolderError(
                f"{f}: a policy of the {saved} state, but the run chose the {self.choice.state!r} state"
            )
        rl, L = self.config.rl, self.config.rl.action_length
        if not self.choice.phase:
            return FieldPolicy(PolicyReader(pts, self.task.config, k=rl.policy_k), acts, L)
        if "stage" not in pol:
            raise RunFolderError(f"{f}: no 'stage' for the phase state")
        pmap = self.phase_map()
        reader = PhaseReader(pts, pol["stage"], self._primary(len(pts), pmap), pmap, k=rl.policy_k, band=rl.phase.band)
        return PhaseFieldPolicy(reader, acts, L)

    def _primary(self, n: int, pmap) -> np.ndarray:
        """Which saved states read far cells: the knowledge's points and refinement's states."""
        from kgrl.knowledge.phase import phase_states

        k = self.know
        n_first = len(phase_states(pmap, k.points, k.point_stage, self.config.rl.phase.band)[0])
        i = np.arange(n)
        return (i < len(k.points)) | (i >= n_first)

    def network_policy(self, style: str):
        """The BC network of ``style`` (``bc_<style>.pt``) as a drawing policy."""
        from kgrl.learn.bc import PhaseNetPolicy, as_policy, load_network

        f = self.path / f"bc_{style}.pt"
        if not f.exists():
            have = sorted(x.stem.removeprefix("bc_") for x in self.path.glob("bc_*.pt"))
            raise RunFolderError(
                f"{self.path}: no BC network {f.name} (style {style!r}); the run has {', '.join(have) or 'none'} "
                f"— train with --bc-styles {style}, or pick --style from those"
            )
        net, _ = load_network(f, self.task.config)
        self._checked(f.name)
        phase = self.choice.phase
        if bool(getattr(net, "n_phase", 0)) != phase:
            over = "(position, phase)" if not phase else "position"
            raise RunFolderError(f"{f}: a network over {over} does not fit the run's {self.choice.state} state")
        L = self.config.rl.action_length
        return (
            PhaseNetPolicy(net, self.phase_map(), self.task.config, L) if phase else as_policy(net, self.task.config, L)
        )


def _name(which: str) -> str:
    return "sampled policy" if which == FINAL else f"BC network {which!r}"


def load_policy(run: str | Path, style: str | None = None) -> LoadedPolicy:
    """:meth:`RunFolder.load` of the folder ``run`` (``--policy RUN [--style S]``)."""
    return RunFolder.open(run).load(style)


__all__ = ["FINAL", "Learned", "LoadedPolicy", "RunFolder", "digest", "load_policy"]
