"""``kgrl deploy``: a drawing, or the closed-loop policy, executed on a Franka (libfranka via
franky) — see :mod:`robot.arm.execute` and :mod:`robot.arm.closed_loop`."""

from __future__ import annotations

import sys
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import numpy as np

from kgrl.cli.common import a_path, out_folder
from kgrl.config import add_dataclass_args, dataclass_from_args
from robot.commands.options import add_scene_options, draw_config_from_args
from robot.online.policy import load_policy


def _dry_run(out, plan: dict) -> int:
    """``--dry-run``: the checked plan written as ``deploy_plan.json``; nothing commanded."""
    from kgrl.io import atomic_write_json

    Path(out).mkdir(parents=True, exist_ok=True)
    atomic_write_json(Path(out) / "deploy_plan.json", plan)
    print(f"dry run: nothing commanded; the plan is in {out}/deploy_plan.json")
    return 0


def workspace_box(scene, q: np.ndarray) -> tuple[list, list]:
    """The pen tip's bounding box ``(lo, hi)`` in the robot's base frame (m) over the joint
    positions ``q (n, 7)`` it will be commanded through."""
    from robot.arm.report import tip_positions

    tip = tip_positions(scene, np.asarray(q)[:: max(len(q) // 2000, 1)])
    return tip.min(axis=0).round(4).tolist(), tip.max(axis=0).round(4).tolist()


def confirm(plan: dict, yes: bool, ask=input, stdin=None) -> None:
    """Ask before any motion: the plan (host, model, duration at --speed, approach distance,
    the pen's workspace box in the base frame) is printed, then the user types the host or
    ``yes``. Without a terminal the deploy is refused unless ``--yes`` was given.

    Raises:
        DeployRefused: answered otherwise, end of input, or no terminal without ``--yes`` —
            before anything is commanded.
    """
    from robot.arm.execute import DeployRefused

    lo, hi = plan["pen_box_m"]
    print(
        f"about to move the {plan['robot_model']} at {plan['host']}:\n"
        f"  stroke {plan['duration_s']:.1f} s at speed {plan['speed']:g}; approach "
        f"{plan['start_distance_rad'] if plan['approach'] else 0:.3f} rad (largest joint) first\n"
        f"  pen tip within x [{lo[0]:.3f}, {hi[0]:.3f}] y [{lo[1]:.3f}, {hi[1]:.3f}] "
        f"z [{lo[2]:.3f}, {hi[2]:.3f}] m (robot base frame)",
        flush=True,
    )
    if yes:
        print("--yes: going ahead", flush=True)
        return
    stdin = sys.stdin if stdin is None else stdin
    if not (stdin is not None and stdin.isatty()):
        raise DeployRefused("no terminal to confirm on: pass --yes to deploy without asking — robot not moved")
    try:
        answer = ask(f"type the host ({plan['host']}) or 'yes' to move the robot: ")
    except (EOFError, KeyboardInterrupt):
        raise DeployRefused("not confirmed (end of input) — robot not moved") from None
    if answer.strip() not in ("yes", plan["host"]):
        raise DeployRefused(f"not confirmed ({answer.strip()!r}) — robot not moved")


def scene_options_given(args) -> list[str]:
    """The paper/pen/motion/IK/loop options set on the command line (they act only on a
    closed-loop deploy: a drawing folder carries its own)."""
    import dataclasses

    from kgrl.config import option_name
    from robot.control.ik import ControlConfig
    from robot.control.motion import MotionConfig
    from robot.online.loop import LoopConfig
    from robot.scene.build import PenConfig
    from robot.scene.mapping import PaperLayout

    out = []
    for cls, prefix in (
        (PaperLayout, "paper_"),
        (PenConfig, "pen_"),
        (MotionConfig, "motion_"),
        (ControlConfig, "ik_"),
        (LoopConfig, "loop_"),
    ):
        out += [
            option_name(prefix, f.name)
            for f in dataclasses.fields(cls)
            if getattr(args, prefix + f.name, None) is not None
        ]
    return out


def _ratio(x) -> str:
    return "n/a" if x is None else f"{x:.3f}"


class _Bar:
    """A tqdm bar over the stroke's robot time (seconds), or nothing with --no-progress."""

    def __init__(self, off: bool):
        self.bar, self.off = None, off

    def update(self, t: float, total: float) -> None:
        if self.off:
            return
        if self.bar is None:
            from kgrl.progress import progress_bar

            self.bar = progress_bar(
                total=round(total, 1),
                desc="stroke",
                unit="s",
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s of robot time",
            )
        self.bar.update(round(t, 1) - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


@contextmanager
def _scheduler(plan: dict, config):
    """The streaming loop at ``--priority`` for the motion only (say when not permitted);
    normal scheduling again for what follows (:func:`robot.arm.connection.realtime`)."""
    from robot.arm.connection import realtime

    with realtime(config.priority) as words:
        plan["scheduler"] = words
        if not words.startswith("SCHED_RR") and config.priority:
            print(f"kgrl deploy: {words}", file=sys.stderr)
        yield


def _drawing_sources(run: Path, args):
    """A drawing run's strokes for the closed loop: ``(DrawingTask, [(task, ClosedLoop)] in
    the drawing's order, the canvas config)`` — the order ``kgrl draw --policy RUN`` draws
    them in (:func:`robot.jobs.drawing.stroke_order`)."""
    from kgrl.experiments.drawing import load_drawing_run
    from kgrl.task.drawing import DrawingTask
    from robot.jobs.drawing import stroke_order, stroke_policies
    from robot.online.loop import ClosedLoop

    d = load_drawing_run(run)
    loaded, paths = stroke_policies(run, d, args.style)
    tasks = [lp.task for lp in loaded]
    order = stroke_order(tasks, paths, draw_config_from_args(args))
    sources = [
        (
            tasks[k],
            ClosedLoop.of(loaded[k], f"closed-loop {loaded[k].description} of {d['strokes'][k]['name']}"),
        )
        for k in order
    ]
    return DrawingTask(tasks), sources, tasks[0].config


def cmd_deploy(args) -> int:
    """Check, then (unless --dry-run) execute a drawing on the arm at --host and measure it.
    A franky exception that escapes the steps below is one line naming what to check
    (:func:`robot.arm.connection.explain`), never a traceback."""
    from kgrl.errors import RobotError
    from robot.arm.connection import explain, franky_exceptions

    try:
        return _deploy(args)
    except franky_exceptions() as exc:
        raise RobotError(explain(args.host, exc, "talking to the robot")) from None


def _deploy(args) -> int:
    """``kgrl deploy DRAW_DIR``: a recorded drawing replayed on the arm (``--policy RUN
    --closed-loop``: :func:`_deploy_closed_loop`); the exit status."""
    from robot.arm.connection import connect
    from robot.arm.execute import DeployConfig, DeployInterrupted, Drawing, check
    from robot.arm.report import Deployed
    from robot.jobs.draw import draw_config_from_dict, read_task
    from robot.scene.build import build_scene

    config = dataclass_from_args(DeployConfig, args)
    if not -0.01 <= args.ink_height <= 0.01:
        from kgrl.errors import ConfigError

        raise ConfigError(f"--ink-height must be in [-0.01, 0.01] m, got {args.ink_height}")
    if args.policy or args.closed_loop:
        return _deploy_closed_loop(args, config)
    _refuse_for_a_recording(args)
    drawing = Drawing.load(args.draw_dir)
    task = read_task(drawing.folder)
    dcfg = draw_config_from_dict(drawing.score.get("config", {}), str(drawing.folder / "score.json"))
    out = args.out or drawing.folder / "deploy"
    franka = connect(args.host, config.connect_timeout, realtime=args.realtime)
    plan = check(drawing, franka, config)
    print(
        f"{franka.model} at {franka.host}: {plan['n_samples']} samples, {plan['duration_s']:.1f} s at "
        f"speed {config.speed:g}; limits OK (worst margin {plan['limits']['worst_margin']:.2f}); start "
        f"{plan['start_distance_rad']:.3f} rad away" + (" -> approach first" if plan["approach"] else "")
    )
    scene = build_scene(dcfg.layout, dcfg.pen)
    plan["pen_box_m"] = workspace_box(scene, drawing.q)
    if args.dry_run:
        return _dry_run(out, plan)
    confirm(plan, args.yes)
    deployed = Deployed(drawing, scene, task, dcfg.layout, _commanded(drawing.folder))
    try:
        rec = _stream_drawing(drawing, franka, config, plan, args.no_progress)
    except DeployInterrupted as exc:
        if exc.record:
            exc.record.setdefault("plan", {})["scheduler"] = plan.get("scheduler")
            _write_report(out, exc.record, deployed, config, franka, args)
        print(f"kgrl deploy: {exc}; what was measured is in {out}", file=sys.stderr)
        return exc.exit_code
    rec.setdefault("plan", {})["scheduler"] = plan["scheduler"]
    r = _write_report(out, rec, deployed, config, franka, args)
    print(
        f"deployed in {r['total_s']:.1f} s: pen-tip error RMS {r['tip_error_mm_rms']:.2f} mm (max "
        f"{r['tip_error_mm_max']:.2f} mm), joints max {r['joint_error_rad_max']:.4f} rad; ink score "
        f"{r['ink_score']:.0f} (ratio {r['ink_ratio']:.3f}; simulated {_ratio(r['simulated'].get('ink_ratio'))}) "
        f"-> {out}/deploy.json, deploy.png" + ("" if args.no_rerun else ", deploy.rrd")
    )
    return 0


def _refuse_for_a_recording(args) -> None:
    """Refuse what a recorded drawing cannot take: no DRAW_DIR, ``--style``, or scene options
    (it is replayed with its own paper, pen, motion and IK settings)."""
    from kgrl.errors import ConfigError

    if args.draw_dir is None:
        raise ConfigError("give a `kgrl draw` folder (DRAW_DIR), or --policy RUN --closed-loop")
    if args.style is not None:
        raise ConfigError(
            f"--style: picks the network of a --policy RUN --closed-loop deploy; a "
            f"recorded drawing ({args.draw_dir}) replays the joints it was drawn with"
        )
    given = scene_options_given(args)
    if given:
        raise ConfigError(
            f"{', '.join(given)}: a recorded drawing ({args.draw_dir}) is deployed as it "
            "was drawn, with its own paper, pen, motion and IK settings; redraw it with "
            "`kgrl draw ... --out DIR` using these options, or deploy --policy RUN "
            "--closed-loop, where they act"
        )


def _commanded(folder: Path):
    """The commanded canvas path of a drawing folder's ``paths.npz``: one array, or for a
    drawing of several strokes a list of them, in the order drawn."""
    from kgrl.io import load_npz

    paths = load_npz(folder / "paths.npz", keys=("commanded",))
    per_stroke = sorted((k for k in paths if k.startswith("commanded_")), key=lambda k: int(k.split("_")[1]))
    return [paths[k] for k in per_stroke] if per_stroke else paths["commanded"]


def _stream_drawing(drawing, franka, config, plan: dict, no_progress: bool) -> dict:
    """The recorded drawing executed on the arm (:func:`robot.arm.execute.execute`) at the
    stream's priority, with a progress bar over its robot time unless ``no_progress``."""
    from robot.arm.execute import execute

    bar = _Bar(no_progress)
    try:
        with _scheduler(plan, config):
            return execute(
                drawing,
                franka,
                config,
                on_stream=lambda: print("streaming the stroke (Ctrl-C stops the robot)", flush=True),
                on_progress=bar.update,
            )
    finally:
        bar.close()


def _write_report(out, rec: dict, deployed, config, franka, args) -> dict:
    """``deploy.json`` and its companions in ``out`` (:func:`robot.arm.report.write`), with
    ``--ink-height`` and without ``deploy.rrd`` under ``--no-rerun``."""
    from robot.arm.report import write

    return write(Path(out), rec, deployed, config, franka, rerun=not args.no_rerun, ink_height=args.ink_height)


class _PolicyRun(NamedTuple):
    """What :func:`robot.arm.report.write` reads of a drawing folder, for a closed loop: the
    run's folder and no simulated score."""

    folder: Path
    score: dict


def _deploy_closed_loop(args, config) -> int:
    """``kgrl deploy --policy RUN --closed-loop``: rehearse in simulation, then run on the arm."""
    from robot.arm.closed_loop import rehearse, run_closed_loop
    from robot.arm.connection import connect
    from robot.arm.execute import DeployInterrupted
    from robot.arm.report import Deployed
    from robot.online.loop import LoopConfig
    from robot.scene.build import build_scene

    _refuse_for_a_closed_loop(args)
    out = Path(args.out or Path(args.policy) / "deploy")
    drawing = (Path(args.policy) / "drawing.json").is_file()
    task, source, sized = _closed_loop_sources(args, drawing)
    dcfg = _closed_loop_config(args, sized, config.speed)
    loop = dataclass_from_args(LoopConfig, args, prefix="loop_")
    franka = connect(args.host, config.connect_timeout, realtime=args.realtime)
    plan = rehearse(task, source, dcfg, config, franka, loop)
    what_drawn = f"{len(source)} strokes, " if drawing else ""
    print(
        f"{franka.model} at {franka.host}: closed loop rehearsed in simulation ({what_drawn}{plan['duration_s']:.1f} s); "
        f"limits OK (worst margin {plan['limits']['worst_margin']:.2f}); start {plan['start_distance_rad']:.3f} "
        "rad from home" + (" -> approach first" if plan["approach"] else "")
    )
    scene = build_scene(dcfg.layout, dcfg.pen)
    plan["pen_box_m"] = workspace_box(scene, np.asarray(plan.pop("q_rehearsed")))
    if args.dry_run:
        return _dry_run(out, plan)
    confirm(plan, args.yes)
    import torch

    torch.set_num_threads(1)  # a small network; no torch pool inheriting the stream's priority
    deployed = Deployed(_PolicyRun(Path(args.policy), {}), scene, task, dcfg.layout, np.zeros((2, 2)))
    print("drawing in closed loop (Ctrl-C stops the robot)", flush=True)
    try:
        with _scheduler(plan, config):
            rec = run_closed_loop(task, source, dcfg, config, franka, loop, plan)
    except DeployInterrupted as exc:
        if exc.record and len(exc.record.get("t", [])) > 1:
            _write_report(out, exc.record, deployed, config, franka, args)
        print(f"kgrl deploy: {exc}; the robot was braked; what was measured is in {out}", file=sys.stderr)
        return exc.exit_code
    r = _write_report(out, rec, deployed._replace(commanded=rec["commanded"]), config, franka, args)
    print(
        f"closed loop on the arm in {r['total_s']:.1f} s: {rec['steps']} policy steps, {rec['waits']} waits, "
        f"ended: {rec['end']}; pen-tip error RMS {r['tip_error_mm_rms']:.2f} mm; ink score "
        f"{r['ink_score']:.0f} (ratio {r['ink_ratio']:.3f}) -> {out}/deploy.json, deploy.png"
        + ("" if args.no_rerun else ", deploy.rrd")
    )
    return 0


def _refuse_for_a_closed_loop(args) -> None:
    """``--policy`` needs ``--closed-loop`` (and the other way round), and no DRAW_DIR."""
    from kgrl.errors import ConfigError

    if not (args.policy and args.closed_loop):
        raise ConfigError(
            "--policy deploys closed loop (--policy RUN --closed-loop); to replay a policy "
            "open loop, draw it first (kgrl draw --policy RUN --out D) and deploy D"
        )
    if args.draw_dir is not None:
        raise ConfigError("give either DRAW_DIR or --policy RUN --closed-loop, not both")


def _closed_loop_sources(args, drawing: bool):
    """``(task, source, canvas config)`` of ``--policy RUN``: one stroke's closed loop, or for a
    ``drawing`` run every stroke's, in the drawing's order (:func:`_drawing_sources`)."""
    from robot.online.loop import ClosedLoop

    if drawing:  # a drawing of several strokes: each stroke's policy, in the drawing's order
        return _drawing_sources(Path(args.policy), args)
    lp = load_policy(args.policy, args.style)
    return lp.task, ClosedLoop.of(lp, f"closed-loop {lp.description} of run {args.policy}"), lp.task.config


def _closed_loop_config(args, sized, speed: float):
    """The draw config of a closed-loop deploy: the scene options, the paper's canvas sized to
    ``sized`` (a task config, canvas units), the drawing and travel speeds (m/s) times ``speed``."""
    from dataclasses import replace

    dcfg = draw_config_from_args(args)
    return replace(
        dcfg,
        layout=replace(dcfg.layout, canvas_width=sized.width, canvas_height=sized.height),
        motion=replace(
            dcfg.motion,
            draw_speed=dcfg.motion.draw_speed * speed,
            travel_speed=dcfg.motion.travel_speed * speed,
        ),
    )


def register_deploy(sub) -> None:
    from robot.arm.execute import DeployConfig
    from robot.online.loop import LoopConfig

    p = sub.add_parser(
        "deploy",
        help="execute a `kgrl draw` folder on a Franka (libfranka via franky) and measure it",
        description="Connects to the robot at --host, checks the drawing's joint trajectory "
        "against the robot's limits and pose, then approaches, streams the stroke with its "
        "timing, returns, and scores what the robot's measured joints drew. Try --dry-run first.",
    )
    p.add_argument("draw_dir", type=a_path, nargs="?", default=None, help="output folder of `kgrl draw`")
    p.add_argument(
        "--policy",
        type=a_path,
        default=None,
        help="a `kgrl train` run: with --closed-loop, its BC network drives the arm from the robot's measured joints",
    )
    p.add_argument("--closed-loop", action="store_true", help="see --policy")
    p.add_argument("--style", default=None, help="BC network style of --policy (default: the run's first)")
    p.add_argument("--host", required=True, help="the robot's FCI address (franky-sim: 127.0.0.1)")
    p.add_argument("--dry-run", action="store_true", help="connect and check only; command no motion")
    p.add_argument(
        "--yes",
        action="store_true",
        help="do not ask before moving the robot (otherwise "
        "the plan is shown and you type the host or 'yes'; without a terminal it refuses)",
    )
    p.add_argument(
        "--realtime", action="store_true", help="demand a real-time kernel (libfranka RealtimeConfig.Enforce)"
    )
    p.add_argument("--out", type=out_folder, default=None, help="output folder (default: DRAW_DIR/deploy)")
    p.add_argument("--no-rerun", action="store_true", help="skip deploy.rrd")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--ink-height",
        type=float,
        default=0.0,
        metavar="M",
        help="the measured pen site counts as inking at or below the paper surface + this, m "
        "(0: the sprung tip touches; e.g. 0.002 counts a tip within the 2 mm press depth)",
    )
    add_dataclass_args(p, DeployConfig)
    add_dataclass_args(p, LoopConfig, prefix="loop_")
    add_scene_options(p)
    p.set_defaults(func=cmd_deploy)


__all__ = ["register_deploy", "cmd_deploy"]
