"""The ``kgrl`` command. ``kgrl --help`` lists the subcommands; each has its own ``--help``."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

# small torch networks run fastest on one thread here (OpenMP overhead); a user may override
os.environ.setdefault("OMP_NUM_THREADS", "1")

from kgrl.config import add_dataclass_args, dataclass_from_args
from kgrl.errors import KgrlError


def _task_parent() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    from kgrl.task import TaskConfig

    g = p.add_argument_group("standard trajectory")
    g.add_argument("--standard", type=Path, default=None,
                   help="CSV/NPZ polyline to draw instead of the flower (demo file format)")
    g.add_argument("--closed", action=argparse.BooleanOptionalAction, default=None,
                   help="whether --standard is a closed stroke (default: inferred)")
    add_dataclass_args(p, TaskConfig, prefix="task_")
    return p


def build_task(args):
    from kgrl.task import StandardTrajectory, Task, TaskConfig

    cfg = dataclass_from_args(TaskConfig, args, prefix="task_")
    std = (StandardTrajectory.from_file(args.standard, cfg, args.closed)
           if getattr(args, "standard", None) else StandardTrajectory.flower())
    return Task(cfg, std)


def cmd_env(args) -> int:
    from kgrl.demos import DemoConfig, demo_stats, generate_demos
    from kgrl.scoring import reference_score

    task = build_task(args)
    info = task.describe()
    info["reference_score"] = reference_score(task)
    demos = generate_demos(task.standard, DemoConfig(), task.config)
    st = demo_stats(task, demos)
    info["default_demos"] = {"mean_return": st["mean_return"], "mean_coverage": st["mean_coverage"]}
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    c = info["config"]
    print(f"kgrl/FlowerDraw-v0  canvas {c['width']:g} x {c['height']:g} units, "
          f"cells {c['cell']:g} units ({task.config.nx} x {task.config.ny})")
    print(f"standard trajectory: {info['standard']['name']} "
          f"({'closed' if info['standard']['closed'] else 'open'}, "
          f"{info['standard']['length']:.1f} units long)")
    print(f"rewards: line {c['r_line']:g} (<= {c['line_halfwidth']:g} units), near {c['r_near']:g} "
          f"(<= {c['near_halfwidth']:g}), far {c['r_far']:g} (<= {c['far_halfwidth']:g}), else 0; one-time")
    print(f"rewarded cells: {info['n_rewarded_cells']} ({info['n_line_cells']} on the line)")
    print(f"action: displacement of length <= {c['max_step']:g} units; episode {c['episode_steps']} steps")
    print(f"reference score (tracing the standard trajectory at step {c['max_step']:g}): "
          f"{info['reference_score']:.1f}")
    print(f"default demonstrations: mean return {st['mean_return']:.1f}, "
          f"mean coverage {st['mean_coverage']:.3f}")
    return 0


def cmd_demos(args) -> int:
    from kgrl.demos import DemoConfig, demo_stats, generate_demos, save_demos
    from kgrl.io import atomic_write_json
    from kgrl.plots import plot_demos

    task = build_task(args)
    cfg = dataclass_from_args(DemoConfig, args, prefix="demo_")
    demos = generate_demos(task.standard, cfg, task.config)
    out = Path(args.out)
    save_demos(demos, out)
    plot_demos(task, demos, out / "demos.png")
    stats = demo_stats(task, demos)
    atomic_write_json(out / "demos.json", {"demo_config": cfg.__dict__, "task": task.describe(),
                                           "stats": stats})
    print(f"wrote {len(demos)} demonstrations ({min(stats['lengths'])}-{max(stats['lengths'])} "
          f"points) to {out}/ (demos.npz, demo_XXX.csv, demos.png, demos.json)")
    print(f"demonstrations' mean return {stats['mean_return']:.1f}, "
          f"mean distance to the line {stats['mean_distance_to_line']:.2f} units")
    return 0


def make_parser(extra=()) -> argparse.ArgumentParser:
    """The parser; ``extra`` holds ``register(sub, task_parent)`` functions of other packages
    (``robot.cli`` adds ``draw`` and ``demo``: kgrl itself never imports robot)."""
    from kgrl.demos import DemoConfig

    parser = argparse.ArgumentParser(
        prog="kgrl", description="Human-skill-knowledge guided trajectory RL "
        "(demos -> knowledge -> sampled RL -> BC) and a simulated Franka Panda that draws it.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    task = _task_parent()

    p = sub.add_parser("env", parents=[task], help="print the task's parameters and reference score")
    p.add_argument("--json", action="store_true", help="print as JSON")
    p.set_defaults(func=cmd_env)

    p = sub.add_parser("demos", parents=[task], help="generate human-like demonstrations")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    add_dataclass_args(p, DemoConfig, prefix="demo_")
    p.set_defaults(func=cmd_demos)

    for register in [*_extra(), *extra]:
        register(sub, task)
    return parser


def _extra():
    from kgrl import cli_experiments, cli_knowledge, cli_train

    return [cli_knowledge.register, cli_train.register, cli_experiments.register]





def main(argv: list[str] | None = None, extra=()) -> int:
    parser = make_parser(extra)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KgrlError as exc:
        print(f"kgrl {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
