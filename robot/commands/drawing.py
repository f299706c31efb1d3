"""``kgrl draw --policy DRAWING_RUN`` and ``kgrl demo --drawing NAME``: drawings of several
strokes (:mod:`robot.jobs.drawing`)."""

from __future__ import annotations

import shlex
from pathlib import Path

from kgrl.config import dataclass_from_args, options_given
from robot.commands.options import demo_run_args, finish_demo, limits_exit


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
            + f", precision {st['ink_precision']:.3f}, stray {st['ink_stray_length']:.0f} units, "
            f"{st['ink_length_ratio']:.2f}x its length, wobble {st['ink_wobble']:.2f}"
        )
    print(
        f"  whole drawing: ink {s['ink_fraction_of_reference']:.3f} of the standard strokes' score, "
        f"{100 * (1 - s['drawing_precision']):.1f} % of the ink more than 3 units from every stroke "
        f"({s['drawing_stray_length']:.0f} units stray), {s['travel_ink_points']} ink points while travelling, "
        f"joint limits {'ok' if s['joint_limits_ok'] else 'VIOLATED'}"
    )
    print(
        f"  written: {args.out}/drawing.png, "
        + ("drawing.mp4, " if cfg.video else "")
        + ("run.rrd, " if cfg.rerun else "")
        + "score.json, joint_trajectory.*"
    )
    return limits_exit(s)


def demo_drawing_command(args, out: Path, draw_cfg, t0: float, deploy: list[str] | None = None) -> int:
    """``kgrl demo --drawing NAME`` or ``--from RECORDING``: learn every stroke of the drawing
    (a recording's from its demonstrations), draw it with the simulated arm, and with
    ``deploy`` (``kgrl deploy``'s words: ``--host`` …) put it on paper."""
    from kgrl.cli.train import config_for
    from kgrl.errors import ConfigError
    from kgrl.experiments.drawing import learn_drawing
    from kgrl.record.layout import recording_demos
    from kgrl.task.drawing import drawing_path, read_drawing
    from robot.jobs.drawing import draw_drawing

    if args.standard is not None:
        raise ConfigError("--standard with --drawing/--from: the drawing gives every stroke")
    if args.drawing is not None and args.recording is not None:
        raise ConfigError("--drawing and --from: give one drawing (a recording has its own)")
    source = args.recording if args.recording is not None else args.drawing
    demos = args.demos or recording_demos(source)
    if args.recording is not None and demos is None:
        raise ConfigError(f"--from {source}: not a drawing recorded by `kgrl record --drawing` (no record.json of one)")
    resume = (out / "run" / "drawing.json").exists()
    given = ["--from", str(source)] if args.recording is not None else ["--drawing", str(source)]
    again = shlex.join(["kgrl", "demo", *given, "--out", str(out)])
    args.resume_hint = lambda: (  # what kgrl.cli prints on Ctrl-C / SIGTERM
        f"finished strokes are kept: run the same command again to resume (`{again}` with the options given)"
    )
    base = config_for(demo_run_args(args), out / "run" / "_base", False)
    strokes = read_drawing(source, base.task)
    steps = 3 if deploy else 2
    print(
        f"[1/{steps}] learning the {len(strokes)} strokes of {source}"
        + (" from your demonstrations" if demos else "")
        + ": demonstrations -> knowledge -> guided sampled RL -> behaviour cloning"
    )
    rec = learn_drawing(
        out / "run", strokes, base, drawing_path(source), demos=demos, resume=resume, progress=not args.no_progress
    )
    print(f"[2/{steps}] drawing them with the simulated Franka Panda, the pen lifted between strokes")
    s = draw_drawing(out / "run", out / "draw", draw_cfg, progress=not args.no_progress)
    for st in s["strokes"]:
        print(
            f"  {st['drawn_as'] + 1}. {st['folder']}: ink coverage {st['ink_coverage']:.3f}, precision "
            f"{st['ink_precision']:.3f}, stray {st['ink_stray_length']:.0f} units"
        )
    code = finish_demo(out, rec["results"], s, draw_cfg, t0)
    if deploy is None or code != 0:
        return code
    print(f"[3/{steps}] putting it on paper: kgrl deploy {out / 'draw'} {' '.join(deploy)}")
    from kgrl.cli import make_parser

    words = ["deploy", str(out / "draw"), *deploy, *(["--no-progress"] if args.no_progress else [])]
    dargs = make_parser().parse_args(words)
    return int(dargs.func(dargs) or 0)


__all__ = ["draw_drawing_command", "demo_drawing_command"]
