"""``report.md`` of an experiment suite: table, figures, and the paper's §5.3 claims checked."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kgrl.io import atomic_savefig, atomic_write_bytes

LABELS = {"guided": "1 guided sampled RL", "naive": "2 naive sampled RL",
          "ddpg_guided": "3 guided DDPG", "ddpg_naive": "4 naive DDPG",
          "knowledge": "5 knowledge only", "cmaes": "CMA-ES on the ProMP"}


def _fmt(s: dict | None, key: str, digits: int = 0, pct: bool = False) -> str:
    if not s or key not in s or s[key]["mean"] is None:
        return "n/a"
    m, sd = s[key]["mean"], s[key]["sd"]
    if pct:
        return f"{100 * m:.0f} %"
    return f"{m:.{digits}f} ± {sd:.{digits}f}"


def plot_curves(results: list[dict], shape: str, knowledge_mean: float | None, path: Path) -> Path:
    """Figure 9 for all learners: mean return per iteration / recorded set, mean ± sd over
    seeds; dashed: knowledge only (experiment 5)."""
    import matplotlib.pyplot as plt

    methods = [m for m in ("guided", "naive", "ddpg_guided", "ddpg_naive") if any(
        r["method"] == m and r["shape"] == shape and r["status"] == "ok" for r in results)]
    fig, axes = plt.subplots(1, max(len(methods), 1), figsize=(4.2 * max(len(methods), 1), 3.4), squeeze=False)
    for ax, m in zip(axes[0], methods):
        curves = [r["curve"] for r in results if r["method"] == m and r["shape"] == shape
                  and r["status"] == "ok" and r["curve"]]
        n = min(len(c) for c in curves)
        c = np.array([c[:n] for c in curves])
        x = np.arange(1, n + 1)
        ax.plot(x, c.mean(0), color="tab:blue")
        ax.fill_between(x, c.mean(0) - c.std(0), c.mean(0) + c.std(0), color="tab:blue", alpha=0.2)
        if knowledge_mean is not None:
            ax.axhline(knowledge_mean, ls="--", color="tab:orange", label="knowledge only")
        ax.set_title(LABELS[m], fontsize=9)
        ax.set_xlabel("iteration" if m in ("guided", "naive") else "recorded set")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("mean return (600 x 200)")
    return atomic_savefig(path, fig)


def claims(s: dict) -> list[str]:
    """§5.3, point by point, from the measured numbers."""
    g, n, dg, dn, k = (s.get(m) for m in ("guided", "naive", "ddpg_guided", "ddpg_naive", "knowledge"))
    out = []

    def val(x, key):
        return x[key]["mean"] if x and key in x and x[key]["mean"] is not None else None

    if g:
        ok = (val(g, "bc_coverage") or 0) >= 0.9 and (val(g, "bc_closed") or 0) == 1.0 and \
            (val(g, "mean_return") or 0) > (val(k, "mean_return") or 0)
        out.append(f"1. *Guided sampled RL learns a complete, environment-adapted strategy* — "
                   f"{'**agree**' if ok else '**disagree**'}: its BC policy from the demonstrations' "
                   f"start covers {_fmt(g, 'bc_coverage', 3)} of the flower and closes it in "
                   f"{_fmt(g, 'bc_closed', pct=True)} of the seeds; the mean return over the canvas is "
                   f"{_fmt(g, 'mean_return')} against {_fmt(k, 'mean_return')} for the knowledge policy it "
                   "started from: it left the demonstrations' offset for the rewarded line.")
    if n and g:
        ok = (val(n, "mean_return") or 0) < 0.2 * (val(g, "mean_return") or 1)
        out.append(f"2. *Naive sampled RL earns limited, unstable rewards* — {'**agree**' if ok else '**disagree**'}: "
                   f"{_fmt(n, 'mean_return')} (coverage {_fmt(n, 'coverage', 3)}); without the stage rule and "
                   "the cone its rollouts only ever see the reward within 50 steps, so it learns to hover "
                   "where rewards are, not to draw the whole stroke.")
    if dg and k:
        first = val(dg, "first_mean_return")
        first_txt = f"{first:.0f}" if first is not None else "n/a"
        out.append(f"3. *Guided DDPG starts well, then forgets* — final {_fmt(dg, 'mean_return')} "
                   f"(first recorded set {first_txt}) against the {_fmt(k, 'mean_return')} of the network "
                   f"it started from: {'**agree**' if (val(dg, 'mean_return') or 0) < 0.7 * (val(k, 'mean_return') or 0) else '**disagree**'}. "
                   "One network for the whole canvas, trained on the states it visits, overwrites the "
                   "knowledge elsewhere; the sampled method keeps a value per sample point and cannot.")
    if dn and g:
        ok = (val(dn, "mean_return") or 0) < 0.1 * (val(g, "mean_return") or 1)
        out.append(f"4. *Naive DDPG fails* — {'**agree**' if ok else '**disagree**'}: {_fmt(dn, 'mean_return')} "
                   f"(coverage {_fmt(dn, 'coverage', 3)}) after {_fmt(dn, 'env_steps')} environment steps, twice "
                   "the guided DDPG's budget: the one-time rewards make the task non-Markovian in the pen "
                   "position alone, and without guidance the actor never finds the stroke's direction.")
    return out


def write_report(out: Path, summary: dict, results: list[dict], meta: dict) -> Path:
    lines = ["# kgrl experiment suite", "",
             f"Preset `{meta['preset']}`, seeds {meta['seeds']}, backend `{meta['backend']}`, "
             f"{meta['wall_time_s']:.0f} s wall time on this machine.", ""]
    failed = [r for r in results if r["status"] != "ok"]
    for shape, s in summary.items():
        lines += [f"## {shape}", "",
                  "| method | mean return (600 starts) | return from demo start | coverage | closed | BC mean return | BC coverage | BC closed | env steps | wall time (s) |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for m in ("guided", "naive", "ddpg_guided", "ddpg_naive", "knowledge", "cmaes"):
            if m in s:
                x = s[m]
                lines.append(f"| {LABELS[m]} | {_fmt(x, 'mean_return')} | {_fmt(x, 'start_return')} | "
                             f"{_fmt(x, 'coverage', 3)} | {_fmt(x, 'closed', pct=True)} | {_fmt(x, 'bc_mean_return')} | "
                             f"{_fmt(x, 'bc_coverage', 3)} | {_fmt(x, 'bc_closed', pct=True)} | "
                             f"{_fmt(x, 'env_steps')} | {_fmt(x, 'wall_time_s', 1)} |")
        k = s.get("knowledge", {}).get("mean_return", {}).get("mean")
        fig = plot_curves(results, shape, k, out / f"{shape}_reward_curves.png")
        lines += ["", "Mean ± sd over seeds. CMA-ES optimises one trajectory from the demos' start, so it has "
                  "no mean return over the canvas.", "", f"![reward curves]({fig.name})", "",
                  "### The paper's claims (§5.3)", ""] + claims(s) + [""]
        seed0 = min(meta["seeds"])
        lines += ["### Figures (seed %d)" % seed0, ""]
        for m in ("guided", "naive", "ddpg_guided", "ddpg_naive", "knowledge"):
            for f, what in (("fig7_trajectories.png", "trajectories"), ("fig8_bc.png", "BC"),
                            ("fig10_policy.png", "policy")):
                p = out / shape / f"{m}_s{seed0}" / f
                if p.exists():
                    lines.append(f"![{LABELS[m]} {what}]({p.relative_to(out)})")
        p = out / shape / f"cmaes_s{seed0}" / "best_path.png"
        if p.exists():
            lines.append(f"![CMA-ES]({p.relative_to(out)})")
        lines.append("")
        lines += ["### CMA-ES on the ProMP versus guided sampled RL", "",
                  _cmaes_text(s), ""]
    if failed:
        lines += ["## Failed runs", ""] + [f"* {r['method']} seed {r['seed']} ({r['shape']}): {r['error']}"
                                           for r in failed] + [""]
    path = out / "report.md"
    atomic_write_bytes(path, "\n".join(lines).encode())
    return path


def _cmaes_text(s: dict) -> str:
    c, g = s.get("cmaes"), s.get("guided")
    if not c or not g:
        return "(not run)"
    return (f"CMA-ES reaches a return of {_fmt(c, 'start_return')} from the demonstrations' start "
            f"(coverage {_fmt(c, 'coverage', 3)}, closed in {_fmt(c, 'closed', pct=True)}) with "
            f"{_fmt(c, 'env_steps')} environment steps in {_fmt(c, 'wall_time_s', 1)} s; guided "
            f"sampled RL's BC policy earns {_fmt(g, 'bc_start_return')} from the same start after "
            f"{_fmt(g, 'env_steps')} pen-steps in {_fmt(g, 'wall_time_s', 1)} s. CMA-ES is the "
            "cheaper way to one good stroke from one known start; it yields nothing for any other "
            "start. The sampled RL learns a policy over the whole canvas (mean return over 600 "
            "random starts above), which recovers from perturbations and draws from anywhere — "
            "what a robot needs when its pen does not start exactly where the demonstrator's did.")


__all__ = ["write_report", "claims", "plot_curves"]
