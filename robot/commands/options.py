"""Command-line options shared by the arm's commands: paper, motion, pen, IK and Rerun sinks
→ :class:`robot.jobs.draw.DrawConfig`; the options given where nothing reads them."""

from __future__ import annotations

import argparse
import sys

from kgrl.config import add_dataclass_args, dataclass_from_args, options_given


def draw_config_from_args(args):
    from robot.control.ik import ControlConfig
    from robot.control.motion import MotionConfig
    from robot.jobs.draw import DrawConfig
    from robot.scene.build import PenConfig
    from robot.scene.mapping import PaperLayout

    serve = getattr(args, "serve", None)
    if serve is not None and serve not in ("127.0.0.1", "localhost", "::1"):
        print(f"kgrl: warning: serving the Rerun recording on {serve}: other machines can connect", file=sys.stderr)
    connect = getattr(args, "connect", None)
    if connect and connect.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        from robot.recording.rerun_log import _viewer_listening

        _viewer_listening(connect)  # before the drawing, not after it
    return DrawConfig(
        layout=dataclass_from_args(PaperLayout, args, prefix="paper_"),
        pen=dataclass_from_args(PenConfig, args, prefix="pen_"),
        motion=dataclass_from_args(MotionConfig, args, prefix="motion_"),
        control=dataclass_from_args(ControlConfig, args, prefix="ik_"),
        video=not getattr(args, "no_video", True),
        rerun=not args.no_rerun,
        fps=getattr(args, "fps", None) or 20,
        rerun_save=str(getattr(args, "save", None) or ""),
        rerun_connect=getattr(args, "connect", None) or "",
        rerun_serve=serve or "",
        rerun_port=getattr(args, "serve_port", None) or 9876,
    )


def add_scene_options(p: argparse.ArgumentParser) -> None:
    """Paper, motion, pen and IK options (``kgrl draw``, ``kgrl deploy --closed-loop``)."""
    from robot.control.ik import ControlConfig
    from robot.control.motion import MotionConfig
    from robot.scene.build import PenConfig
    from robot.scene.mapping import PaperLayout

    add_dataclass_args(p, PaperLayout, prefix="paper_", skip=("canvas_width", "canvas_height"))
    add_dataclass_args(p, MotionConfig, prefix="motion_")
    add_dataclass_args(p, PenConfig, prefix="pen_")
    add_dataclass_args(p, ControlConfig, prefix="ik_")


def refuse_unread(args, sinks_only: bool = False) -> None:
    """Raise a :class:`kgrl.errors.ConfigError` listing :func:`unread_options`, if any."""
    unread = unread_options(args, sinks_only)
    if unread:
        from kgrl.errors import ConfigError

        raise ConfigError("given where nothing reads it: " + "; ".join(unread))


def unread_options(args, sinks_only: bool = False) -> list[str]:
    """The options of ``kgrl draw`` (``kgrl demo``: ``sinks_only``, the video's and Rerun's)
    given where nothing reads them, each with what would read it. The commands refuse them:
    an option accepted and ignored lets a user believe it acted."""
    unread = []
    if args.no_video and args.fps is not None:
        unread.append("--fps (the video's, and --no-video draws none)")
    if args.no_rerun:
        unread += [
            f"{o} (a Rerun sink, and --no-rerun records nothing)"
            for o in ("--save", "--serve", "--connect")
            if getattr(args, o[2:], None) is not None
        ]
    if sinks_only:
        return unread
    if args.serve is None and args.serve_port is not None:
        unread.append("--serve-port (the port of --serve)")
    disturbed = args.disturb_kind not in (None, "none")
    if not disturbed:
        unread += [f"{o} (read with --disturb KIND)" for o in options_given(args, "disturb_", skip=("disturb_kind",))]
    if not (args.closed_loop or disturbed):
        unread += [f"{o} (read by --closed-loop or a --disturb run)" for o in options_given(args, "loop_")]
    if args.style is not None and not args.policy:
        unread.append("--style (the network of a --policy run)")
    if args.demos is not None and not (args.knowledge or args.demos_mean):
        unread.append("--demos (read by --knowledge and --demos-mean)")
    if args.seed is not None and not args.knowledge:
        unread.append("--seed (the knowledge policy's, --knowledge)")
    return unread


def demo_run_args(args) -> argparse.Namespace:
    """``kgrl demo``'s options as ``kgrl train`` reads them (:func:`kgrl.cli.train.config_for`):
    a copy of ``args`` with the guided method, quick unless ``--full`` — but a recording
    (``--from``) at the default setting unless ``--quick``: it is a person's drawing going to
    paper, and the default learns a signature in well under a minute. ``args`` is unchanged."""
    quick = bool(args.quick) if getattr(args, "recording", None) is not None else not args.full
    return argparse.Namespace(**{**vars(args), "quick": quick, "method": "guided"})


def limits_exit(score: dict) -> int:
    """1 (with a message) when the executed trajectory violates the joint limits, else 0."""
    import sys

    if score["joint_limits_ok"]:
        return 0
    print(f"kgrl: error: {score['warning']}", file=sys.stderr)
    return 1


def finish_demo(out, learning, score: dict, draw_cfg, t0: float) -> int:
    """``kgrl demo``'s last step: ``summary.json`` (what was learned, what was drawn, the wall
    time), the files written, and the exit code of the joint-limit check."""
    import time

    from kgrl.io import atomic_write_json

    summary = {
        "learning": learning,
        "drawing": {k: v for k, v in score.items() if k not in ("config", "reachability")},
        "wall_time_s": time.perf_counter() - t0,
    }
    atomic_write_json(out / "summary.json", summary)
    files = (
        ["drawing.png"]
        + (["drawing.mp4"] if draw_cfg.video else [])
        + (["run.rrd"] if draw_cfg.rerun else [])
        + ["score.json", "joint_trajectory.*"]
    )
    print(
        f"done in {summary['wall_time_s']:.0f} s: {out}/run (learning), {out}/draw "
        f"({', '.join(files)}), {out}/summary.json"
    )
    return limits_exit(score)


__all__ = ["draw_config_from_args", "add_scene_options", "demo_run_args", "limits_exit", "finish_demo"]
