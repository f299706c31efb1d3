"""``kgrl env`` and ``kgrl demos``: the task, its reference score, and demonstrations."""

from __future__ import annotations

import json
from pathlib import Path

from kgrl.cli.common import build_task, out_folder
from kgrl.config import PREFIXES, add_dataclass_args, dataclass_from_args


def cmd_env(args) -> int:
    from kgrl.task import DemoConfig, demo_stats, generate_demos
    from kgrl.task.scoring import reference_score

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
    print(
        f"kgrl/FlowerDraw-v0  canvas {c['width']:g} x {c['height']:g} units, "
        f"cells {c['cell']:g} units ({task.config.nx} x {task.config.ny})"
    )
    print(
        f"standard trajectory: {info['standard']['name']} "
        f"({'closed' if info['standard']['closed'] else 'open'}, "
        f"{info['standard']['length']:.1f} units long)"
    )
    print(
        f"rewards: line {c['r_line']:g} (<= {c['line_halfwidth']:g} units), near {c['r_near']:g} "
        f"(<= {c['near_halfwidth']:g}), far {c['r_far']:g} (<= {c['far_halfwidth']:g}), else 0; one-time"
    )
    print(f"rewarded cells: {info['n_rewarded_cells']} ({info['n_line_cells']} on the line)")
    print(f"action: displacement of length <= {c['max_step']:g} units; episode {c['episode_steps']} steps")
    print(f"reference score (tracing the standard trajectory at step {c['max_step']:g}): {info['reference_score']:.1f}")
    print(f"default demonstrations: mean return {st['mean_return']:.1f}, mean coverage {st['mean_coverage']:.3f}")
    return 0


def cmd_demos(args) -> int:
    from kgrl.errors import ConfigError
    from kgrl.experiments.plots import plot_demos
    from kgrl.io import atomic_write_json
    from kgrl.task import DemoConfig, demo_stats, generate_demos, save_demos

    out = Path(args.out)
    if (out / "record.json").is_file():
        raise ConfigError(
            f"--out {out}: holds demonstrations recorded by kgrl record (record.json), which kgrl demos "
            "never writes over; choose another folder"
        )
    old = _demo_files(out)
    if old and not args.overwrite:
        raise ConfigError(
            f"--out {out}: already holds demonstrations ({', '.join(p.name for p in old[:3])}"
            f"{', ...' if len(old) > 3 else ''}); pass --overwrite to replace them, or choose another folder"
        )
    task = build_task(args)
    cfg = dataclass_from_args(DemoConfig, args, prefix=PREFIXES["demo"])
    demos = generate_demos(task.standard, cfg, task.config)
    save_demos(demos, out)
    for stale in sorted(out.glob("demo_*.csv"))[len(demos) :]:  # --overwrite: no old one left among them
        stale.unlink()
    plot_demos(task, demos, out / "demos.png")
    stats = demo_stats(task, demos)
    atomic_write_json(out / "demos.json", {"demo_config": cfg.__dict__, "task": task.describe(), "stats": stats})
    print(
        f"wrote {len(demos)} demonstrations ({min(stats['lengths'])}-{max(stats['lengths'])} "
        f"points) to {out}/ (demos.npz, demo_XXX.csv, demos.png, demos.json)"
    )
    print(
        f"demonstrations' mean return {stats['mean_return']:.1f}, "
        f"mean distance to the line {stats['mean_distance_to_line']:.2f} units"
    )
    return 0


def _demo_files(out: Path) -> list[Path]:
    """The demonstrations in ``out`` (``demos.npz``, ``demo_*.csv``)."""
    if not out.is_dir():
        return []
    return sorted(
        p for p in out.iterdir() if p.name == "demos.npz" or (p.name.startswith("demo_") and p.suffix == ".csv")
    )


def cmd_shapes(args) -> int:
    from kgrl.experiments.plots import plot_shapes
    from kgrl.task.shapes import SHAPES, standard

    for name, (_, closed, what) in SHAPES.items():
        std = standard(name)
        print(f"{name:>15}  {'closed' if closed else 'open  '}  {std.length():6.0f} units  {what}")
    if args.out:
        print(f"wrote {plot_shapes(Path(args.out) / 'shapes.png')}")
    return 0


def register(sub, task_parent) -> None:
    from kgrl.task import DemoConfig

    p = sub.add_parser("env", parents=[task_parent], help="print the task's parameters and reference score")
    p.add_argument("--json", action="store_true", help="print as JSON")
    p.set_defaults(func=cmd_env)

    p = sub.add_parser("demos", parents=[task_parent], help="generate human-like demonstrations")
    p.add_argument("--out", type=out_folder, required=True, help="output folder")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the demonstrations already in --out (else such a folder is refused)",
    )
    add_dataclass_args(p, DemoConfig, prefix=PREFIXES["demo"])
    p.set_defaults(func=cmd_demos)

    p = sub.add_parser("shapes", help="list the shape suite (--standard NAME); --out: a contact sheet PNG")
    p.add_argument("--out", type=out_folder, default=None, help="folder for shapes.png")
    p.set_defaults(func=cmd_shapes)
