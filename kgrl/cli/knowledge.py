"""``kgrl knowledge``: extract and picture the human skill knowledge (Figures 4–6)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from kgrl.cli.common import a_path, build_task, out_folder, seed_int
from kgrl.config import PREFIXES, add_dataclass_args, dataclass_from_args, options_given
from kgrl.errors import ConfigError


def add_demo_source(p: argparse.ArgumentParser) -> None:
    from kgrl.task import DemoConfig

    p.add_argument(
        "--demos", type=a_path, default=None, help="demonstrations (CSV/NPZ file or folder); default: generate them"
    )
    add_dataclass_args(p, DemoConfig, prefix=PREFIXES["demo"])


def generated_only(args, demos_path) -> None:
    """Refuse ``--demo-*`` options when the demonstrations come from a file (``demos_path``):
    they shape generated demonstrations only, and would be accepted and ignored."""
    given = options_given(args, "demo_")
    if demos_path and given:
        verb = "shapes" if len(given) == 1 else "shape"
        raise ConfigError(
            f"{', '.join(given)} {verb} generated demonstrations only, and these come "
            f"from {demos_path} (--demos); drop one of the two"
        )


def get_demos(args, task):
    from kgrl.task import DemoConfig, generate_demos, load_demos

    generated_only(args, args.demos)
    if args.demos is not None:
        import sys

        from kgrl.knowledge.dtw import demo_warnings

        demos = load_demos(args.demos, task.config)
        for w in demo_warnings(demos, args.demos):
            print(f"kgrl: warning: {w}", file=sys.stderr)
        return demos
    return generate_demos(task.standard, dataclass_from_args(DemoConfig, args, prefix=PREFIXES["demo"]), task.config)


def write_knowledge(task, demos, kcfg, scfg, out: Path, seed: int = 0) -> dict:
    """Extract knowledge, save it and its pictures in ``out``; returns timing and sizes."""
    from kgrl.experiments.plots import (
        plot_demos,
        plot_density,
        plot_quiver,
        plot_stages,
    )
    from kgrl.knowledge.extract import extract_knowledge

    t0 = time.perf_counter()
    know = extract_knowledge(demos, kcfg, scfg, task.config)
    elapsed = time.perf_counter() - t0
    know.save(out)
    plot_demos(task, demos, out / "fig3_demos.png")
    plot_density(task, know.density, scfg.area, know.points, out / "fig4_density.png")
    a = know.knowledge_action(know.points, np.random.default_rng(seed), know.point_stage)
    plot_quiver(
        task, know.points, a, out / "fig5_knowledge_policy.png", "knowledge policy a_know at the sample points (eq. 6)"
    )
    plot_stages(task, know, out / "fig6_time_stages.png")
    return {
        "seconds": elapsed,
        "n_samples": len(know.points),
        "n_stages": know.stages.n,
        "n_steps": know.promp.n_steps,
        "cyclic": know.stages.cyclic,
    }


def cmd_knowledge(args) -> int:
    from kgrl.knowledge.extract import KnowledgeConfig
    from kgrl.knowledge.sampling import SamplingConfig

    task = build_task(args)
    demos = get_demos(args, task)
    kcfg = dataclass_from_args(KnowledgeConfig, args, prefix=PREFIXES["knowledge"])
    scfg = dataclass_from_args(SamplingConfig, args, prefix=PREFIXES["sampling"])
    info = write_knowledge(task, demos, kcfg, scfg, Path(args.out), args.seed)
    print(
        f"knowledge from {len(demos)} demonstrations in {info['seconds']:.2f} s: "
        f"timeline N={info['n_steps']}, {info['n_stages']} time stages "
        f"({'closed' if info['cyclic'] else 'open'} stroke), {info['n_samples']} sample points"
    )
    print(f"wrote {args.out}/knowledge.npz, knowledge.json, fig3..fig6 PNGs")
    return 0


def register(sub, task_parent) -> None:
    from kgrl.knowledge.extract import KnowledgeConfig
    from kgrl.knowledge.sampling import SamplingConfig

    p = sub.add_parser(
        "knowledge",
        parents=[task_parent],
        help="extract knowledge (DTW, ProMP, stages, knowledge policy) + Figures 4-6",
    )
    p.add_argument("--out", type=out_folder, required=True, help="output folder")
    p.add_argument(
        "--seed", type=seed_int, default=0, help="seed of the knowledge policy's target times (default %(default)s)"
    )
    add_demo_source(p)
    add_dataclass_args(p, KnowledgeConfig, prefix=PREFIXES["knowledge"])
    add_dataclass_args(p, SamplingConfig, prefix=PREFIXES["sampling"])
    p.set_defaults(func=cmd_knowledge)
