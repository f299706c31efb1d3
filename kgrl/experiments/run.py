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
import logging
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from kgrl.config import (
    at_most,
    choice,
    dataclass_from_dict,
    first_change,
    present,
    require,
    run_option,
    sub,
    within,
)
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
from kgrl.learn.bc_config import _STYLE_WHY, STYLE_NAMES, BCConfig, FourierNet, MLPNet, PhaseNet, RBFNet
from kgrl.learn.register import RegisterConfig, register_demos
from kgrl.learn.rl_config import RLConfig, choose_state
from kgrl.learn.states import make_reader, phase_map, sample_states
from kgrl.migrations import VERSION, migrate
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

log = logging.getLogger(__name__)

METHODS = ("guided", "naive", "knowledge")
STATE_FILE = "state.npz"
CHOICE_FILE = "state_choice.json"
"""What the state rule chose for the stroke (:class:`kgrl.learn.rl_config.StateChoice`)."""
SAVE_EVERY_S = 1.0
"""The resume state is written at most this often (wall seconds), and always at a recorded
iteration and the last: an interruption loses at most ~1 s of RL (each write ~5 ms)."""
NETS = {"mlp": MLPNet, "fourier": FourierNet, "rbf": RBFNet}
"""Each network style's sizes (:mod:`kgrl.learn.bc_config`)."""


@dataclass(frozen=True)
class RunConfig:
    """Everything a run depends on, recorded in ``config.json`` (with its ``version``,
    :mod:`kgrl.migrations`).

    Seeds: ``seed`` drives BC and the knowledge-only policy's target times, ``rl.seed`` the
    RL (``kgrl train --seed`` sets both), ``demo.seed`` the generated demonstrations and
    ``eval.seed`` the fixed evaluation starts — nothing random happens outside them.
    """

    method: str = "guided"
    """'guided' (experiment 1), 'naive' (experiment 2) or 'knowledge' (experiment 5: the
    knowledge policy alone)."""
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
    register: RegisterConfig | None = sub(
        RegisterConfig, why="by guided RL's registration (--no-reg and --preset paper turn it off)"
    )
    """The demonstrations' placement, learned from rewards before the knowledge (guided only;
    None: off)."""
    knowledge: KnowledgeConfig = field(default_factory=KnowledgeConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    rl: RLConfig = field(default_factory=RLConfig)
    cone: ConeConfig = field(default_factory=ConeConfig)
    bc: BCConfig = field(default_factory=BCConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    def __post_init__(self) -> None:
        choice(self, "standard_closed", ("auto", "yes", "no"))
        choice(self, "method", METHODS)
        require(self, "non_negative", "seed")
        at_most(self, 2**32 - 1, "seed")  # numpy's legacy seeding (SB3) takes 32 bits
        want = "naive" if self.method == "naive" else "guided"
        if self.rl.method != want:  # the run's method sets its learner's
            try:
                object.__setattr__(self, "rl", replace(self.rl, method=want))
            except ConfigError as exc:
                raise within("rl", exc) from None
        self._check_styles()
        object.__setattr__(self, "bc", self._bc_parts())
        if self.method != "guided":
            why = f"by guided RL's registration, and the method is {self.method!r}"
            object.__setattr__(self, "register", present(self.register, RegisterConfig, False, "register", why))
        if self.method != "knowledge":
            out = [i for i in self.record_at if not 1 <= i <= self.rl.iterations]
            if out:
                raise ConfigError(
                    f"record_at: {list(out)} outside the run's iterations 1..{self.rl.iterations}", field="record_at"
                )

    def _check_styles(self) -> None:
        if not self.bc_styles:
            raise ConfigError("bc_styles must name at least one network style", field="bc_styles")
        bad = [s for s in self.bc_styles if s not in STYLE_NAMES]
        if bad:
            raise ConfigError(f"bc_styles: unknown style(s) {bad}; valid: {sorted(STYLE_NAMES)}", field="bc_styles")
        if len(set(self.bc_styles)) != len(self.bc_styles):
            raise ConfigError(f"bc_styles: {list(self.bc_styles)} names a style twice", field="bc_styles")

    def _bc_parts(self) -> BCConfig:
        """``bc`` with the sizes of each style the run clones (``bc_styles``) and the phase
        network's (when the run may take the phase state), the others dropped."""
        bc = self.bc
        parts = {
            name: present(getattr(bc, name), cls, name in self.bc_styles, f"bc.{name}", _STYLE_WHY.format(name))
            for name, cls in NETS.items()
        }
        why = f"by the phase state's network, and rl.state is {self.rl.state!r} (method {self.method!r})"
        parts["phase"] = present(bc.phase, PhaseNet, self.rl.phase is not None, "bc.phase", why)
        return replace(bc, style=self.bc_styles[0], **parts)

    def to_dict(self) -> dict:
        return {"version": VERSION, **asdict(self)}

    @classmethod
    def from_dict(cls, d: dict, source: str = "config.json") -> RunConfig:
        """A config dict of any version (:func:`kgrl.migrations.migrate`)."""
        return dataclass_from_dict(cls, migrate(d, source), source)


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
        self.cfg = _config_of(self.out, config, resume)
        kdir = self.out / "knowledge"
        fresh = not (kdir / "knowledge.npz").exists()
        if self.registers and fresh:
            from kgrl.experiments.background import import_in_background

            import_in_background("cma")  # it loads scipy.stats: while the task and demos load
        # the stroke, the demonstrations and the knowledge first, in memory: a bad file or an
        # option the stroke's state leaves unread leaves no half-made run behind
        self.task = task_of(self.cfg)
        saved_demos = self.out / "demos" / "demos.npz"  # a resumed run reads the very same
        kept = resume and saved_demos.exists()
        self.demos = self._demos(saved_demos if kept else None)
        self.warnings = self._warnings()
        made = self._knowledge() if fresh else None
        if made is not None:
            refuse_unread_phase(self.cfg, choose_state(self.cfg.rl, made[0]))
        self._write_start(kept)
        if made is not None:
            know, info = made
            if info is not None:
                atomic_write_json(kdir / "registration.json", info)
            know.save(kdir)
        reg = kdir / "registration.json"
        self.registration = read_json(reg) if self.registers and reg.exists() else None
        self.know = Knowledge.load(kdir)  # always from disk: a resumed run sees the same bits
        check_knowledge(self.know, self.cfg, kdir)
        # the state the rule picks for this stroke: a record of its own, beside config.json
        self.choice = choose_state(self.cfg.rl, self.know)
        atomic_write_json(self.out / CHOICE_FILE, self.choice.to_dict())

    def _demos(self, saved: Path | None) -> list:
        """The run's demonstrations: a resumed run's own (``saved``), the files given, or generated."""
        if saved is not None:
            return load_demos(saved, self.cfg.task)
        if self.cfg.demos_path:
            return load_demos(self.cfg.demos_path, self.cfg.task)
        return generate_demos(self.task.standard, self.cfg.demo, self.cfg.task)

    def _warnings(self) -> list[str]:
        """Demonstrations unlike the stroke or each other, printed and kept for metrics.json."""
        out = demo_checks(self.demos, self.task.standard, self.cfg.demos_path) + demo_warnings(
            self.demos, self.cfg.demos_path
        )
        for w in out:
            log.warning(w)
        return out

    def _knowledge(self) -> tuple[Knowledge, dict | None]:
        """The knowledge of the demonstrations (registered first, guided RL) and the
        registration's record, in memory."""
        demos, info = self.demos, None
        if self.registers:
            demos, info = register_demos(self.task, demos, self.cfg.register, self.cfg.rl.seed)
        return extract_knowledge(demos, self.cfg.knowledge, self.cfg.sampling, self.cfg.task), info

    def _write_start(self, kept: bool) -> None:
        """``config.json``, this invocation's provenance, and the demonstrations (a new run's own,
        over any stale file)."""
        self.out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(self.out / "config.json", self.cfg.to_dict())
        self.provenance = provenance()
        prov_file = self.out / "provenance.json"
        past = read_json(prov_file, list) if prov_file.exists() else []
        atomic_write_json(prov_file, past + [{**self.provenance, "resumed": bool(past)}])
        if not kept:
            save_demos(self.demos, self.out / "demos")

    @property
    def registers(self) -> bool:
        """Whether this run learns the demonstrations' placement (guided RL, on)."""
        return self.cfg.method == "guided" and self.cfg.register is not None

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
        pmap = phase_map(self.know, self.cfg.task, rl.phase) if self.choice.phase else None
        points, stage = sample_states(self.know, pmap, rl)
        primary = np.arange(len(points)) < len(self.know.points)
        a = self.know.knowledge_action(points, np.random.default_rng(self.cfg.seed), stage)
        L = rl.action_length or self.cfg.task.max_step
        reader = make_reader(points, stage, primary, pmap, self.cfg.task, rl)
        return points, stage, L * unit(a), reader, pmap


def _config_of(out: Path, config: RunConfig | None, resume: bool) -> RunConfig:
    """The config of the run in ``out``: ``config`` for a new run; on ``--resume`` the saved
    one, which a given config must equal."""
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"--out {out}: is a file, not a folder")
    cfg_file = out / "config.json"
    if not cfg_file.exists():
        if resume:
            raise RunFolderError(f"{out}: nothing to resume (no config.json)")
        return config or RunConfig()
    saved = RunConfig.from_dict(read_json(cfg_file), str(cfg_file))
    if not resume:
        raise RunFolderError(f"{out}: already holds a run; pass --resume to continue it or choose another --out")
    diff = config_diff(saved, config) if config is not None else []
    if diff:
        raise RunFolderError(
            f"{out}: --resume with options that differ from the run's config.json: "
            + "; ".join(diff)
            + ". Resume with the run's own options, or choose another --out"
        )
    return saved


def refuse_unread_phase(cfg: RunConfig, choice) -> None:
    """With the 'auto' state, the phase state's options (``rl.phase``, ``bc.phase``) are
    accepted before the stroke is known; once the rule has picked the position state for it,
    options given there would be read by nothing: refused, naming the first, before the run
    writes anything."""
    from kgrl.learn.bc_config import PhaseNet
    from kgrl.learn.rl_config import PhaseConfig

    if cfg.rl.state != "auto" or choice.phase:
        return
    for path, value, default in (("rl.phase", cfg.rl.phase, PhaseConfig()), ("bc.phase", cfg.bc.phase, PhaseNet())):
        if value is not None and value != default:
            field = f"{path}.{first_change(value, default)}"
            back = choice.closest_return
            why = "it never comes back to itself" if back is None else f"it comes back only within {back:.1f} units"
            raise ConfigError(
                f"{run_option(field)} is read only by the phase state, and the 'auto' rule picked the position state for this "
                f"stroke ({why}, not below {choice.auto_distance:g}); give --rl-state phase to use it, or drop it",
                field=field,
            )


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
    return [f"{k}: run has {a.get(k)!r}, given {b.get(k)!r}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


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


def load_run_config(run_dir: str | Path) -> RunConfig:
    """The config of the ``kgrl train`` folder ``run_dir`` (any version, migrated)."""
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
    return cfg


def load_run_task(run_dir: str | Path) -> tuple[Task, dict]:
    """The task a run folder was trained on, and its config as a dict."""
    cfg = load_run_config(run_dir)
    return task_of(cfg), cfg.to_dict()


def load_metrics(run_dir: str | Path) -> dict:
    """``metrics.json`` of a finished run (written last: without it the run has not finished)."""
    f = Path(run_dir) / "metrics.json"
    if not f.exists():
        raise RunFolderError(
            f"{run_dir}: no metrics.json: the run has not finished (continue it with `kgrl train --resume --out {run_dir}`)"
        )
    m = read_json(f)
    if not isinstance(m, dict):
        raise RunFolderError(f"{f}: expected an object, got {type(m).__name__}")
    return m


__all__ = [
    "load_run_config",
    "RunConfig",
    "Run",
    "load_metrics",
    "load_run_task",
    "config_diff",
    "write_progress_csv",
    "METHODS",
    "STATE_FILE",
]
