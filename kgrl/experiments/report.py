"""``report.md`` of an experiment suite: table, figures, and the paper's §5.3 claims checked."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kgrl.experiments.claims import CRITERIA, ClaimCriteria, claims, ratio_text, seed_mean
from kgrl.io import atomic_savefig, atomic_write_bytes

LABELS = {
    "guided": "1 guided sampled RL",
    "naive": "2 naive sampled RL",
    "ddpg_guided": "3 guided DDPG",
    "ddpg_naive": "4 naive DDPG",
    "knowledge": "5 knowledge only",
    "cmaes": "CMA-ES on the ProMP",
    "guided_phase": "1 with the phase state",
}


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

    methods = [
        m
        for m in ("guided", "naive", "ddpg_guided", "ddpg_naive")
        if any(r["method"] == m and r["shape"] == shape and r["status"] == "ok" for r in results)
    ]
    fig, axes = plt.subplots(1, max(len(methods), 1), figsize=(4.2 * max(len(methods), 1), 3.4), squeeze=False)
    for ax, m in zip(axes[0], methods):
        curves = [
            r["curve"]
            for r in results
            if r["method"] == m and r["shape"] == shape and r["status"] == "ok" and r["curve"]
        ]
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


def stroke_facts(points: np.ndarray, closed: bool, halfwidth: float = 3.0) -> dict:
    """Geometry that explains a hard stroke: how often it crosses itself (segment pairs that
    intersect, neighbours excluded), its sharpest turn between 4-unit steps (degrees) and
    ``tip_overlap``: within that many units of such a vertex (interior angle θ = 180° − turn)
    the ±``halfwidth`` reward bands of its two legs overlap, h / sin(θ/2) — there
    every cell pays once for both legs, so going into the tip earns little."""
    from kgrl.task import StandardTrajectory

    p = StandardTrajectory(np.asarray(points, dtype=np.float64), closed=closed).resample(4.0)
    a, b = p[:-1], p[1:]
    d = b - a
    n = len(a)
    i, j = np.triu_indices(n, k=2)
    if closed and n > 2:  # the closing segment touches the first one
        keep = ~((i == 0) & (j == n - 1))
        i, j = i[keep], j[keep]
    cross = lambda u, v: u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    den = cross(d[i], d[j])
    ok = np.abs(den) > 1e-12
    t = np.where(ok, cross(a[j] - a[i], d[j]) / np.where(ok, den, 1), -1)
    u = np.where(ok, cross(a[j] - a[i], d[i]) / np.where(ok, den, 1), -1)
    crossings = int(np.sum(ok & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)))
    un = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    turn = np.degrees(np.arccos(np.clip(np.sum(un[:-1] * un[1:], axis=1), -1, 1)))
    sharpest = float(turn.max()) if len(turn) else 0.0
    half_angle = np.radians(180.0 - sharpest) / 2
    overlap = halfwidth / np.sin(half_angle) if half_angle > 1e-9 else float("inf")
    return {"crossings": crossings, "sharpest_turn_deg": sharpest, "tip_overlap": float(overlap)}


TARGET_COVERAGE = 0.97
"""The shape sweep's target: the guided BC policy covers this much of every stroke from its
learned pen-down point, on every seed."""


def shape_verdict(x: dict | None, closed: bool, facts: dict | None) -> str:
    """Guided BC against the target (coverage >= 0.97 on every seed, closes every closed
    stroke), and what in the stroke's geometry explains a miss."""
    if not x or "bc_coverage" not in x:
        return "not measured"
    cov = x["bc_coverage"]
    worst = cov["min"] if cov.get("min") is not None else cov["mean"]
    share = x.get("bc_closed", {}).get("mean", 0)
    miss = []
    if worst < TARGET_COVERAGE:
        miss.append(f"min coverage {worst:.3f}")
    if closed and share < 1.0:
        miss.append(f"closed on {share:.0%} of seeds")
    if not miss:
        return "met"
    why = []  # the stroke's geometry; the branch explanation only where most of it is missed
    if facts and facts["crossings"]:
        why.append(
            f"crosses itself {facts['crossings']}x"
            + (
                ": a position-only policy has one action per point, so at a crossing it follows one branch"
                if worst < 0.8
                else ""
            )
        )
    if facts and facts["sharpest_turn_deg"] >= 90:
        why.append(
            f"turns up to {facts['sharpest_turn_deg']:.0f}° within 4 units"
            + (
                f": its legs' reward bands overlap within {facts['tip_overlap']:.0f} units of the "
                "vertex, where a cell pays once for both"
                if "tip_overlap" in facts
                else ""
            )
        )
    return f"not met ({', '.join(miss)})" + (": " + "; ".join(why) if why else "")


def shape_table(summary: dict, facts: dict | None = None) -> list[str]:
    """One row per shape: the BC drawing from the demos' start of each sampled method —
    coverage, share of seeds closed, return as a fraction of tracing the stroke — and the
    target's verdict with the geometry behind a miss (``facts``: shape -> :func:`stroke_facts`
    plus ``closed``)."""
    methods = [m for m in ("guided", "guided_phase", "knowledge", "naive") if any(m in s for s in summary.values())]
    head = (
        "| shape | "
        + " | ".join(f"{LABELS[m]}: coverage / closed / return" for m in methods)
        + " | target (guided BC >= 0.97 on every seed, closes) |"
        + (" target, phase state |" if "guided_phase" in methods else "")
    )
    lines = [
        "## All shapes",
        "",
        "BC policy drawn from the pen-down point its run learned (the "
        "best-earning point within the run's `eval.start_radius` of the demonstrations' start), "
        "mean ± sd over seeds; each seed is also another demonstrator (generated demonstrations of "
        "that seed; the paper's flower keeps its recorded ones). Guided: the paper's position state; "
        "with the phase state: the memory state (`--rl-state phase`), an ablation.",
        "",
        head,
        "|---|" + "---|" * (len(methods) + 1 + ("guided_phase" in methods)),
    ]
    facts = facts or {}
    for shape, s in summary.items():
        cells = []
        for m in methods:
            x = s.get(m)
            demo = f" (demos' start {_fmt(x, 'bc_coverage_demos', 3)})" if x and "bc_coverage_demos" in x else ""
            cells.append(
                "n/a"
                if not x
                else f"{_fmt(x, 'bc_coverage', 3)}{demo} / "
                f"{_fmt(x, 'bc_closed', pct=True)} / {_fmt(x, 'bc_return_fraction', 2)}"
            )
        f = facts.get(shape)
        cells.append(shape_verdict(s.get("guided"), f["closed"] if f else True, f))
        if "guided_phase" in methods:
            cells.append(shape_verdict(s.get("guided_phase"), f["closed"] if f else True, f))
        lines.append(f"| {shape} | " + " | ".join(cells) + " |")
    return lines + [""]


LINE_TARGETS = {"precision": 0.99, "stray": 5.0, "length_open": 1.10, "length_closed": 1.15, "wobble": 0.3}
"""What a drawing must meet beside its coverage: precision at least, stray units at most, its
length at most this many times the stroke's, wobble at most max(this, the demonstrations')."""


def line_table(summary: dict, facts: dict | None = None, method: str = "guided") -> list[str]:
    """One row per shape: what ``method``'s BC drawing, from its learned pen-down point to its
    learned stop, drew besides the stroke — coverage and closure of that drawing, precision,
    stray ink, length over the stroke's, wobble against the demonstrations' — worst over
    seeds, and the verdict on :data:`LINE_TARGETS`."""
    t = LINE_TARGETS
    lines = [
        "## What else the pen drew",
        "",
        f"{LABELS.get(method, method)}, BC drawing to its learned stop (what the arm draws), worst over seeds: "
        f"coverage (min), precision (min), stray units (max), length / stroke (max), wobble units (max) against "
        f"the demonstrations' (median); target: precision >= {t['precision']}, stray <= {t['stray']:g}, length <= "
        f"{t['length_open']}x ({t['length_closed']}x closed), wobble <= max({t['wobble']}, demonstrations').",
        "",
        "| shape | coverage | closed | precision | stray | length | wobble (demos) | met |",
        "|---|---|---|---|---|---|---|---|",
    ]
    facts = facts or {}
    for shape, s in summary.items():
        x = s.get(method)
        if not x or "bc_drawn_precision" not in x:
            continue
        closed = facts.get(shape, {}).get("closed", False)
        v = {
            k: x.get(f"bc_drawn_{k}", {})
            for k in ("coverage", "closed", "precision", "stray_length", "length_ratio", "wobble")
        }
        demos = (x.get("demos_wobble") or {}).get("max") or 0.0
        ok = (
            v["coverage"]["min"] >= 0.97
            and (not closed or v["closed"]["min"] == 1.0)
            and v["precision"]["min"] >= t["precision"]
            and v["stray_length"]["max"] <= t["stray"]
            and v["length_ratio"]["max"] <= (t["length_closed"] if closed else t["length_open"])
            and v["wobble"]["max"] <= max(t["wobble"], demos)
        )
        lines.append(
            f"| {shape} | {v['coverage']['min']:.3f} | {_fmt(x, 'bc_drawn_closed', pct=True) if closed else '—'} | "
            f"{v['precision']['min']:.3f} | {v['stray_length']['max']:.0f} | {v['length_ratio']['max']:.2f} | "
            f"{v['wobble']['max']:.2f} ({demos:.2f}) | {'**yes**' if ok else 'no'} |"
        )
    return lines + [""]


def run_facts(out: Path, results: list[dict]) -> dict:
    """:func:`stroke_facts` of each shape, read from one of its run folders."""
    from kgrl.errors import KgrlError
    from kgrl.experiments.run import load_run_task

    facts = {}
    for r in results:
        sh = r.get("shape")
        if sh in facts or r.get("status") != "ok":
            continue
        try:
            task, _ = load_run_task(Path(out) / sh / f"{r['method']}_s{r['seed']}")
        except (KgrlError, KeyError, OSError):
            continue
        facts[sh] = {
            **stroke_facts(task.standard.points, task.standard.closed, task.config.line_halfwidth),
            "closed": task.standard.closed,
        }
    return facts


def drawings_sheet(out: Path, summary: dict, results: list[dict], seed: int, method: str = "guided") -> Path | None:
    """``drawings.png`` (``drawings_<method>.png`` for another method): every shape's BC
    drawing of ``method`` (seed ``seed``) from its learned pen-down point to its learned stop,
    its stray ink coloured, with the stroke's undrawn points; None when no run has its
    ``bc_paths.npz``."""
    from kgrl.errors import KgrlError
    from kgrl.experiments.plots import plot_drawings
    from kgrl.experiments.run import load_metrics, load_run_task
    from kgrl.io import load_npz

    ok = {(r["shape"], r["method"], r["seed"]) for r in results if r.get("status") == "ok"}
    panels = []
    for shape in summary:
        if (shape, method, seed) not in ok:
            continue
        run_dir = Path(out) / shape / f"{method}_s{seed}"
        try:
            task, _ = load_run_task(run_dir)
            m = load_metrics(run_dir)["bc"]
            d = m.get("drawn", m)  # a run from before the drawn figures: its whole episode
            key = f"drawn_{m['style']}" if "drawn" in m else m["style"]
            drawn = load_npz(run_dir / "bc_paths.npz", keys=(key,))[key]
        except (KgrlError, KeyError, OSError):
            continue
        done = (", closed" if task.standard.closed else ", no gap") if d["closed"] else ""
        extra = f"\nprecision {d['precision']:.3f}, stray {d['stray_length']:.0f}" if "precision" in d else ""
        panels.append((f"{shape}: coverage {d['coverage']:.3f}{done}{extra}", task, drawn))
    name = "drawings.png" if method == "guided" else f"drawings_{method}.png"
    return plot_drawings(panels, Path(out) / name) if panels else None


def write_report(out: Path, summary: dict, results: list[dict], meta: dict) -> Path:
    """``report.md`` of a suite in ``out``: its setting, the cross-shape tables (a sweep of
    several shapes), then per shape its table, reward curves, the §5.3 claims, figures and
    the CMA-ES comparison; the failed runs last."""
    lines = [
        "# kgrl experiment suite",
        "",
        f"Preset `{meta['preset']}`, seeds {meta['seeds']}, backend `{meta['backend']}`, "
        f"{meta['wall_time_s']:.0f} s wall time on this machine.",
        "",
    ]
    if len(summary) > 1:
        lines += _all_shapes(out, summary, results, min(meta["seeds"]))
    for shape, s in summary.items():
        lines += _shape_section(out, shape, s, results, meta)
    failed = [r for r in results if r["status"] != "ok"]
    if failed:
        lines += (
            ["## Failed runs", ""]
            + [f"* {r['method']} seed {r['seed']} ({r['shape']}): {r['error']}" for r in failed]
            + [""]
        )
    path = out / "report.md"
    atomic_write_bytes(path, "\n".join(lines).encode())
    return path


def _all_shapes(out: Path, summary: dict, results: list[dict], seed0: int) -> list[str]:
    """A sweep's lines across its shapes: the shape and line tables and the BC drawings'
    sheets of seed ``seed0`` (guided and the phase state's)."""
    facts = run_facts(out, results)
    lines = shape_table(summary, facts) + line_table(summary, facts)
    for method in ("guided", "guided_phase"):
        sheet = drawings_sheet(out, summary, results, seed0, method)
        if sheet:
            lines += [
                f"{LABELS[method]}: BC drawings, seed {seed0} (blue; green: pen down; "
                "red: the stroke's undrawn points):",
                "",
                f"![{method} BC drawings]({sheet.name})",
                "",
            ]
    return lines


def _shape_section(out: Path, shape: str, s: dict, results: list[dict], meta: dict) -> list[str]:
    """One shape's section: its methods' table, the reward curves (``<shape>_reward_curves.png``),
    the §5.3 claims (with a warning below the paper's budgets), the figures of the lowest
    seed and the CMA-ES comparison."""
    lines = [f"## {shape}", "", *_method_table(s)]
    k = s.get("knowledge", {}).get("mean_return", {}).get("mean")
    fig = plot_curves(results, shape, k, out / f"{shape}_reward_curves.png")
    lines += [
        "",
        "Mean ± sd over seeds. CMA-ES optimises one trajectory from the demos' start, so it has "
        "no mean return over the canvas.",
        "",
        f"![reward curves]({fig.name})",
        "",
        "### The paper's claims (§5.3)",
        "",
    ]
    if meta["preset"] != "paper":
        lines += [
            f"Preset `{meta['preset']}` runs far below the paper's budgets (iterations, "
            "environment steps, BC epochs): the verdicts below are not meaningful at "
            "this budget; run the `paper` preset to check the claims.",
            "",
        ]
    closed = all(r.get("stroke_closed", True) for r in results if r["shape"] == shape)
    lines += claims(s, results, shape, closed) + [""]
    lines += _figure_links(out, shape, min(meta["seeds"]))
    lines += ["### CMA-ES on the ProMP versus guided sampled RL", "", _cmaes_text(s), ""]
    return lines


def _method_table(s: dict) -> list[str]:
    """A shape's table: per method (``s``: its summary) mean ± sd over seeds of the sampled
    policy's and the BC policy's numbers, env steps and wall time."""
    lines = [
        "| method | mean return (600 starts) | return from demo start | coverage | closed | BC mean return | BC coverage | BC closed | env steps | wall time (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in ("guided", "naive", "ddpg_guided", "ddpg_naive", "knowledge", "cmaes"):
        if m in s:
            x = s[m]
            lines.append(
                f"| {LABELS[m]} | {_fmt(x, 'mean_return')} | {_fmt(x, 'start_return')} | "
                f"{_fmt(x, 'coverage', 3)} | {_fmt(x, 'closed', pct=True)} | {_fmt(x, 'bc_mean_return')} | "
                f"{_fmt(x, 'bc_coverage', 3)} | {_fmt(x, 'bc_closed', pct=True)} | "
                f"{_fmt(x, 'env_steps')} | {_fmt(x, 'wall_time_s', 1)} |"
            )
    return lines


def _figure_links(out: Path, shape: str, seed0: int) -> list[str]:
    """The figures of seed ``seed0``'s runs of ``shape`` that exist (Figures 7, 8, 10 per
    method, CMA-ES's best path), linked relative to ``out``."""
    lines = [f"### Figures (seed {seed0})", ""]
    for m in ("guided", "naive", "ddpg_guided", "ddpg_naive", "knowledge"):
        for f, what in (
            ("fig7_trajectories.png", "trajectories"),
            ("fig8_bc.png", "BC"),
            ("fig10_policy.png", "policy"),
        ):
            p = out / shape / f"{m}_s{seed0}" / f
            if p.exists():
                lines.append(f"![{LABELS[m]} {what}]({p.relative_to(out)})")
    p = out / shape / f"cmaes_s{seed0}" / "best_path.png"
    if p.exists():
        lines.append(f"![CMA-ES]({p.relative_to(out)})")
    lines.append("")
    return lines


def _cmaes_text(s: dict) -> str:
    """The CMA-ES comparison, every number and comparison computed."""
    c, g = s.get("cmaes"), s.get("guided")
    if not c or not g:
        return "(not run)"
    c_ret, g_ret = seed_mean(c, "start_return"), seed_mean(g, "bc_start_return")
    c_steps, g_steps = seed_mean(c, "env_steps"), seed_mean(g, "env_steps")
    parts = [
        f"CMA-ES reaches a return of {_fmt(c, 'start_return')} from the demonstrations' start "
        f"(coverage {_fmt(c, 'coverage', 3)}, closed in {_fmt(c, 'closed', pct=True)}) with "
        f"{_fmt(c, 'env_steps')} environment steps in {_fmt(c, 'wall_time_s', 1)} s; guided "
        f"sampled RL's BC policy earns {_fmt(g, 'bc_start_return')} from the same start after "
        f"{_fmt(g, 'env_steps')} pen-steps in {_fmt(g, 'wall_time_s', 1)} s."
    ]
    if None not in (c_ret, g_ret):
        parts.append(
            f"From that start CMA-ES earns {ratio_text(c_ret / g_ret)}× the guided BC policy's "
            f"return"
            + (
                f" with {ratio_text(g_steps / c_steps)}× fewer environment steps."
                if c_steps and g_steps and c_steps < g_steps
                else f" with {ratio_text(c_steps / g_steps)}× as many environment steps."
                if c_steps and g_steps
                else "."
            )
        )
    g_mean = seed_mean(g, "bc_mean_return")
    if g_mean is not None:
        parts.append(
            "CMA-ES optimises one trajectory from one start and has no policy elsewhere; "
            f"the guided BC policy earns a mean return of {g_mean:.0f} over the "
            "evaluation's random starts on the whole canvas."
        )
    return " ".join(parts)


__all__ = ["write_report", "claims", "plot_curves", "shape_table", "run_facts", "ClaimCriteria", "CRITERIA"]
