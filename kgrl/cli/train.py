"""``kgrl train``: one run of guided / naive sampled RL or the knowledge policy alone."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from kgrl.config import add_dataclass_args, dataclass_from_args


def run_config_from_args(args, method: str | None = None):
    """A :class:`kgrl.experiments.run.RunConfig` from the options of ``kgrl train``/``kgrl demo``."""
    from kgrl.learn.bc import BCConfig
    from kgrl.knowledge.cones import ConeConfig
    from kgrl.task.demos import DemoConfig
    from kgrl.task.evaluate import EvalConfig
    from kgrl.learn.sampled_rl import RLConfig
    from kgrl.knowledge.extract import KnowledgeConfig
    from kgrl.knowledge.sampling import SamplingConfig
    from kgrl.task import TaskConfig
    from kgrl.experiments.run import RunConfig

    method = method or args.method
    rl = dataclass_from_args(RLConfig, args, prefix="rl_", method="naive" if method == "naive" else "guided",
                             seed=args.seed)
    if args.quick:
        rl = replace(rl, iterations=min(rl.iterations, 20))
    bc = dataclass_from_args(BCConfig, args, prefix="bc_")
    if args.quick:
        bc = replace(bc, epochs=min(bc.epochs, 800))
    record = tuple(args.record_at) if args.record_at else tuple(
        sorted({min(i, rl.iterations) for i in (3, 20, 50, 100)}))
    return RunConfig(
        method=method, seed=args.seed, record_at=record,
        bc_styles=tuple(args.bc_styles),
        demos_path=str(args.demos) if args.demos else "",
        standard_path=str(args.standard) if args.standard else "",
        task=dataclass_from_args(TaskConfig, args, prefix="task_"),
        demo=dataclass_from_args(DemoConfig, args, prefix="demo_"),
        knowledge=dataclass_from_args(KnowledgeConfig, args, prefix="k_"),
        sampling=dataclass_from_args(SamplingConfig, args, prefix="s_"),
        rl=rl, cone=dataclass_from_args(ConeConfig, args, prefix="cone_"), bc=bc,
        eval=dataclass_from_args(EvalConfig, args, prefix="eval_"))


def add_run_options(p: argparse.ArgumentParser) -> None:
    from kgrl.learn.bc import BCConfig
    from kgrl.cli.knowledge import add_demo_source
    from kgrl.knowledge.cones import ConeConfig
    from kgrl.task.evaluate import EvalConfig
    from kgrl.learn.sampled_rl import RLConfig
    from kgrl.knowledge.extract import KnowledgeConfig
    from kgrl.knowledge.sampling import SamplingConfig

    p.add_argument("--seed", type=int, default=0, help="seed of every random draw of RL and BC")
    p.add_argument("--quick", action="store_true",
                   help="a quick setting: at most 20 iterations, 800 BC epochs")
    p.add_argument("--record-at", type=int, nargs="+", default=None,
                   help="iterations with a full evaluation (default 3 20 50 100)")
    p.add_argument("--bc-styles", nargs="+", default=["fourier", "mlp"],
                   help="network styles to clone into; the first is the run's 'bc' result")
    add_demo_source(p)
    add_dataclass_args(p, RLConfig, prefix="rl_", skip=("method", "seed"))
    add_dataclass_args(p, ConeConfig, prefix="cone_")
    add_dataclass_args(p, KnowledgeConfig, prefix="k_")
    add_dataclass_args(p, SamplingConfig, prefix="s_")
    add_dataclass_args(p, BCConfig, prefix="bc_", skip=("style", "seed"))
    add_dataclass_args(p, EvalConfig, prefix="eval_")


def print_summary(m: dict, out) -> None:
    f, b = m["final"], m["bc"]
    print(f"{m['method']} run in {out}: {m['wall_time_s']:.1f} s")
    print(f"  sampled policy: mean return {f['mean_return']:.0f}; from the demos' start: return "
          f"{f['start_return']:.0f}, coverage {f['coverage']:.3f}, closed {f['closed']}")
    print(f"  BC ({b['style']}): mean return {b['mean_return']:.0f}; from the demos' start: return "
          f"{b['start_return']:.0f}, coverage {b['coverage']:.3f}, closed {b['closed']}")
    print(f"  reference (tracing the standard trajectory) {m['reference_score']:.0f}; "
          f"demonstrations {m['demos']['mean_return']:.0f}; knowledge only "
          f"{m['knowledge_only']['mean_return']:.0f}")


def cmd_train(args) -> int:
    from kgrl.experiments.run import train

    m = train(args.out, run_config_from_args(args), resume=args.resume, progress=not args.no_progress)
    print_summary(m, args.out)
    return 0


def register(sub, task_parent) -> None:
    p = sub.add_parser("train", parents=[task_parent],
                       help="sampled-state RL (guided | naive) or knowledge only, then BC")
    p.add_argument("--method", choices=["guided", "naive", "knowledge"], default="guided",
                   help="experiment 1 (guided), 2 (naive) or 5 (knowledge only)")
    p.add_argument("--out", type=Path, required=True, help="run folder")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_run_options(p)
    p.set_defaults(func=cmd_train)
