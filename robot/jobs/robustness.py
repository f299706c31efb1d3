"""Robustness of a learned policy on the arm: disturbances × controllers × seeded trials.

Controllers (all through :func:`robot.online.loop.run`, so the same IK, servos and smoothing):

* ``closed_loop`` — the run's BC network reading the pen's measured position
  (:class:`robot.online.loop.ClosedLoop`);
* ``open_loop_replay`` — that policy's undisturbed canvas path, replayed;
* ``promp_mean`` — the demonstrations' ProMP mean, replayed;
* ``cmaes`` — a CMA-ES stroke (``best_path.npz`` of a suite's CMA-ES run, or a path file),
  replayed, when given.

Trial *i* of every controller uses disturbance seed *i*, so all controllers meet the same
push, displaced start, slip or lift. Scores: the ink score as a fraction of the task's
reference score (tracing the standard trajectory), the ink's coverage of the standard and
whether it closes (the evaluation's rules), the largest tracking error of the trace, and the
Franka limits on the executed joints and on the set-points. "Kept" is a cell's mean ink
fraction over the same controller's undisturbed one.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from kgrl.errors import ConfigError, RunFolderError
from kgrl.io import atomic_write_bytes, atomic_write_json
from robot.jobs.draw import DrawConfig
from robot.online.disturb import KINDS, DisturbConfig
from robot.online.loop import LoopConfig

CONTROLLERS = ("closed_loop", "open_loop_replay", "promp_mean", "cmaes")


@dataclass(frozen=True)
class RobustnessConfig:
    """What to try."""

    kinds: tuple[str, ...] = ("push", "start", "slip", "lift")
    """Disturbances (each against the undisturbed run of every controller)."""
    trials: int = 10
    """Seeded trials per disturbance and controller."""
    style: str = ""
    """BC network style ("" = the run's first)."""
    workers: int = 0
    """Processes (0: one per core)."""
    disturb: DisturbConfig = field(default_factory=DisturbConfig)
    """Magnitudes of the disturbances (``kind`` and ``seed`` are set per trial)."""
    loop: LoopConfig = field(default_factory=LoopConfig)
    draw: DrawConfig = field(default_factory=lambda: DrawConfig(video=False, rerun=False))

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise ConfigError(f"trials must be >= 1, got {self.trials}", field="trials")
        bad = [k for k in self.kinds if k not in KINDS or k == "none"]
        if bad or not self.kinds:
            raise ConfigError(f"unknown disturbance(s) {bad}; choose from {', '.join(KINDS[1:])}", field="kinds")


def load_cmaes_path(spec: str | Path, task_config) -> np.ndarray:
    """A CMA-ES stroke: ``best_path.npz`` in a run folder, or a CSV/NPZ path file."""
    from kgrl.io import load_npz
    from kgrl.task import load_trajectory_file

    p = Path(spec)
    if p.is_dir():
        f = p / "best_path.npz"
        if not f.exists():
            raise RunFolderError(f"{p}: no best_path.npz (a CMA-ES run of `kgrl experiments`)")
        path = load_npz(f, keys=("path",))["path"]
        if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2:
            raise RunFolderError(f"{f}: path must be (n >= 2, 2), got {path.shape}")
        return path
    return load_trajectory_file(p, task_config)


_W: dict = {}  # per worker process: the scene, controller and sources, built once


def _init(run_dir: str, style: str, cmaes: str | None, draw_cfg: DrawConfig) -> None:

    from robot.control.ik import Controller
    from robot.online.loop import ClosedLoop, OpenLoop
    from robot.online.policy import load_policy, policy_path
    from robot.scene.build import build_scene

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    lp = load_policy(run_dir, style or None)
    task, know, what = lp.task, lp.know, lp.description
    lay = replace(draw_cfg.layout, canvas_width=task.config.width, canvas_height=task.config.height)
    scene = build_scene(lay, draw_cfg.pen)
    path, _ = policy_path(lp)
    sources = {
        "closed_loop": ClosedLoop.of(lp, f"closed-loop {what}"),
        "open_loop_replay": OpenLoop(path, f"open-loop replay of the {what}'s path"),
        "promp_mean": OpenLoop(know.stages.mean_traj, "open-loop ProMP mean"),
    }
    if cmaes:
        sources["cmaes"] = OpenLoop(load_cmaes_path(cmaes, task.config), "open-loop CMA-ES stroke")
    _W.update(
        task=task,
        scene=scene,
        ctl=Controller(scene, draw_cfg.control),
        lay=lay,
        motion=draw_cfg.motion,
        sources=sources,
    )


def trial(job: dict) -> dict:
    """One (controller, disturbance, seed) in a worker set up by :func:`_init`."""
    from robot.control.limits import check_joint_trajectory
    from robot.online.loop import Arm, run
    from robot.recording.ink import score_execution

    w = _W
    task, lay = w["task"], w["lay"]
    d = replace(job["disturb"], kind=job["kind"], seed=job["seed"])
    t0 = time.perf_counter()
    r = run(Arm(w["scene"], w["ctl"], lay, w["motion"]), task, w["sources"][job["controller"]], d, job["loop"])
    wall = time.perf_counter() - t0
    exe = r.execution
    trace = r.plan.phase == r.plan.PHASES.index("trace")
    ink = score_execution(task, lay, exe, r.plan, w["scene"].model.opt.timestep)
    track = np.linalg.norm(exe.site_actual - exe.site_target, axis=1)[trace]
    return {
        **{k: job[k] for k in ("controller", "kind", "seed")},
        "ink_fraction": ink.figures["ink_fraction_of_reference"],
        "ink_coverage": ink.figures["ink_coverage"],
        "closed": bool(ink.figures["ink_closed"]),
        "tracking_mm_max": float(track.max() * 1e3) if len(track) else 0.0,
        "joint_limits_ok": check_joint_trajectory(exe.t, exe.q)["ok"],
        "setpoint_limits_ok": check_joint_trajectory(exe.t, r.setpoints)["ok"],
        "realtime_factor": float(exe.t[-1] / wall),
        "steps": r.steps,
        "waits": r.waits,
        "end": r.end_reason,
        "event": r.disturbance.event(),
        "ink": [s.tolist() for s in ink.ink_canvas] if job["seed"] == 0 else None,
    }


def summarise(rows: list[dict]) -> dict:
    """Per (kind, controller): mean/min ink fraction, coverage, closed share, worst tracking,
    limits, and what the cell keeps of the controller's undisturbed ink."""
    cells: dict = {}
    for r in rows:
        cells.setdefault(r["kind"], {}).setdefault(r["controller"], []).append(r)
    out: dict = {}
    for kind, by_ctl in cells.items():
        out[kind] = {}
        for ctl, rs in by_ctl.items():
            f = np.array([r["ink_fraction"] for r in rs])
            base = cells.get("none", {}).get(ctl)
            f0 = np.mean([r["ink_fraction"] for r in base]) if base else float("nan")
            out[kind][ctl] = {
                "trials": len(rs),
                "ink_fraction_mean": float(f.mean()),
                "ink_fraction_min": float(f.min()),
                "kept": float(f.mean() / f0) if f0 > 0 else float("nan"),
                "coverage_mean": float(np.mean([r["ink_coverage"] for r in rs])),
                "closed_share": float(np.mean([r["closed"] for r in rs])),
                "tracking_mm_max": float(max(r["tracking_mm_max"] for r in rs)),
                "joint_limits_ok": all(r["joint_limits_ok"] for r in rs),
                "setpoint_limits_ok": all(r["setpoint_limits_ok"] for r in rs),
                "realtime_factor_min": float(min(r["realtime_factor"] for r in rs)),
            }
    return out


def verdicts(summary: dict, kinds=("push", "start"), keep: float = 0.9) -> list[dict]:
    """Whether the closed loop is robust: under each of ``kinds`` the closed loop keeps >= ``keep``
    of its undisturbed ink on average and beats every open-loop controller."""
    out = []
    for kind in kinds:
        if kind not in summary or "closed_loop" not in summary[kind]:
            out.append({"kind": kind, "verdict": "not measured"})
            continue
        cl = summary[kind]["closed_loop"]
        others = {c: v["ink_fraction_mean"] for c, v in summary[kind].items() if c != "closed_loop"}
        beats = all(cl["ink_fraction_mean"] > v for v in others.values())
        ok = cl["kept"] >= keep and beats
        out.append(
            {
                "kind": kind,
                "kept": cl["kept"],
                "closed_loop": cl["ink_fraction_mean"],
                "open_loop": others,
                "beats_open_loop": beats,
                "keeps": cl["kept"] >= keep,
                "verdict": "met" if ok else "not met",
            }
        )
    return out


def contact_sheet(path: Path, task, rows: list[dict], controllers, kinds) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        len(kinds), len(controllers), figsize=(2.6 * len(controllers), 2.3 * len(kinds)), squeeze=False, dpi=90
    )
    std = task.standard.polyline()
    pick = {(r["kind"], r["controller"]): r for r in rows if r["ink"] is not None}
    for i, k in enumerate(kinds):
        for j, c in enumerate(controllers):
            ax = axes[i][j]
            ax.plot(std[:, 0], std[:, 1], color="0.85", lw=4)
            r = pick.get((k, c))
            if r:
                for s in r["ink"]:
                    s = np.asarray(s)
                    ax.plot(s[:, 0], s[:, 1], color="k", lw=0.9)
                ax.set_title(f"{k} / {c}\n{r['ink_fraction']:.2f} of ref", fontsize=7)
            lo, hi = std.min(0) - 40, std.max(0) + 40
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def robustness(
    run_dir: str | Path,
    out: str | Path,
    config: RobustnessConfig = RobustnessConfig(),
    cmaes: str | Path | None = None,
    progress: bool = True,
) -> dict:
    """Every disturbance × controller × trial; writes ``robustness.json``, ``robustness.md`` and
    ``robustness.png`` in ``out``; returns the JSON's content."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from kgrl.experiments.run import load_run_task
    from kgrl.provenance import provenance

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    task, _ = load_run_task(run_dir)  # fails early and clearly on a bad run folder
    controllers = [c for c in CONTROLLERS if c != "cmaes" or cmaes]
    if cmaes:
        load_cmaes_path(cmaes, task.config)
    kinds = ("none", *config.kinds)
    jobs = [
        {"controller": c, "kind": k, "seed": s, "disturb": config.disturb, "loop": config.loop}
        for k in kinds
        for c in controllers
        for s in range(1 if k == "none" else config.trials)
    ]
    n = config.workers or os.cpu_count() or 1
    t0 = time.perf_counter()
    init = (str(run_dir), config.style, str(cmaes) if cmaes else None, config.draw)
    with ProcessPoolExecutor(n, mp_context=mp.get_context("spawn"), initializer=_init, initargs=init) as ex:
        it = ex.map(trial, jobs)
        if progress:
            from kgrl.progress import progress_bar

            it = progress_bar(it, total=len(jobs), desc="robustness trials", unit="trial")
        rows = list(it)
    summary = summarise(rows)
    res = {
        "run": str(run_dir),
        "controllers": controllers,
        "kinds": list(kinds),
        "trials": config.trials,
        "summary": summary,
        "verdicts": verdicts(summary),
        "realtime_factor_closed_loop_min": min(r["realtime_factor"] for r in rows if r["controller"] == "closed_loop"),
        "realtime_factor_closed_loop_median": float(
            np.median([r["realtime_factor"] for r in rows if r["controller"] == "closed_loop"])
        ),
        "wall_time_s": time.perf_counter() - t0,
        "config": asdict(config),
        "trials_detail": [{k: v for k, v in r.items() if k != "ink"} for r in rows],
        "provenance": provenance(),
    }
    atomic_write_json(out / "robustness.json", res)
    contact_sheet(out / "robustness.png", task, rows, controllers, kinds)
    atomic_write_bytes(out / "robustness.md", report_md(res).encode())
    return res


def report_md(res: dict) -> str:
    lines = [
        f"# Robustness of {res['run']}",
        "",
        f"{res['trials']} seeded trials per disturbance and controller (1 undisturbed); ink as a "
        "fraction of the reference score (tracing the standard trajectory); kept = mean over the "
        "same controller's undisturbed ink.",
        "",
        "| disturbance | controller | ink mean | ink min | kept | coverage | closed | max tracking (mm) | limits: executed / set-points |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for kind, by_ctl in res["summary"].items():
        for c, v in by_ctl.items():
            lines.append(
                f"| {kind} | {c} | {v['ink_fraction_mean']:.3f} | {v['ink_fraction_min']:.3f} | "
                f"{v['kept']:.3f} | {v['coverage_mean']:.3f} | {v['closed_share']:.0%} | "
                f"{v['tracking_mm_max']:.1f} | {'ok' if v['joint_limits_ok'] else 'VIOLATED'} / "
                f"{'ok' if v['setpoint_limits_ok'] else 'VIOLATED'} |"
            )
    lines += ["", "## Target", ""]
    for v in res["verdicts"]:
        if v["verdict"] == "not measured":
            lines.append(f"* {v['kind']}: not measured")
            continue
        lines.append(
            f"* {v['kind']}: **{v['verdict']}** — the closed loop keeps {v['kept']:.3f} of its "
            f"undisturbed ink (target >= 0.9) and draws {v['closed_loop']:.3f} of the reference vs "
            + ", ".join(f"{c} {x:.3f}" for c, x in v["open_loop"].items())
        )
    lines += [
        "",
        f"IK + physics in closed loop: median {res['realtime_factor_closed_loop_median']:.0f}x real time "
        f"per trial (slowest {res['realtime_factor_closed_loop_min']:.0f}x, with every core busy); "
        f"{res['wall_time_s']:.0f} s in all.",
        "",
        "![drawings](robustness.png)",
        "",
    ]
    return "\n".join(lines)


__all__ = ["RobustnessConfig", "CONTROLLERS", "robustness", "summarise", "verdicts", "trial", "load_cmaes_path"]
