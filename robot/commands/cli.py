"""The robot subcommands of ``kgrl``: ``kgrl draw`` and ``kgrl demo``.

Plugged into the ``kgrl`` command through the ``kgrl.commands`` entry-point group
(``pyproject.toml``), so that :mod:`kgrl` itself never imports :mod:`robot`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from kgrl.cli.common import a_path, build_task, int_between, out_folder, positive_int, seed_int
from kgrl.config import add_dataclass_args, dataclass_from_args
from kgrl.task.canvas import MAX_EPISODE_STEPS
from robot.commands.options import (
    add_scene_options,
    demo_run_args,
    draw_config_from_args,
    finish_demo,
    limits_exit,
    refuse_unread,
)
from robot.online.policy import episode, load_policy, path_metrics, policy_path

os.environ.setdefault("MUJOCO_GL", "egl")


def _steps(text: str) -> int:
    v = positive_int(text)
    if v > MAX_EPISODE_STEPS:
        raise argparse.ArgumentTypeError(f"at most {MAX_EPISODE_STEPS:,} policy steps, got {v}")
    return v


def _add_draw_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-video", action="store_true", help="skip drawing.mp4")
    p.add_argument("--no-rerun", action="store_true", help="skip run.rrd")
    p.add_argument("--fps", type=positive_int, default=None, help="video frame rate (default 20)")
    p.add_argument(
        "--steps",
        type=_steps,
        default=None,
        help=f"policy steps (default: the episode length; at most {MAX_EPISODE_STEPS:,})",
    )
    p.add_argument(
        "--full-episode",
        action="store_true",
        help="draw all policy steps, not only up to where the stroke closes (or, "
        "if it never does, up to the last step that draws a new part of it)",
    )
    add_scene_options(p)


def _add_live_options(p: argparse.ArgumentParser) -> None:
    """Closed loop, disturbances, Rerun's script conventions, MuJoCo's viewer (``kgrl draw``)."""
    from robot.online.disturb import KINDS, DisturbConfig
    from robot.online.loop import LoopConfig

    p.add_argument(
        "--closed-loop",
        action="store_true",
        help="drive the arm with the --policy's network reading the pen's measured position "
        "(default for --policy: replay its path open loop)",
    )
    p.add_argument(
        "--disturb",
        dest="disturb_kind",
        default=None,
        metavar="KIND",
        help=f"a disturbance during the stroke: {', '.join(KINDS)} (seeded: --disturb-seed)",
    )
    add_dataclass_args(p, DisturbConfig, prefix="disturb_", skip=("kind",))
    add_dataclass_args(p, LoopConfig, prefix="loop_")
    g = p.add_argument_group("Rerun (as in rerun's own scripts; nothing listens unless --serve)")
    g.add_argument(
        "--connect",
        nargs="?",
        const="rerun+http://127.0.0.1:9876/proxy",
        default=None,
        metavar="URL",
        help="also stream the recording to a running viewer (default URL: "
        "rerun+http://127.0.0.1:9876/proxy, the viewer's own default)",
    )
    g.add_argument(
        "--serve",
        nargs="?",
        const="127.0.0.1",
        default=None,
        metavar="IP",
        help="also serve the recording over gRPC until Ctrl-C, on this machine only unless "
        "you name another address (open it with `rerun rerun+http://IP:PORT/proxy`)",
    )
    g.add_argument("--serve-port", type=positive_int, default=None, help="port of --serve (default 9876)")
    g.add_argument(
        "--save", type=a_path, default=None, metavar="RRD", help="where the .rrd goes (default: run.rrd in --out)"
    )
    p.add_argument(
        "--viewer", action="store_true", help="replay the drawing in MuJoCo's interactive viewer (needs a display)"
    )


def _check_display() -> None:
    from kgrl.errors import RobotError

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and sys.platform != "darwin":
        raise RobotError(
            "--viewer needs a display, and this session has none (DISPLAY and "
            "WAYLAND_DISPLAY are unset): watch drawing.mp4, or stream to Rerun with "
            "--serve / --connect"
        )


def _replay_in_viewer(out: Path, config) -> None:
    """The executed joints of ``out`` replayed at real time in ``mujoco.viewer``."""
    import mujoco
    import mujoco.viewer

    from kgrl.io import load_npz
    from robot.scene.build import build_scene

    jt = load_npz(out / "joint_trajectory.npz", keys=("t", "q"))
    scene = build_scene(config.layout, config.pen)
    data = mujoco.MjData(scene.model)
    with mujoco.viewer.launch_passive(scene.model, data) as v:
        t0 = time.perf_counter()
        for t, q in zip(jt["t"][::10], jt["q"][::10]):
            if not v.is_running():
                break
            data.qpos[scene.arm_qpos] = q
            mujoco.mj_forward(scene.model, data)
            v.sync()
            time.sleep(max(0.0, t - (time.perf_counter() - t0)))


def canvas_path_from_args(args):
    """``(task, path (n, 2), description)`` for the chosen source."""
    from kgrl.knowledge.cones import unit
    from kgrl.knowledge.extract import extract_knowledge
    from kgrl.task import generate_demos, load_demos, load_trajectory_file

    if args.policy:
        lp = load_policy(args.policy, args.style)
        path, m = policy_path(lp, args.steps, args.full_episode)
        return lp.task, path, f"{lp.description} of run {args.policy}: canvas {_figures(m)}"
    if args.path:
        task = build_task(args)
        return task, load_trajectory_file(args.path, task.config), f"path file {args.path}"
    task = build_task(args)
    if args.demos:
        demos = load_demos(args.demos, task.config)
    else:
        demos = generate_demos(task.standard, task_config=task.config)
    know = extract_knowledge(demos, task_config=task.config)
    if args.demos_mean:
        return task, know.stages.mean_traj, "mean of the demonstrations (ProMP mean)"
    rng = np.random.default_rng(0 if args.seed is None else args.seed)
    path = episode(task, lambda p: task.config.max_step * unit(know.knowledge_action(p, rng)), know.start, args.steps)
    return task, path, f"knowledge policy: canvas {_figures(path_metrics(task, path))}"


def _figures(m: dict) -> str:
    """A drawing's coverage, closure and what else it drew, in one phrase."""
    return (
        f"coverage {m['coverage']:.3f}, closed {m['closed']}, precision {m['precision']:.3f}, "
        f"stray {m['stray_length']:.0f} units, {m['length_ratio']:.2f}x the stroke's length, wobble {m['wobble']:.2f}"
    )


def print_score(s: dict, out) -> None:
    print(
        f"drawing in {out}: canvas score {s['canvas_score']:.0f}, ink score {s['ink_score']:.0f} "
        f"(ratio {s['ink_ratio']:.3f}); tracking RMS {s['rms_error_mm']:.3f} mm, max "
        f"{s['max_error_mm']:.3f} mm; {100 * s['inked_fraction']:.1f} % inked; force "
        f"{s['force_mean_n']:.2f} N mean / {s['force_max_n']:.2f} N max"
    )
    print(
        f"  {s['sim_time_s']:.1f} s simulated, IK + physics {s['realtime_factor']:.0f}x real time"
        + (f", {s['realtime_factor_with_rerun']:.0f}x with Rerun logging" if "realtime_factor_with_rerun" in s else "")
        + f"; joint limits {'OK' if s['joint_limits_ok'] else 'VIOLATED'} (worst margin "
        f"{s['joint_limits']['worst_margin']:.2f})"
    )
    if "ink_precision" in s:
        print(
            f"  the ink: coverage {s['ink_coverage']:.3f}, precision {s['ink_precision']:.3f}, stray "
            f"{s['ink_stray_length']:.0f} units, {s['ink_length_ratio']:.2f}x the stroke's length, wobble "
            f"{s['ink_wobble']:.2f} units"
        )
    tried = s.get("speeds_tried", [])
    if len(tried) > 1:
        print(
            f"  drawn at {100 * s['draw_speed_used']:.1f} cm/s: at "
            + ", ".join(f"{100 * x['draw_speed']:.1f}" for x in tried[:-1])
            + " cm/s the executed joints broke a Franka limit (--motion-slowdown)"
        )


def cmd_draw(args) -> int:
    """``kgrl draw``: one stroke (a policy, the knowledge policy, the demos' mean, a path), or
    a drawing run's strokes, with the simulated arm; the exit status (1: joint limits broken)."""
    if args.viewer:
        _check_display()
    drawing = bool(args.policy and (Path(args.policy) / "drawing.json").is_file())
    refuse_unread(args, sinks_only=drawing)
    _refuse_for_a_policy(args)
    cfg = draw_config_from_args(args)
    if drawing:
        from robot.commands.drawing import draw_drawing_command

        return draw_drawing_command(args, cfg)
    streams: list = []  # a served Rerun recording, kept alive below
    s = _draw_stroke(args, cfg, streams.append)
    print_score(s, args.out)
    if "policy_steps" in s:
        print(
            f"  {'closed' if s['closed_loop'] else 'open'} loop: {s['policy_steps']} policy steps, "
            f"{s['policy_waits']} waits; ended: {s['end']}; ink {s['ink_fraction_of_reference']:.3f} of "
            f"the reference score, coverage {s['ink_coverage']:.3f}"
        )
    _serve_until_interrupted(streams, cfg)
    if args.viewer:
        _replay_in_viewer(Path(args.out), cfg)
    return limits_exit(s)


def _refuse_for_a_policy(args) -> None:
    """A ``--policy`` run draws the stroke and task it learned: refuse ``--standard``,
    ``--closed`` and the task options with it."""
    if not args.policy:
        return
    import dataclasses

    from kgrl.config import option_name
    from kgrl.errors import ConfigError
    from kgrl.task import TaskConfig

    if args.standard or args.closed is not None:
        raise ConfigError(
            "--standard/--closed: a --policy run draws the stroke it learned "
            "(its config.json); train another run for another stroke"
        )
    given = [
        option_name("task_", f.name)
        for f in dataclasses.fields(TaskConfig)
        if getattr(args, "task_" + f.name, None) is not None
    ]
    if given:
        raise ConfigError(
            f"{', '.join(given)}: a --policy run draws the task it learned "
            "(its config.json); train another run for another task"
        )


def _draw_stroke(args, cfg, keep_stream) -> dict:
    """One stroke drawn into ``--out``: the policy in closed loop, a path under a disturbance
    (both tick by tick), or a path planned and executed at once; ``score.json``'s content."""
    from kgrl.errors import ConfigError
    from robot.jobs.draw import draw, draw_online
    from robot.online.disturb import DisturbConfig
    from robot.online.loop import ClosedLoop, LoopConfig, OpenLoop

    disturb = dataclass_from_args(DisturbConfig, args, prefix="disturb_")
    loop = dataclass_from_args(LoopConfig, args, prefix="loop_")
    progress = not args.no_progress
    if args.closed_loop:
        if not args.policy:
            raise ConfigError("--closed-loop drives the arm with a learned policy: give --policy RUN")
        lp = load_policy(args.policy, args.style)
        desc = f"closed-loop {lp.description} of run {args.policy}"
        print(f"drawing: {desc}, disturbance {disturb.kind}")
        return draw_online(lp.task, ClosedLoop.of(lp, desc), args.out, cfg, disturb, loop, progress, keep_stream)
    task, path, desc = canvas_path_from_args(args)
    print(f"drawing: {desc} ({len(path)} points)" + (f", disturbance {disturb.kind}" if disturb.kind != "none" else ""))
    if disturb.kind != "none":
        return draw_online(task, OpenLoop(path, name=desc), args.out, cfg, disturb, loop, progress, keep_stream)
    return draw(task, path, args.out, cfg, progress=progress, source=desc, keep_stream=keep_stream)


def _serve_until_interrupted(streams: list, cfg) -> None:
    if not streams:
        return
    url = f"rerun+http://{cfg.rerun_serve}:{cfg.rerun_port}/proxy"
    print(f"serving the Rerun recording at {url} (open it with `rerun {url}`); Ctrl-C stops", flush=True)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        for stream in streams:
            stream.disconnect()


def cmd_demo(args) -> int:
    """The whole pipeline at a quick setting."""
    from kgrl.cli.train import config_for, print_summary
    from kgrl.experiments.training import train
    from robot.scene.model import find_panda_dir

    out = Path(args.out)
    t0 = time.perf_counter()
    if args.full and args.quick:  # the command line first, then the machine
        from kgrl.errors import ConfigError

        raise ConfigError(
            "--full and --quick: `kgrl demo` is quick unless --full (--from: full unless --quick); give one"
        )
    refuse_unread(args, sinks_only=True)
    draw_cfg = draw_config_from_args(args)  # bad drawing options fail now, not after the learning
    find_panda_dir()  # before minutes of learning: the arm must be there to draw
    deploy = deploy_args(args)  # bad deploy options fail now, before the learning
    if args.drawing is not None or args.recording is not None:
        from robot.commands.drawing import demo_drawing_command

        return demo_drawing_command(args, out, draw_cfg, t0, deploy)
    if deploy is not None:
        from kgrl.errors import ConfigError

        raise ConfigError("--host: a demo puts a drawing on paper; give --from RECORDING or --drawing NAME")
    print("[1/2] learning: demonstrations -> knowledge -> guided sampled RL -> behaviour cloning")
    resume = (out / "run" / "config.json").exists()
    cfg = config_for(demo_run_args(args), out / "run", resume)
    m = train(out / "run", cfg, resume=resume, progress=not args.no_progress)
    print_summary(m, out / "run")
    print("[2/2] drawing the cloned policy with the simulated Franka Panda")
    from robot.jobs.draw import draw

    learned = {"policy": str(out / "run"), "path": None, "demos_mean": False, "style": None}  # the run's BC policy
    task, path, desc = canvas_path_from_args(argparse.Namespace(**{**vars(args), **learned}))
    s = draw(task, path, out / "draw", draw_cfg, progress=not args.no_progress, source=desc)
    print_score(s, out / "draw")
    return finish_demo(
        out, {k: m[k] for k in ("final", "bc", "knowledge_only", "reference_score", "wall_time_s")}, s, draw_cfg, t0
    )


def deploy_args(args) -> list[str] | None:
    """The ``kgrl deploy`` words of ``kgrl demo``'s ``--host``, ``--dry-run``, ``--yes``,
    ``--speed``, ``--approach`` (None without ``--host``); one given without it is refused."""
    from kgrl.errors import ConfigError

    given = [o for o, v in (("--dry-run", args.dry_run), ("--yes", args.yes), ("--approach", args.approach)) if v]
    given += ["--speed"] if args.speed is not None else []
    if args.host is None:
        if given:
            raise ConfigError(f"{', '.join(given)}: for putting the drawing on paper; give --host ROBOT")
        return None
    if not str(args.host).strip():
        raise ConfigError("--host '': give the robot's FCI address (franky-sim: the one `kgrl franka-sim` prints)")
    words = ["--host", str(args.host)] + [o for o in given if o != "--speed"]
    return words + (["--speed", str(args.speed)] if args.speed is not None else [])


def cmd_robustness(args) -> int:
    from robot.jobs.robustness import RobustnessConfig, robustness
    from robot.online.disturb import DisturbConfig
    from robot.online.loop import LoopConfig

    cfg = RobustnessConfig(
        kinds=tuple(args.disturb),
        trials=args.trials,
        style=args.style or "",
        workers=args.workers,
        disturb=dataclass_from_args(DisturbConfig, args, prefix="disturb_"),
        loop=dataclass_from_args(LoopConfig, args, prefix="loop_"),
    )
    load_policy(args.policy, args.style)  # a bad run fails now
    r = robustness(args.policy, args.out, cfg, cmaes=args.cmaes, progress=not args.no_progress)
    print(f"robustness of {args.policy} ({r['trials']} trials per cell, {r['wall_time_s']:.0f} s):")
    for kind, by in r["summary"].items():
        print(
            f"  {kind:>6}: "
            + "; ".join(
                f"{c} {v['ink_fraction_mean']:.3f} (min {v['ink_fraction_min']:.3f}, kept {v['kept']:.2f})"
                for c, v in by.items()
            )
        )
    for v in r["verdicts"]:
        if v["verdict"] != "not measured":
            print(
                f"  target under {v['kind']}: {v['verdict']} (closed loop keeps {v['kept']:.3f}, "
                f"beats open loop: {v['beats_open_loop']})"
            )
    print(f"-> {args.out}/robustness.md, robustness.json, robustness.png")
    return 0


def cmd_franka_sim(args) -> int:
    """``kgrl franka-sim``: :class:`robot.arm.connection.SimulatedFranka` until Ctrl-C / SIGTERM."""
    import signal
    import time

    from robot.arm.connection import SimulatedFranka
    from robot.scene.build import HOME

    def stop(*_):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    sim = SimulatedFranka(initial_q=HOME if args.at_home else None)
    with sim as host:
        print(f"franky-sim: an FR3 at {host} (kgrl deploy --host {host}); Ctrl-C stops it", flush=True)
        try:
            while sim.proc is not None and sim.proc.poll() is None:
                time.sleep(0.2)
        except KeyboardInterrupt:
            print("franky-sim: stopped", flush=True)
            return 0
    print("franky-sim: the simulator exited", flush=True)
    return 1


GL_BACKENDS = {
    "Linux": "egl (headless), osmesa (software) or glfw (a display)",
    "Darwin": "cgl (headless) or glfw (a display)",
    "Windows": "wgl or glfw",
}
"""The MuJoCo rendering backends a user sets with ``MUJOCO_GL``, per system, in words."""


def check_mujoco_gl() -> None:
    """Import MuJoCo, which refuses an unknown ``MUJOCO_GL`` at import time with a traceback:
    say it in one line instead (exit 2), before any robot command starts."""
    try:
        import mujoco  # noqa: F401
    except RuntimeError as exc:
        if "MUJOCO_GL" not in str(exc):
            raise
        import platform

        valid = GL_BACKENDS.get(platform.system(), "glfw")
        print(
            f"kgrl: error: MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} is not a MuJoCo rendering backend: "
            f"set {valid}, or unset it (kgrl uses egl)",
            file=sys.stderr,
        )
        raise SystemExit(2) from None


def register(sub, task_parent) -> None:
    """The robot subcommands (the ``kgrl.commands`` entry point): ``draw``, ``demo``,
    ``robustness``, ``deploy`` and ``franka-sim``, after MuJoCo's ``MUJOCO_GL`` is checked."""
    check_mujoco_gl()
    _register_draw(sub, task_parent)
    _register_demo(sub, task_parent)
    _register_robustness(sub)
    from robot.commands.deploy import register_deploy

    register_deploy(sub)
    _register_franka_sim(sub)
    from kgrl.cli import RESUME_HINTS

    RESUME_HINTS["deploy"] = "the robot was braked to a stand"


def _register_draw(sub, task_parent) -> None:
    p = sub.add_parser(
        "draw",
        parents=[task_parent],
        help="draw a policy / the knowledge policy / the demos' mean / a path with the simulated Panda",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--policy", type=a_path, help="a `kgrl train` run folder: draw its BC policy")
    src.add_argument("--knowledge", action="store_true", help="draw the knowledge policy")
    src.add_argument("--demos-mean", action="store_true", help="draw the demonstrations' mean")
    src.add_argument("--path", type=a_path, help="draw a CSV/NPZ polyline (canvas units)")
    p.add_argument(
        "--style",
        default=None,
        help="BC network style of --policy (default: the run's first), or 'sampled' for "
        "the sampled policy itself (policy.npz)",
    )
    p.add_argument("--demos", type=a_path, default=None, help="demonstrations for --knowledge/--demos-mean")
    p.add_argument(
        "--seed",
        type=seed_int,
        default=None,
        help="seed of the knowledge policy's target times (--knowledge; default 0)",
    )
    p.add_argument("--out", type=out_folder, required=True, help="output folder")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    _add_draw_options(p)
    _add_live_options(p)
    p.set_defaults(func=cmd_draw)


def _register_demo(sub, task_parent) -> None:
    from kgrl.cli.train import add_run_options
    from kgrl.task.drawing import examples

    p = sub.add_parser(
        "demo",
        parents=[task_parent],
        help="the whole pipeline, quick: demos -> knowledge -> guided RL -> BC -> arm -> score",
    )
    p.add_argument("--out", type=out_folder, required=True, help="output folder")
    p.add_argument(
        "--full",
        action="store_true",
        help="paper scale (100 iterations) instead of quick (a --from recording: always, unless --quick)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument(
        "--drawing",
        default=None,
        metavar="NAME",
        help=f"a drawing of several strokes instead of one: a shipped one ({', '.join(examples())}) or an SVG file",
    )
    p.add_argument(
        "--from",
        dest="recording",
        type=a_path,
        default=None,
        metavar="RECORDING",
        help="a drawing you recorded (`kgrl record --drawing ... --out RECORDING`): learn every stroke "
        "from your demonstrations, draw it with the simulated arm, and with --host put it on paper",
    )
    g = p.add_argument_group("putting it on paper (with --from or --drawing)")
    g.add_argument(
        "--host",
        default=None,
        help="then deploy the drawing to the Franka at this FCI address (`kgrl deploy`'s checks and confirmation)",
    )
    g.add_argument("--dry-run", action="store_true", help="with --host: connect and check only, command no motion")
    g.add_argument("--yes", action="store_true", help="with --host: do not ask before moving the robot")
    g.add_argument("--speed", type=float, default=None, help="with --host: the deploy's speed (default 1)")
    g.add_argument(
        "--approach", action="store_true", help="with --host: move the robot to the drawing's start pose first"
    )
    add_run_options(p)
    _add_draw_options(p)
    p.set_defaults(func=cmd_demo)


def _register_robustness(sub) -> None:
    from robot.jobs.robustness import CONTROLLERS
    from robot.online.disturb import DisturbConfig
    from robot.online.loop import LoopConfig

    p = sub.add_parser(
        "robustness",
        help="disturbances x controllers x seeded trials on the simulated arm",
        description="For each disturbance, N seeded trials of: the run's policy in closed loop; "
        f"open-loop replays ({', '.join(CONTROLLERS[1:])}). Writes robustness.json/.md/.png.",
    )
    p.add_argument("--policy", type=a_path, required=True, help="a `kgrl train` run folder")
    p.add_argument("--out", type=out_folder, required=True, help="output folder")
    p.add_argument(
        "--trials", type=int_between(1, 1000), default=10, help="seeded trials per cell, 1..1000 (default %(default)s)"
    )
    p.add_argument(
        "--disturb",
        nargs="+",
        default=["push", "start", "slip", "lift"],
        metavar="KIND",
        help="disturbances (push start slip lift)",
    )
    p.add_argument(
        "--cmaes",
        type=a_path,
        default=None,
        help="also replay a CMA-ES stroke: a suite's cmaes run folder (best_path.npz) or a path file",
    )
    p.add_argument("--style", default=None, help="BC network style (default: the run's first)")
    p.add_argument(
        "--workers", type=int_between(0, 64), default=0, help="processes (0: one per core; default %(default)s)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_dataclass_args(p, DisturbConfig, prefix="disturb_", skip=("kind", "seed"))
    add_dataclass_args(p, LoopConfig, prefix="loop_")
    p.set_defaults(func=cmd_robustness)


def _register_franka_sim(sub) -> None:
    p = sub.add_parser(
        "franka-sim",
        help="serve a simulated FR3 (franky-sim) on a loopback address until Ctrl-C",
        description="Starts franky-sim — libfranka's protocol on the first free loopback address "
        "(127.0.0.1, or the next when another simulator serves there), an FR3 in MuJoCo — "
        "prints its host for `kgrl deploy --host`, and serves until Ctrl-C or SIGTERM "
        "(needs the franka-sim extra).",
    )
    p.add_argument("--at-home", action="store_true", help="stand at the drawing's home posture (no --approach needed)")
    p.set_defaults(func=cmd_franka_sim)


__all__ = ["register", "canvas_path_from_args"]
