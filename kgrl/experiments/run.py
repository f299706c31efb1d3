"""One training run, start to finish, in a run folder that can be resumed.

demos → knowledge → sampled RL (or the knowledge policy alone) → BC → evaluation → figures.

Run folder (every file written atomically):

| file | what |
|---|---|
| ``config.json`` | the full :class:`RunConfig`, seed included |
| ``demos.npz``, ``knowledge/`` | the demonstrations and the extracted knowledge |
| ``knowledge/registration.json`` | where the demonstrations were moved before it (:mod:`kgrl.learn.register`) |
| ``state.npz`` | RL state after the last completed iteration (resume point), one atomic file |
| ``progress.csv`` | the per-iteration history (mean return, success rate, Q, ...) |
| ``provenance.json`` | one entry per invocation: version, git commit, packages, command, time |
| ``records/iter_XXX.npz`` | the 600 evaluation paths at each recorded iteration |
| ``policy.npz`` | the final sampled policy: points, actions, Q, library, stages |
| ``bc_paths.npz`` | each cloned network's drawing from its pen-down point, ``(steps+1, 2)`` per style |
| ``bc_<style>.pt`` (+ ``.json``) | cloned networks (torch ``state_dict``) |
| ``metrics.json`` | ``final``, ``bc``, ``bc_styles``, ``history``, ``records``, wall time |
| ``fig7_…`` – ``fig10_…`` PNGs | trajectory sets, BC trajectories, reward curve, policy quiver |
"""

from __future__ import annotations

import csv
import io
import json
import sys
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from kgrl.config import dataclass_from_dict, defaults, require
from kgrl.errors import ConfigError, RunFolderError
from kgrl.io import (
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_npz,
    load_npz,
    read_json,
    strict,
)
from kgrl.knowledge.cones import ConeConfig, unit
from kgrl.knowledge.dtw import demo_checks, demo_warnings
from kgrl.knowledge.extract import Knowledge, KnowledgeConfig, extract_knowledge
from kgrl.knowledge.sampling import SamplingConfig
from kgrl.learn.bc_config import STYLE_NAMES, BCConfig
from kgrl.learn.register import RegisterConfig, register_demos
from kgrl.learn.rl_config import RLConfig
from kgrl.learn.states import make_reader, phase_map, sample_states
from kgrl.provenance import provenance
from kgrl.task import (
    DemoConfig,
    StandardTrajectory,
    Task,
    TaskConfig,
    generate_demos,
    load_demos,
    save_demos,
)
from kgrl.task.evaluate import EvalConfig

METHODS = ("guided", "naive", "knowledge")
PHASE_BC = ("phase_hidden", "n_phase", "n_anchor")
"""The :class:`BCConfig` fields only the phase state's network reads."""
STATE_FILE = "state.npz"
SAVE_EVERY_S = 1.0
"""The resume state is written at most this often (wall seconds), and always at a recorded
iteration and the last: an interruption loses at most ~1 s of RL (each write ~5 ms)."""


@dataclass(frozen=True)
class RunConfig:
    """Everything a run depends on, recorded in ``config.json``.

    Seeds: ``seed`` drives BC and the knowledge-only policy's target times, ``rl.seed`` the
    RL (``kgrl train --seed`` sets both), ``demo.seed`` the generated demonstrations and
    ``eval.seed`` the fixed evaluation starts — nothing random happens outside them.
    """

    method: str = "guided"
    seed: int = 0
    record_at: tuple[int, ...] = (3, 20, 50, 100)
    bc_styles: tuple[str, ...] = ("fourier",)
    demos_path: str = ""
    standard_path: str = ""
    """The stroke: a suite shape's name (:mod:`kgrl.task.shapes`), a CSV/NPZ file, or '' for
    the flower."""
    standard_closed: str = "auto"
    """Whether the stroke is closed: 'auto' (a file's end meets its start; a suite shape's
    own), 'yes' or 'no' (``--closed`` / ``--no-closed``)."""
    task: TaskConfig = field(default_factory=TaskConfig)
    demo: DemoConfig = field(default_factory=DemoConfig)
    register: RegisterConfig = field(default_factory=RegisterConfig)
    """The demonstrations' placement, learned from rewards before the knowledge (guided only)."""
    knowledge: KnowledgeConfig = field(default_factory=KnowledgeConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    rl: RLConfig = field(default_factory=RLConfig)
    cone: ConeConfig = field(default_factory=ConeConfig)
    bc: BCConfig = field(default_factory=BCConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    def __post_init__(self) -> None:
        if self.standard_closed not in ("auto", "yes", "no"):
            raise ConfigError(
                f"standard_closed must be 'auto', 'yes' or 'no', got {self.standard_closed!r}", field="standard_closed"
            )
        if self.method not in METHODS:
            raise ConfigError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.rl.state == "position":
            phase_bc = [f for f, d in defaults(BCConfig, PHASE_BC).items() if getattr(self.bc, f) != d]
            if phase_bc:
                raise ConfigError(
                    f"bc.{phase_bc[0]} is read by the phase state's network only, and rl.state is {self.rl.state!r}",
                    field="bc." + phase_bc[0],
                )
        if self.method != "guided" or not self.register.enabled:
            names = [f for f in RegisterConfig.__dataclass_fields__ if f != "enabled"]
            given = [f for f, d in defaults(RegisterConfig, names).items() if getattr(self.register, f) != d]
            if given:
                why = (
                    f"method is {self.method!r}"
                    if self.method != "guided"
                    else "the registration is off (register.enabled false)"
                )
                raise ConfigError(
                    f"register.{given[0]} is read by guided RL's registration only, and {why}",
                    field="register." + given[0],
                )
        if not self.bc_styles:
            raise ConfigError("bc_styles must name at least one network style", field="bc_styles")
        bad = [s for s in self.bc_styles if s not in STYLE_NAMES]
        if bad:
            raise ConfigError(f"bc_styles: unknown style(s) {bad}; valid: {sorted(STYLE_NAMES)}", field="bc_styles")
        require(self, "non_negative", "seed")
        if self.method != "knowledge":
            out = [i for i in self.record_at if not 1 <= i <= self.rl.iterations]
            if out:
                raise ConfigError(
                    f"record_at: {list(out)} outside the run's iterations 1..{self.rl.iterations}", field="record_at"
                )

    def to_dict(self) -> dict:
        return asdict(self)

    def resolved(self, know: Knowledge, choice: dict | None = None) -> RunConfig:
        """This config with its ``rl.state`` resolved for ``know``
        (:meth:`kgrl.learn.rl_config.RLConfig.resolved`, ``choice`` as there); when 'auto'
        picks the position state, the phase network's options go back to their defaults
        with the phase's own."""
        rl = self.rl.resolved(know, choice)
        bc = self.bc
        if self.rl.state == "auto" and rl.state == "position":
            bc = replace(bc, **defaults(BCConfig, PHASE_BC))
        return replace(self, rl=rl, bc=bc)

    @classmethod
    def from_dict(cls, d: dict, source: str = "config.json") -> RunConfig:
        subs = {
            "task": TaskConfig,
            "demo": DemoConfig,
            "register": RegisterConfig,
            "knowledge": KnowledgeConfig,
            "sampling": SamplingConfig,
            "rl": RLConfig,
            "cone": ConeConfig,
            "bc": BCConfig,
            "eval": EvalConfig,
        }
        if isinstance(d.get("rl"), dict) and "state" not in d["rl"]:
            d = {**d, "rl": {**d["rl"], "state": "position"}}  # a run from before the state
        k = d.get("knowledge")
        missing = set(KnowledgeConfig.__dataclass_fields__) - set(k) if isinstance(k, dict) else set()
        if "target" in missing and missing - {"basis_spacing"} == {
            "target",
            "ahead_min",
            "ahead_max",
        }:  # a whole config.json from before the target rule
            k = {**k, "target": "stage"}
            d = {**d, "knowledge": k}
        if "basis_spacing" in missing and missing <= {"basis_spacing", "target", "ahead_min", "ahead_max"}:
            d = {**d, "knowledge": {**k, "basis_spacing": 0.0}}  # from before it: n_basis fixed
        if "register" not in d and all(k in d for k in subs if k != "register"):
            d = {**d, "register": {"enabled": False}}  # a whole config.json from before the registration
        dm = d.get("demo")
        if (
            isinstance(dm, dict)
            and dm.get("profile") == "paper"
            and set(DemoConfig.__dataclass_fields__) - set(dm) == {"offset_room", "offset_slope"}
        ):  # a whole config.json from before the eased offset
            d = {**d, "demo": {**dm, "offset_room": OLD_OFFSET_ROOM}}
        r = d.get("rl")
        if isinstance(r, dict):  # a whole config.json from before these rules runs as it ran
            missing = set(RLConfig.__dataclass_fields__) - set(r)
            phase = r.get("state") != "position"  # the position state reads neither
            if phase and missing - set(LATER_RL) == {"tip_gamma1", "loop_distance"}:
                r = {**r, "tip_gamma1": False}
            if phase and "rescue" in missing and missing <= {"tip_gamma1", "loop_distance", *LATER_RL}:
                r = {**r, "rescue": False}
            if phase and "skip_delay" in missing and missing <= {"tip_gamma1", "loop_distance", *LATER_RL}:
                r = {**r, "skip_delay": False}
            d = {**d, "rl": r}
        b = d.get("bc")
        missing = set(BCConfig.__dataclass_fields__) - set(b) if isinstance(b, dict) else set()
        if missing and missing <= {"repair_start", "repair_keep", "repair_gap"}:  # a whole config.json from before
            b = dict(b)
            if "repair_gap" in missing:  # from before the gap rule: the share alone
                b["repair_gap"] = 0.0
            if "repair_start" in missing:
                b["repair_start"] = False
            elif "repair_keep" in missing:  # from before the keep rule: the worse drawing's share
                b["repair_keep"] = "worse"
            d = {**d, "bc": b}
        kw = {
            k: (
                dataclass_from_dict(subs[k], v, f"{source}:{k}")
                if k in subs
                else tuple(v)
                if isinstance(v, list)
                else v
            )
            for k, v in d.items()
        }
        return dataclass_from_dict(cls, kw, source)


LATER_RL = ("skip_delay", "rescue")
""":class:`RLConfig` fields added after the tip rule (2026-12-21): a config.json without them
is from before them; ``rescue`` and ``skip_delay`` are then off, which is what it ran."""

OLD_OFFSET_ROOM = 1e9
"""``demo.offset_room`` of a config.json written before the paper profile's offset eased where
room is short (:class:`kgrl.task.demos.DemoConfig`): so large it never binds, so the config
repeats the demonstrations it was run with."""


def task_of(config: RunConfig) -> Task:
    """The task a run config describes (the flower, or its ``standard_path`` polyline)."""
    from kgrl.task.shapes import standard

    closed = {"auto": None, "yes": True, "no": False}[config.standard_closed]
    if config.standard_path:
        std = standard(config.standard_path, config.task, closed)
    else:
        std = StandardTrajectory.flower()
        if closed is False:
            raise ConfigError("--no-closed: the flower is a closed stroke (give --standard)", field="standard_closed")
    return Task(config.task, std)


class Run:
    """A run folder: set-up, resume and the pieces of :func:`train`."""

    def __init__(self, out: str | Path, config: RunConfig | None = None, resume: bool = False):
        self.out = Path(out)
        if self.out.exists() and not self.out.is_dir():
            raise RunFolderError(f"--out {self.out}: is a file, not a folder")
        cfg_file = self.out / "config.json"
        if cfg_file.exists():
            saved = RunConfig.from_dict(read_json(cfg_file), str(cfg_file))
            if not resume:
                raise RunFolderError(
                    f"{self.out}: already holds a run; pass --resume to continue it or choose another --out"
                )
            diff = config_diff(saved, config) if config is not None else []
            if diff:
                raise RunFolderError(
                    f"{self.out}: --resume with options that differ from the run's config.json: "
                    + "; ".join(diff)
                    + ". Resume with the run's own options, or choose another --out"
                )
            config = saved
        elif resume:
            raise RunFolderError(f"{self.out}: nothing to resume (no config.json)")
        self.cfg = config or RunConfig()
        kdir = self.out / "knowledge"
        if self.registers and not (kdir / "knowledge.npz").exists():
            from kgrl.experiments.background import import_in_background

            import_in_background("cma")  # it loads scipy.stats: while the task and demos load
        # the stroke and the demonstrations first: a bad file leaves no half-made run behind
        self.task = task_of(self.cfg)
        saved_demos = self.out / "demos" / "demos.npz"  # a resumed run reads the very same
        self.demos = (
            load_demos(saved_demos, self.cfg.task)
            if resume and saved_demos.exists()
            else load_demos(self.cfg.demos_path, self.cfg.task)
            if self.cfg.demos_path
            else generate_demos(self.task.standard, self.cfg.demo, self.cfg.task)
        )
        self.out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(cfg_file, self.cfg.to_dict())
        self.provenance = provenance()
        prov_file = self.out / "provenance.json"
        past = read_json(prov_file, list) if prov_file.exists() else []
        atomic_write_json(prov_file, past + [{**self.provenance, "resumed": bool(past)}])
        self.warnings = demo_checks(self.demos, self.task.standard, self.cfg.demos_path) + demo_warnings(
            self.demos, self.cfg.demos_path
        )
        for w in self.warnings:
            print(f"kgrl: warning: {w}", file=sys.stderr)
        if not (resume and saved_demos.exists()):  # a new run writes its own, over any stale file
            save_demos(self.demos, self.out / "demos")
        if not (kdir / "knowledge.npz").exists():
            demos = self.demos
            if self.registers:
                demos, info = register_demos(self.task, demos, self.cfg.register, self.cfg.rl.seed)
                atomic_write_json(kdir / "registration.json", info)
            extract_knowledge(demos, self.cfg.knowledge, self.cfg.sampling, self.cfg.task).save(kdir)
        reg = kdir / "registration.json"
        self.registration = read_json(reg) if self.registers and reg.exists() else None
        self.know = Knowledge.load(kdir)  # always from disk: a resumed run sees the same bits
        check_knowledge(self.know, self.cfg, kdir)
        # config.json keeps the state as given ('auto'); the run uses the one it resolves to
        self.state_choice = self.cfg.rl.state_choice(self.know)
        self.cfg = self.cfg.resolved(self.know, self.state_choice)

    @property
    def registers(self) -> bool:
        """Whether this run learns the demonstrations' placement (guided RL, enabled)."""
        return self.cfg.method == "guided" and self.cfg.register.enabled

    def load_state(self) -> dict | None:
        """The resume point (``state.npz``: RL arrays + a JSON ``meta`` entry), or None."""
        f = self.out / STATE_FILE
        if not f.exists():
            return None
        d = load_npz(f, keys=("meta", "a", "Q", "lib_a", "lib_v", "a_know"))
        try:
            meta = json.loads(str(d.pop("meta")))
            meta["iteration"], meta["rng"], meta["history"]
        except (ValueError, KeyError, TypeError) as exc:
            raise RunFolderError(f"{f}: corrupt resume state ({exc})") from None
        return {"arrays": d, **meta}

    def save_state(self, arrays: dict, meta: dict) -> None:
        """One atomic file, so an interruption never leaves arrays and bookkeeping apart."""
        atomic_write_npz(
            self.out / STATE_FILE, {**arrays, "meta": np.array(json.dumps(strict(meta)))}, compress=False, durable=False
        )
        write_progress_csv(self.out / "progress.csv", meta["history"])

    def knowledge_policy(self):
        """Experiment 5's sampled policy: a_know at every sample state, at the step bound;
        returns ``(states, stages, actions, reader, pmap)`` (``pmap`` None for the position
        state)."""
        rl = self.cfg.rl
        pmap = phase_map(self.know, self.cfg.task, rl) if rl.state == "phase" else None
        points, stage = sample_states(self.know, pmap, rl)
        primary = np.arange(len(points)) < len(self.know.points)
        a = self.know.knowledge_action(points, np.random.default_rng(self.cfg.seed), stage)
        L = rl.action_length or self.cfg.task.max_step
        reader = make_reader(points, stage, primary, pmap, self.cfg.task, rl)
        return points, stage, L * unit(a), reader, pmap


def config_diff(saved: RunConfig, given: RunConfig) -> list[str]:
    """``["rl.iterations: run has 20, given 100", ...]`` for every field that differs."""

    def flat(d, pre=""):
        out = {}
        for k, v in d.items():
            if isinstance(v, dict):
                out.update(flat(v, f"{pre}{k}."))
            else:
                out[pre + k] = tuple(v) if isinstance(v, list) else v
        return out

    a, b = flat(saved.to_dict()), flat(given.to_dict())
    return [f"{k}: run has {a[k]!r}, given {b[k]!r}" for k in sorted(a) if a[k] != b.get(k)]


def write_progress_csv(path: Path, history: list[dict], durable: bool = False) -> None:
    """The per-iteration history as CSV (one row per iteration, columns in first-seen order)."""
    cols: list[str] = []
    for h in history:
        cols += [k for k in h if k not in cols]
    cols.sort(key=lambda c: c != "iteration")  # iteration first
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for h in history:
        w.writerow(["" if h.get(c) is None else h.get(c) for c in cols])
    atomic_write_bytes(path, buf.getvalue().encode(), durable)


def check_knowledge(know: Knowledge, cfg: RunConfig, folder: Path) -> None:
    """Refuse a run folder whose saved knowledge was extracted with other options than its
    ``config.json`` says (a folder mixed from two runs); ``t_thre`` 0 means "derived", which
    the knowledge records as the value it derived, and so does ``n_basis`` with a
    ``basis_spacing``."""
    want = asdict(cfg.knowledge)
    have = asdict(know.config)
    if want.get("t_thre") == 0:
        want["t_thre"] = have.get("t_thre")
    if want.get("basis_spacing"):
        want["n_basis"] = have.get("n_basis")
    diff = [f"knowledge.{k}: {have[k]!r} vs {want[k]!r}" for k in want if have.get(k) != want[k]]
    diff += [
        f"sampling.{k}: {v!r} vs {getattr(cfg.sampling, k)!r}"
        for k, v in asdict(know.sampling).items()
        if v != getattr(cfg.sampling, k)
    ]
    if diff:
        raise RunFolderError(
            f"{folder}: the saved knowledge does not match config.json "
            f"({'; '.join(diff[:4])}): a folder mixed from two runs? Train in a new --out"
        )


def load_run_task(run_dir: str | Path) -> tuple[Task, dict]:
    """The task a run folder was trained on, and its config as a dict."""
    f = Path(run_dir) / "config.json"
    if not f.exists() and (Path(run_dir) / "drawing.json").exists():
        raise RunFolderError(
            f"{run_dir}: a drawing of several strokes, not one stroke's run: draw it with "
            f"`kgrl draw --policy {run_dir}` (and deploy that folder), or name one stroke's "
            f"run, e.g. {run_dir}/00_..."
        )
    if not Path(run_dir).is_dir():
        raise RunFolderError(f"{run_dir}: no such folder (a `kgrl train --out` folder)")
    if not f.exists():
        raise RunFolderError(f"{run_dir}: not a run folder (no config.json)")
    d = read_json(f)
    cfg = RunConfig.from_dict(d, str(f))
    missing = [k for k in ("method", "standard_path", "task", "rl", "eval") if k not in d]
    if missing:
        raise RunFolderError(
            f"{f}: missing field(s) {missing}: not the config of a finished "
            "`kgrl train` run (kgrl never guesses what a run learned)"
        )
    return task_of(cfg), cfg.to_dict()


def load_metrics(run_dir: str | Path) -> dict:
    f = Path(run_dir) / "metrics.json"
    if not f.exists():
        raise RunFolderError(f"{run_dir}: no metrics.json (the run has not finished)")
    return read_json(f)


__all__ = [
    "RunConfig",
    "Run",
    "load_metrics",
    "load_run_task",
    "config_diff",
    "write_progress_csv",
    "METHODS",
    "STATE_FILE",
]
