"""The experiment suite: experiments 1–5 and the CMA-ES baseline, over seeds and shapes.

Each run (method × seed × shape) is one *job*: a plain dict in, a plain dict out, writing its
own folder ``DIR/<shape>/<method>_s<seed>/``. Jobs go through a backend — local processes
(``concurrent.futures``, default) or Ray (``backend="ray"``, optionally an existing cluster's
``address``) — and since every job is a deterministic function of its dict, the results do
not depend on the backend. A job that raises is reported with its traceback; the others are
kept. Guided DDPG (experiment 3) needs experiment 5's cloned network, so it runs in a second
wave after the first.

| method | experiment |
|---|---|
| ``guided`` | 1: guided sampled RL + BC (ours) |
| ``naive`` | 2: naive sampled RL + BC |
| ``ddpg_guided`` | 3: partially guided DDPG (SB3) |
| ``ddpg_naive`` | 4: naive DDPG (SB3) |
| ``knowledge`` | 5: knowledge policy only + BC |
| ``guided_phase`` | beyond the paper: experiment 1 with the memory state (``rl.state`` 'phase') |
| ``cmaes`` | beyond the paper: CMA-ES on the ProMP mean weights |
"""

from __future__ import annotations

import io
import logging
import time
import traceback
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from kgrl.errors import ConfigError
from kgrl.experiments.scheduler import Backend
from kgrl.messages import LOGGER, quiet
from kgrl.provenance import provenance

METHODS = ("guided", "naive", "ddpg_guided", "ddpg_naive", "knowledge", "cmaes", "guided_phase")
PAPER_METHODS = METHODS[:6]
"""The paper's experiments 1-5 and CMA-ES: what a suite runs unless told otherwise."""
PRESETS = ("paper", "quick", "smoke")
SAMPLED = ("guided", "naive", "knowledge", "guided_phase")
"""The methods whose run is a :func:`kgrl.experiments.training.train` run folder."""
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Sweep:
    """What a suite runs: every method × seed × shape × demonstration profile, at the budgets
    of ``preset`` (:data:`PRESETS`).

    Attributes:
        shapes: suite shape names, CSV/NPZ files or '' (the flower); ``all`` expands to the
            whole suite (:mod:`kgrl.task.shapes`).
        profiles: demonstration profiles (:data:`kgrl.task.demos.PROFILES`).
        rl: :class:`~kgrl.learn.rl_config.RLConfig` fields every run takes
            (``{"dotted path": value}``, e.g. ``{"state": "auto"}``), checked before any run.
    """

    methods: tuple = PAPER_METHODS
    seeds: tuple = (0, 1, 2)
    shapes: tuple = ("",)
    preset: str = "paper"
    profiles: tuple = ("paper",)
    rl: dict | None = None


def _run_config(job: dict):
    """The run's config. The paper's demonstration profile runs in the paper's setting —
    sampling by demonstration density alone (``band`` 0), no refinement (``refinements`` 0),
    the drawing from the demonstrations' start (``start_radius`` 0) — so experiments 1–5
    reproduce the paper's; every other profile (the shape sweep) runs with the package's
    defaults, as ``kgrl train`` does."""
    from kgrl.experiments.run import RunConfig
    from kgrl.knowledge.sampling import SamplingConfig
    from kgrl.learn.bc_config import BCConfig, MLPNet
    from kgrl.learn.rl_config import RLConfig
    from kgrl.task.demos import DemoConfig
    from kgrl.task.evaluate import EvalConfig

    if "config" in job:  # a run given whole (a drawing's stroke: kgrl.experiments.drawing)
        return RunConfig.from_dict(job["config"], f"{job['out']}: config")
    preset = job["preset"]
    paper = job.get("demo_profile", "paper") == "paper"
    rl = RLConfig(
        method="naive" if job["method"] == "naive" else "guided",
        seed=job["seed"],
        state="phase" if job["method"] == "guided_phase" else "position",
    )
    bc, ev = BCConfig(), EvalConfig()
    if preset == "quick":
        from kgrl.experiments.presets import QUICK_EPOCHS, QUICK_ITERATIONS, QUICK_MLP_EPOCHS

        rl = replace(rl, iterations=min(rl.iterations, QUICK_ITERATIONS))
        bc = replace(bc, epochs=min(bc.epochs, QUICK_EPOCHS), mlp=MLPNet(epochs=QUICK_MLP_EPOCHS))
    elif preset == "smoke":
        rl = replace(rl, iterations=3, n_cone=3, n_local=2, max_steps=25)
        bc, ev = replace(bc, epochs=30, mlp=MLPNet(epochs=30)), EvalConfig(n_starts=60)
    given = read_by(job["method"], job.get("rl", {}))  # the sweep's own options (bench_shapes.py --rl-*)
    rl = with_options(rl, given)
    # experiment 3 starts from experiment 5's mlp network; every other run needs only the fourier
    styles = ("fourier", "mlp") if job["method"] == "knowledge" and job.get("need_mlp", True) else ("fourier",)
    if "mlp" not in styles:
        bc = replace(bc, mlp=None)
    # a seed is another demonstrator too (the paper's flower keeps its recorded demonstrations)
    demo = DemoConfig(profile=job.get("demo_profile", "paper"), seed=0 if paper else job["seed"])
    cfg = RunConfig(
        method="guided" if job["method"] == "guided_phase" else job["method"],
        seed=job["seed"],
        bc_styles=styles,
        standard_path=job.get("shape_path", ""),
        rl=rl,
        bc=bc,
        eval=ev,
        sampling=SamplingConfig(),
        demo=demo,
        record_at=tuple(sorted({min(i, rl.iterations) for i in RunConfig().record_at})),
    )
    if paper:  # the paper's profile runs in the paper's setting (kgrl.experiments.presets)
        from kgrl.experiments.presets import PAPER_SIZES
        from kgrl.experiments.presets import paper as paper_setting

        # the quick and smoke sizes keep their own BC iterations
        cfg = paper_setting(cfg, keep_state=True, keep=() if preset == "paper" else tuple(PAPER_SIZES))
        cfg = replace(cfg, rl=with_options(cfg.rl, given))  # given options win over the paper's
    return cfg


def _ddpg_config(job: dict):
    from kgrl.learn.ddpg import DDPGConfig

    mode = "guided" if job["method"] == "ddpg_guided" else "naive"
    cfg = DDPGConfig(mode=mode, seed=job["seed"])
    if job["preset"] == "quick":
        cfg = replace(cfg, steps=cfg.total_steps // 10, eval_every=cfg.every)
    elif job["preset"] == "smoke":
        cfg = replace(cfg, steps=60, eval_every=20, warmup_steps=20, learning_starts=20, batch_size=32)
    return cfg


def run_job(job: dict) -> dict:
    """Run one experiment; never raises (a failure is returned as ``status: failed``, with the
    error's text, its type's name and, for an ``OSError``, its errno and file: what the caller
    needs to raise the same kind of error, e.g. a full disk as a full disk)."""
    t0 = time.perf_counter()
    try:
        out = _run(job)
        out.update(status="ok")
    except Exception as exc:  # report and keep going: the other runs are kept
        from kgrl.experiments.background import error_info

        out = {"status": "failed", **error_info(exc), "traceback": traceback.format_exc()}
    out.update({k: job[k] for k in ("method", "seed", "shape")}, job_time_s=time.perf_counter() - t0)
    return out


def _run(job: dict) -> dict:
    """One job's run (:func:`run_job`), by its method; it says nothing of its own — as in a
    worker process, where no handler prints the package's messages."""
    from kgrl.experiments.run import Run

    folder = Path(job["out"])
    with quiet(LOGGER):
        if job["method"] in SAMPLED:
            return _run_sampled(job, folder)
        run = Run(folder, _run_config({**job, "method": "knowledge"}), resume=(folder / "config.json").exists())
        if job["method"] == "cmaes":
            return _run_cmaes(job, folder, run)
        return _run_ddpg(job, folder, run)


def _run_sampled(job: dict, folder: Path) -> dict:
    """A sampled-state run (experiments 1, 2, 5, the phase state's): its ``train`` run folder
    (resumed if it has begun) and the numbers the suite keeps of it."""
    from kgrl.experiments.training import train

    m = train(folder, _run_config(job), resume=(folder / "config.json").exists(), progress=False)
    curve = [h["mean_return"] for h in m["history"] if h.get("mean_return") is not None]
    return {
        "final": m["final"],
        "bc": m["bc"],
        "curve": curve,
        "wall_time_s": m["wall_time_s"],
        "knowledge_only": m["knowledge_only"]["mean_return"],
        "env_steps": int(m.get("env_steps", {}).get("total", 0)),
        "stroke_closed": m["task"]["standard"]["closed"],
        "reference_score": m["reference_score"],
        "demos_wobble": m["demos"].get("wobble"),
    }


def _run_cmaes(job: dict, folder: Path, run) -> dict:
    """CMA-ES on the ProMP mean weights of ``run``'s knowledge: ``best_path.png/.npz`` (the
    latter for ``kgrl robustness --cmaes``), ``metrics.json``."""
    from kgrl.experiments.plots import plot_paths
    from kgrl.io import atomic_write_json, atomic_write_npz
    from kgrl.learn.cmaes import CMAConfig, run_cmaes

    gens = {"paper": 150, "quick": 60, "smoke": 3}[job["preset"]]
    r = run_cmaes(run.task, run.know, CMAConfig(generations=gens, seed=job["seed"]))
    plot_paths(
        run.task,
        r["best_path"][None],
        folder / "best_path.png",
        f"CMA-ES best trajectory: return {r['final']['start_return']:.0f}",
        r["best_path"],
    )
    res = {k: r[k] for k in ("config", "initial_return", "history", "final", "wall_time_s")}
    atomic_write_npz(folder / "best_path.npz", {"path": r["best_path"]})  # `kgrl robustness --cmaes`
    atomic_write_json(folder / "metrics.json", res)
    return {
        "final": r["final"],
        "curve": [h["best_return"] for h in r["history"]],
        "wall_time_s": r["wall_time_s"],
        "env_steps": r["final"]["env_steps"],
    }


def _run_ddpg(job: dict, folder: Path, run) -> dict:
    """DDPG (experiments 3, 4) on ``run``'s task, guided from experiment 5's cloned mlp
    network: ``actor.pt``, ``metrics.json`` and its figures (:func:`_ddpg_figures`)."""
    import torch

    from kgrl.io import atomic_write_bytes, atomic_write_json
    from kgrl.learn.bc import load_network
    from kgrl.learn.ddpg import run_ddpg

    cfg = _ddpg_config(job)
    net = None
    if cfg.mode == "guided":
        net, _ = load_network(Path(job["knowledge_run"]) / "bc_mlp.pt", run.task.config)
    r = run_ddpg(run.task, run.know, cfg, run.cfg.eval, bc_net=net, cone=run.cfg.cone)
    buf = io.BytesIO()
    torch.save(r["model"].actor.state_dict(), buf)
    atomic_write_bytes(folder / "actor.pt", buf.getvalue())
    res = {k: r[k] for k in ("config", "initial", "history", "final", "wall_time_s")}
    atomic_write_json(folder / "metrics.json", res)
    _ddpg_figures(job, folder, run, r)
    return {
        "final": r["final"],
        "initial": r["initial"],
        "curve": [h["mean_return"] for h in r["history"]],
        "wall_time_s": r["wall_time_s"],
        "env_steps": cfg.total_steps + (cfg.warmup_steps if cfg.mode == "guided" else 0),
    }


def _ddpg_figures(job: dict, folder: Path, run, r: dict) -> None:
    """A DDPG run's Figures 9 (its reward curve against knowledge only), 7 (the paths of its
    kept sets) and 10 (the actor at the knowledge's points)."""
    from kgrl.experiments import plots

    method = job["method"]
    plots.plot_reward_curve(
        [{"iteration": h["set"], "mean_return": h["mean_return"]} for h in r["history"]],
        job.get("knowledge_mean", r["initial"]["mean_return"]),
        float("nan"),
        folder / "fig9_reward_curve.png",
        method,
    )
    if r["kept_paths"]:
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(r["kept_paths"]), figsize=(4.2 * len(r["kept_paths"]), 3.8), squeeze=False)
        for ax, (k, (paths, sp)) in zip(axes[0], sorted(r["kept_paths"].items())):
            plots.plot_paths_on(run.task, ax, paths, f"set {k}: mean {r['history'][k - 1]['mean_return']:.0f}", sp)
        from kgrl.io import atomic_savefig

        atomic_savefig(folder / "fig7_trajectories.png", fig)
    pts = run.know.points
    plots.plot_quiver(run.task, pts, r["policy"](pts), folder / "fig10_policy.png", f"{method}: actor")


def run_jobs(jobs: list[dict], backend: str = "local", address: str = "", workers: int = 2, on_done=None) -> list[dict]:
    """Run independent jobs on a backend; results in the order of ``jobs`` (``on_done``: as
    :func:`run_graph`)."""
    return run_graph(jobs, [], backend, address, workers, on_done) if jobs else []


COST_ORDER = ("knowledge", "ddpg_naive", "ddpg_guided", "guided_phase", "naive", "guided", "cmaes")
"""Start order: experiment 5 (knowledge only, ~15 s with both BC styles) first, since experiment
3 waits for its network, then longest first: DDPG naive, DDPG guided, the sampled methods, CMA-ES (their times at
paper scale: docs/design.md)."""


def run_graph(
    first: list[dict], second: list[dict], backend: str = "local", address: str = "", workers: int = 2, on_done=None
) -> list[dict]:
    """Run ``first``, and each job of ``second`` as soon as the knowledge run it needs is
    done (not after the whole first wave); results in the order ``first + second``.

    One scheduling rule for both backends: at most the pool's capacity in flight (``workers``
    processes locally; Ray queues itself), the next one the most expensive that is ready
    (:data:`COST_ORDER`) — a second-wave run (experiment 3) then starts as soon as its
    knowledge run is done instead of after every queued first-wave run. ``on_done(result)``
    is called as each run ends (a progress bar)."""
    on_done = on_done or (lambda result: None)

    def ready(job, done):  # experiment 3's input: experiment 5's network and mean return
        k = done.get(job["knowledge_run"])
        return {**job, "knowledge_mean": k["final"]["mean_return"]} if k and k["status"] == "ok" else job

    def run_here(job):
        result = run_job(job)
        on_done(result)
        return result

    if backend == "local" and workers <= 1:
        res = [run_here(j) for j in first]
        done = {j["out"]: r for j, r in zip(first, res)}
        return res + [run_here(ready(j, done)) for j in second]
    if backend not in ("local", "ray"):
        raise ConfigError(f"backend must be 'local' or 'ray', got {backend!r}")
    rank = {m: k for k, m in enumerate(COST_ORDER)}
    jobs = dict(enumerate(first))
    pending = sorted(jobs, key=lambda i: rank.get(jobs[i].get("method"), len(rank)))
    results: dict[int, dict] = {}
    done: dict[str, dict] = {}
    waiting = {i: j for i, j in enumerate(second, start=len(first))}
    from kgrl.experiments.scheduler import LocalPool, RayPool

    pool = LocalPool(run_job, workers) if backend == "local" else RayPool(run_job, address, workers)
    with pool:  # Ctrl-C / SIGTERM: the running jobs end now, not when they finish
        while pending or pool.running:
            while pending and len(pool.running) < pool.capacity:
                i = pending.pop(0)
                pool.submit(i, jobs[i])
            for i, res in pool.finished():
                results[i] = res
                on_done(res)
                if i < len(first):
                    done[first[i]["out"]] = res
                for w, job in list(waiting.items()):  # released: their knowledge run is done
                    if job["knowledge_run"] in done:
                        jobs[w] = ready(job, done)
                        pending.append(w)
                        del waiting[w]
                pending.sort(key=lambda k: rank.get(jobs[k].get("method"), len(rank)))
    for w, job in waiting.items():  # a knowledge run never finished: should not happen
        results[w] = run_here(ready(job, done))
    return [results[i] for i in range(len(first) + len(second))]


def with_options(rl, options: dict):
    """``rl`` (an :class:`~kgrl.learn.rl_config.RLConfig`) with the sweep's ``options``
    (``{"dotted path": value}``; a toggle's path takes True or False), ``state`` first."""
    from kgrl.config import get_path, leaf_field, set_path, sub_class, typed

    for path in sorted(options, key=lambda p: p != "state"):
        v, f = typed(type(rl), path, options[path], "the sweep's RL options"), leaf_field(type(rl), path)
        cls = sub_class(f)
        if cls is not None:  # a toggle: on keeps what is there
            v = (get_path(rl, path) or cls()) if v else None
        rl = set_path(rl, path, v)
    return rl


def read_by(method: str, rl: dict) -> dict:
    """The options of ``rl`` (``{"dotted RLConfig path": value}``) that a run of suite method
    ``method`` reads: not one its method never reads (:func:`kgrl.config.read_by`), nor one
    under a part its state leaves out (the phase's for the position state and the naive
    learner); DDPG and CMA-ES read none."""
    from kgrl.config import absent_ancestor, leaf_field
    from kgrl.learn.rl_config import RLConfig

    if method not in ("guided", "guided_phase", "naive", "knowledge"):
        return {}
    run_method = "guided" if method == "guided_phase" else method
    state = "phase" if method == "guided_phase" else rl.get("state", "position")
    learner = "naive" if method == "naive" else "guided"
    base = RLConfig(method=learner, state="position" if learner == "naive" and state == "phase" else state)
    out = {}
    for path, v in rl.items():
        methods = leaf_field(RLConfig, path).metadata.get("methods")
        if methods and run_method not in methods:
            continue
        if path != "state" and absent_ancestor(base, path) is not None:
            continue
        out[path] = v
    return out


def make_jobs(out: Path, sweep: Sweep) -> tuple[list[dict], list[dict]]:
    """(first wave, second wave) of job dicts: every method × seed × shape × demonstration
    profile of ``sweep``, each checked before any run (its shape readable, its options read
    by some run of the sweep, every run's config valid)."""
    shapes = _checked_shapes(sweep.shapes)
    _check_names(sweep)
    rl = dict(sweep.rl or {})
    _check_rl(rl, sweep.methods)
    first, second = _wave_jobs(out, sweep, shapes, rl)
    _add_knowledge_runs(first, second)
    if rl:  # every run's config with them, before the first run starts
        for job in (j for j in first + second if read_by(j["method"], rl)):
            try:
                _run_config(job)
            except ConfigError as exc:
                raise ConfigError(f"the sweep's RL options, {job['method']} on {job['shape']}: {exc}") from None
    return first, second


def _checked_shapes(shapes) -> list:
    """``shapes`` with ``all`` expanded to the suite (:data:`kgrl.task.shapes.SHAPES`), every
    stroke read once so that a bad one stops the sweep before its first run."""
    from kgrl.task.shapes import SHAPES, standard

    shapes = [s for x in shapes for s in (SHAPES if str(x) == "all" else [x])]
    for sh in shapes:  # every stroke readable before the first run starts
        if sh:
            try:
                standard(sh, option="--shapes")
            except ConfigError as exc:
                raise ConfigError(f"--shapes: {exc}") from None
    return shapes


def _check_names(sweep: Sweep) -> None:
    """Refuse an unknown demonstration profile, method or preset."""
    from kgrl.task.demos import PROFILES

    bad_p = set(sweep.profiles) - set(PROFILES)
    if bad_p:
        raise ConfigError(f"unknown demonstration profile(s) {sorted(bad_p)}; valid: {list(PROFILES)}")
    bad = set(sweep.methods) - set(METHODS)
    if bad:
        raise ConfigError(f"unknown method(s) {sorted(bad)}; valid: {list(METHODS)}")
    if sweep.preset not in PRESETS:
        raise ConfigError(f"preset must be one of {PRESETS}, got {sweep.preset!r}")


def _check_rl(rl: dict, methods) -> None:
    """Refuse the sweep's RL options ``rl`` if they set a run's method or seed, name no
    valid RLConfig field or value, or are read by none of ``methods``."""
    from kgrl.learn.rl_config import RLConfig

    if {"method", "seed"} & set(rl):
        raise ConfigError(
            f"the sweep's RL options may not set {sorted({'method', 'seed'} & set(rl))}: "
            "each run's method and seed are the sweep's"
        )
    if rl:
        with_options(RLConfig(), rl)  # unknown or out of range: an error now
        unread = sorted(set(rl) - {k for m in methods for k in read_by(m, rl)})
        if unread:  # an option no run of the sweep would read is refused, not ignored
            raise ConfigError(
                f"the sweep's RL option(s) {unread} are read by none of its methods "
                f"{list(methods)} (guided RL reads every one)"
            )


def _wave_jobs(out: Path, sweep: Sweep, shapes: list, rl: dict) -> tuple[list[dict], list[dict]]:
    """The jobs of the sweep's methods: guided DDPG (experiment 3) in the second wave, after
    the knowledge run ``knowledge_run`` it starts from; every other in the first."""
    first, second = [], []
    for shape, profile in ((s, p) for s in shapes for p in sweep.profiles):
        name = "flower" if not shape else Path(shape).stem
        if profile != "paper":
            name = f"{name}-{profile}"
        for seed in sweep.seeds:
            base = {
                "seed": int(seed),
                "shape": name,
                "shape_path": str(shape),
                "preset": sweep.preset,
                "demo_profile": profile,
                "need_mlp": "ddpg_guided" in sweep.methods,
                **({"rl": rl} if rl else {}),
            }
            for m in sweep.methods:
                job = {**base, "method": m, "out": str(out / name / f"{m}_s{seed}")}
                if m == "ddpg_guided":
                    job["knowledge_run"] = str(out / name / f"knowledge_s{seed}")
                    second.append(job)
                else:
                    first.append(job)
    return first, second


def _add_knowledge_runs(first: list[dict], second: list[dict]) -> None:
    """Append to ``first`` the knowledge runs (experiment 5) that ``second``'s jobs need and
    the sweep does not run itself: experiment 3 starts from experiment 5's network."""
    need = {j["knowledge_run"] for j in second}
    have = {j["out"] for j in first if j["method"] == "knowledge"}
    for n in sorted(need - have):  # experiment 3 needs experiment 5's network
        j = next(x for x in second if x["knowledge_run"] == n)
        first.append(
            {
                **{
                    k: j[k]
                    for k in ("seed", "shape", "shape_path", "preset", "demo_profile", "need_mlp", "rl")
                    if k in j
                },
                "method": "knowledge",
                "out": n,
            }
        )


DRAWN = ("coverage", "closed", "precision", "stray_length", "length_ratio", "wobble")
"""The figures of a BC policy's drawing (to its learned stop) the suite keeps per run."""


def _drawn_row(drawn: dict | None, demos_wobble: float | None) -> dict:
    """``bc_drawn_*`` of a run's BC drawing (:data:`DRAWN`) and its demonstrations' wobble."""
    if not drawn:
        return {}
    row = {f"bc_drawn_{k}": float(drawn[k]) for k in DRAWN if k in drawn}
    if demos_wobble is not None:
        row["demos_wobble"] = float(demos_wobble)
    return row


def summarise(results: list[dict]) -> dict:
    """Mean ± sd over seeds per shape and method of the headline numbers."""
    table: dict = {}
    for r in results:
        if r["status"] != "ok":
            continue
        key = (r["shape"], r["method"])
        f = r["final"]
        row = {
            "mean_return": f.get("mean_return", np.nan),
            "start_return": f.get("start_return", np.nan),
            "coverage": f.get("coverage", np.nan),
            "closed": float(bool(f.get("closed"))),
            "wall_time_s": r["wall_time_s"],
            "env_steps": r.get("env_steps", np.nan),
        }
        if r.get("curve"):
            row["first_mean_return"] = r["curve"][0]
        if "bc" in r:
            row.update(
                {
                    f"bc_{k}": (float(bool(r["bc"][k])) if k == "closed" else r["bc"][k])
                    for k in ("mean_return", "start_return", "coverage", "closed")
                }
            )
            demo = r["bc"].get("from_demos_start")
            if demo:  # the same network drawn from the demonstrations' start
                row["bc_coverage_demos"] = demo["coverage"]
            if r.get("reference_score"):  # the BC drawing's return as a fraction of tracing the stroke
                row["bc_return_fraction"] = r["bc"]["start_return"] / r["reference_score"]
            row.update(_drawn_row(r["bc"].get("drawn"), r.get("demos_wobble")))
        table.setdefault(key, []).append(row)
    out: dict = {}
    for (shape, method), rows in table.items():
        stats = {}
        for k in rows[0]:
            v = np.array([r.get(k, np.nan) for r in rows], dtype=float)
            fin = np.isfinite(v).any()
            stats[k] = {
                "mean": float(np.nanmean(v)) if fin else None,
                "sd": float(np.nanstd(v)) if fin else None,
                "min": float(np.nanmin(v)) if fin else None,
                "max": float(np.nanmax(v)) if fin else None,
                "n": int(len(v)),
            }
        out.setdefault(shape, {})[method] = stats
    return out


def run_suite(out: str | Path, sweep: Sweep = Sweep(), backend: Backend = Backend(), progress: bool = False) -> dict:
    """Run every job of ``sweep`` (:func:`make_jobs`) on ``backend``, then write
    ``metrics.json`` and ``report.md`` in ``out``; ``progress``: a bar over the runs as they
    end. The runs started and each one's result go to this module's logger
    (:mod:`kgrl.messages`)."""
    from kgrl.experiments.report import write_report
    from kgrl.io import atomic_write_json
    from kgrl.progress import run_bar

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    first, second = make_jobs(out, sweep)
    log.info(
        f"{len(first) + len(second)} runs on backend {backend.kind!r} ({backend.workers} workers): "
        f"{len(first)} first, {len(second)} after experiment 5"
    )
    with run_bar(len(first) + len(second), "runs", progress) as on_done:
        results = run_graph(first, second, backend.kind, backend.address, backend.workers, on_done=on_done)
    for r in results:
        log.info(_result_line(r))
    summary = summarise(results)
    meta = _meta(sweep, backend, time.perf_counter() - t0)
    slim = [{k: v for k, v in r.items() if k != "traceback"} for r in results]
    atomic_write_json(
        out / "metrics.json",
        {"meta": meta, "summary": summary, "runs": slim, "failed": [r for r in results if r["status"] != "ok"]},
    )
    write_report(out, summary, results, meta)
    return {"meta": meta, "summary": summary, "runs": results}


def _result_line(r: dict) -> str:
    """One run's line: its method, seed and shape, status, score (or error) and seconds."""
    f = r.get("final", {})
    score = (
        f"mean return {f['mean_return']:.0f}"
        if "mean_return" in f
        else f"return from the demos' start {f.get('start_return', float('nan')):.0f}"
    )
    return (
        f"  {r['method']:>12} seed {r['seed']} {r['shape']}: {r['status']}"
        + (f", {score}" if r["status"] == "ok" else f" — {r['error']}")
        + f" ({r['job_time_s']:.0f} s)"
    )


def _meta(sweep: Sweep, backend: Backend, wall_time_s: float) -> dict:
    """``metrics.json``'s ``meta``: what the suite ran, where, in how many seconds, and the
    provenance."""
    return {
        "preset": sweep.preset,
        "seeds": list(sweep.seeds),
        "methods": list(sweep.methods),
        "shapes": list(sweep.shapes),
        "profiles": list(sweep.profiles),
        "rl": dict(sweep.rl or {}),
        "backend": backend.kind,
        "wall_time_s": wall_time_s,
        "provenance": provenance(),
    }


__all__ = [
    "Sweep",
    "Backend",
    "METHODS",
    "PAPER_METHODS",
    "PRESETS",
    "COST_ORDER",
    "run_job",
    "run_jobs",
    "run_graph",
    "make_jobs",
    "read_by",
    "summarise",
    "run_suite",
]
