"""``kgrl draw --policy DRAWING_RUN`` and ``kgrl demo --drawing NAME``: drawings of several
strokes (:mod:`robot.jobs.drawing`)."""

from __future__ import annotations

import shlex
from pathlib import Path

from kgrl.config import dataclass_from_args, options_given
from robot.commands.options import finish_demo, limits_exit


def draw_drawing_command(args, cfg) -> int:
    """``kgrl draw --policy DRAWING_RUN``: every stroke, pen lifted between them."""
    from kgrl.errors import ConfigError
    from robot.jobs.drawing import draw_drawing
    from robot.online.loop import LoopConfig

    given = [
        o
        for o, v in (
            ("--steps", args.steps),
            ("--full-episode", args.full_episode),
            ("--viewer", args.viewer),
            ("--serve", cfg.rerun_serve),
            ("--connect", cfg.rerun_connect),
            ("--serve-port", args.serve_port),
            ("--seed", args.seed),
            ("--demos", args.demos),
        )
        if v not in (None, False, "")
    ]
    given += ["--disturb"] if args.disturb_kind is not None else []
    given += options_given(args, "disturb_", skip=("disturb_kind",))
    if not args.closed_loop:
        given += options_given(args, "loop_")
    if given:
        raise ConfigError(
            f"{', '.join(given)}: not for a drawing of several strokes (each stroke's "
            "policy draws from its learned pen-down point; --closed-loop drives the arm with them)"
        )
    loop = dataclass_from_args(LoopConfig, args, prefix="loop_") if args.closed_loop else None
    print(f"drawing: the strokes of {args.policy}" + (", closed loop" if args.closed_loop else ""))
    s = draw_drawing(
        args.policy,
        args.out,
        cfg,
        style=args.style,
        progress=not args.no_progress,
        closed_loop=args.closed_loop,
        loop=loop,
    )
    for st in s["strokes"]:
        print(
            f"  {st['drawn_as'] + 1}. {st['folder']}: ink coverage {st['ink_coverage']:.3f}"
            + (f", closed {st['ink_closed']}" if st["closed_stroke"] else "")
        )
    print(
        f"  whole drawing: ink {s['ink_fraction_of_reference']:.3f} of the standard strokes' score, "
        f"{s['travel_ink_points']} ink points while travelling, joint limits "
        f"{'ok' if s['joint_limits_ok'] else 'VIOLATED'}"
    )
    print(
        f"  written: {args.out}/drawing.png, "
        + ("drawing.mp4, " if cfg.video else "")
        + ("run.rrd, " if cfg.rerun else "")
        + "score.json, joint_trajectory.*"
    )
    return limits_exit(s)


def demo_drawing_command(args, out: Path, draw_cfg, t0: float) -> int:
    """``kgrl demo --drawing NAME``: learn every stroke of the drawing, then draw it."""
    from kgrl.cli.train import config_for
    from kgrl.experiments.drawing import learn_drawing
    from kgrl.task.drawing import drawing_path, read_drawing
    from robot.jobs.drawing import draw_drawing

    if args.standard is not None:
        from kgrl.errors import ConfigError

        raise ConfigError("--standard with --drawing: the drawing gives every stroke")
    resume = (out / "run" / "drawing.json").exists()
    again = shlex.join(["kgrl", "demo", "--drawing", str(args.drawing), "--out", str(out)])
    args.resume_hint = lambda: (  # what kgrl.cli prints on Ctrl-C / SIGTERM
        f"finished strokes are kept: run the same command again to resume (`{again}` with the options given)"
    )
    base = config_for(args, out / "run" / "_base", False)
    strokes = read_drawing(args.drawing, base.task)
    print(
        f"[1/2] learning the {len(strokes)} strokes of {args.drawing}, two at a time: "
        "demonstrations -> knowledge -> guided sampled RL -> behaviour cloning"
    )
    rec = learn_drawing(
        out / "run", strokes, base, drawing_path(args.drawing), resume=resume, progress=not args.no_progress
    )
    print("[2/2] drawing them with the simulated Franka Panda, the pen lifted between strokes")
    s = draw_drawing(out / "run", out / "draw", draw_cfg, progress=not args.no_progress)
    for st in s["strokes"]:
        print(f"  {st['drawn_as'] + 1}. {st['folder']}: ink coverage {st['ink_coverage']:.3f}")
    return finish_demo(out, rec["results"], s, draw_cfg, t0)


__all__ = ["draw_drawing_command", "demo_drawing_command"]
