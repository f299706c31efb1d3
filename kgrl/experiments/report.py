"""``report.md`` of an experiment suite: table, figures, and the paper's §5.3 claims checked."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kgrl.io import atomic_savefig, atomic_write_bytes

LABELS = {"guided": "1 guided sampled RL", "naive": "2 naive sampled RL",
          "ddpg_guided": "3 guided DDPG", "ddpg_naive": "4 naive DDPG",
          "knowledge": "5 knowledge only", "cmaes": "CMA-ES on the ProMP",
          "guided_phase": "1 with the phase state"}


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


@dataclass(frozen=True)
class ClaimCriteria:
    """The numbers behind each §5.3 verdict (shown beside it in the report)."""

    complete_coverage: float = 0.9
    """Claim 1: the guided BC policy's coverage from the demos' start is at least this."""
    limited: float = 0.2
    """Claim 2: naive sampled RL's mean return is below this fraction of the guided one's."""
    unstable_cv: float = 0.1
    """Claim 2: the naive curve's relative spread (sd / mean over its second half) is at
    least this, and at least twice the guided curve's."""
    starts_well: float = 0.8
    """Claim 3: guided DDPG's first recorded set reaches this fraction of knowledge only."""
    forgets: float = 0.7
    """Claim 3: its final mean return falls below this fraction of its first set."""
    fails: float = 0.1
    """Claim 4: naive DDPG's mean return is below this fraction of guided sampled RL's."""
    fails_coverage: float = 0.2
    """Claim 4: and its coverage from the demos' start is below this."""


CRITERIA = ClaimCriteria()


def _val(x: dict | None, key: str) -> float | None:
    """The mean of ``key`` over seeds, or None when it was not measured (or is not finite)."""
    if not x or key not in x or x[key]["mean"] is None or not np.isfinite(x[key]["mean"]):
        return None
    return float(x[key]["mean"])


def _curve_cv(results: list[dict], shape: str, method: str) -> float | None:
    """Relative spread of a learning curve: sd / mean over its second half, averaged over
    seeds (None without curves)."""
    cvs = []
    for r in results:
        if r["method"] == method and r["shape"] == shape and r["status"] == "ok" and r.get("curve"):
            c = np.asarray(r["curve"], dtype=float)[len(r["curve"]) // 2:]
            if len(c) >= 2 and np.isfinite(c).all() and abs(c.mean()) > 0:
                cvs.append(float(c.std() / abs(c.mean())))
    return float(np.mean(cvs)) if cvs else None


class _Check:
    """One numeric criterion: ``value op threshold``, shown next to the verdict."""

    def __init__(self, text: str, value: float | None, op: str, threshold: float | None,
                 fmt: str = ".0f"):
        self.text, self.value, self.op, self.threshold, self.fmt = text, value, op, threshold, fmt
        if value is None or threshold is None:
            self.ok = None
        else:
            self.ok = bool(value >= threshold if op == ">=" else value > threshold if op == ">"
                           else value < threshold if op == "<" else value <= threshold)

    def line(self) -> str:
        v = "n/a" if self.value is None else format(self.value, self.fmt)
        t = "n/a" if self.threshold is None else format(self.threshold, self.fmt)
        mark = {True: "yes", False: "**no**", None: "not measured"}[self.ok]
        return f"   - {self.text}: {v} {self.op} {t} — {mark}"


def _claim(title: str, checks: list[_Check], note: str = "") -> list[str]:
    oks = [c.ok for c in checks]
    verdict = ("not measured" if any(o is None for o in oks) else
               "agree" if all(oks) else "disagree")
    return [f"{title} — **{verdict}** ({sum(o is True for o in oks)} of {len(oks)} criteria met)"
            + (f". {note}" if note else "")] + [c.line() for c in checks]


def claims(s: dict, results: list[dict] | None = None, shape: str = "flower",
           closed: bool = True, criteria: ClaimCriteria = CRITERIA) -> list[str]:
    """§5.3, point by point: each verdict follows from the numeric criteria listed under it
    (thresholds in :data:`CRITERIA`); a criterion without numbers is "not measured"."""
    results = results or []
    g, n, dg, dn, k = (s.get(m) for m in ("guided", "naive", "ddpg_guided", "ddpg_naive", "knowledge"))
    C, out = criteria, []
    if g:
        checks = [_Check("BC coverage of the stroke from the demos' start", _val(g, "bc_coverage"),
                         ">=", C.complete_coverage, ".3f")]
        if closed:
            checks.append(_Check("share of seeds whose BC drawing closes the stroke",
                                 _val(g, "bc_closed"), ">=", 1.0, ".2f"))
        checks.append(_Check("mean return over the canvas, guided vs knowledge only",
                             _val(g, "mean_return"), ">", _val(k, "mean_return")))
        out += _claim("1. *Guided sampled RL learns a complete, environment-adapted strategy*", checks)
    if n and g:
        g_mean = _val(g, "mean_return")
        cv_n, cv_g = _curve_cv(results, shape, "naive"), _curve_cv(results, shape, "guided")
        out += _claim("2. *Naive sampled RL earns limited, unstable rewards*", [
            _Check("naive mean return", _val(n, "mean_return"), "<",
                   None if g_mean is None else C.limited * g_mean),
            _Check("relative spread of the naive curve (second half)", cv_n, ">=",
                   C.unstable_cv, ".3f"),
            _Check("... against twice the guided curve's", cv_n, ">=",
                   None if cv_g is None else 2 * cv_g, ".3f")])
    if dg and k:
        first, k_mean = _val(dg, "first_mean_return"), _val(k, "mean_return")
        out += _claim("3. *Guided DDPG starts well, then forgets*", [
            _Check("first recorded set's mean return (starts well: near knowledge only)", first,
                   ">=", None if k_mean is None else C.starts_well * k_mean),
            _Check("final mean return (forgets: it drops below its first set)",
                   _val(dg, "mean_return"), "<", None if first is None else C.forgets * first)])
    if dn and g:
        g_mean = _val(g, "mean_return")
        steps, g_steps = _val(dn, "env_steps"), _val(dg, "env_steps")
        budget = (f"It had {steps:.0f} environment steps, {_ratio(steps / g_steps)}× guided DDPG's "
                  f"{g_steps:.0f}." if steps and g_steps else "")
        out += _claim("4. *Naive DDPG fails*", [
            _Check("naive DDPG mean return", _val(dn, "mean_return"), "<",
                   None if g_mean is None else C.fails * g_mean),
            _Check("its coverage from the demos' start", _val(dn, "coverage"), "<",
                   C.fails_coverage, ".3f")], budget)
    return out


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
    cross = lambda u, v: u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]  # noqa: E731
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
"""Issue 9's target for the guided BC policy from the demonstrations' start."""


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
        why.append(f"crosses itself {facts['crossings']}x" + (
            ": a position-only policy has one action per point, so at a crossing it follows one "
            "branch" if worst < 0.8 else ""))
    if facts and facts["sharpest_turn_deg"] >= 90:
        why.append(f"turns up to {facts['sharpest_turn_deg']:.0f}° within 4 units" + (
            f": its legs' reward bands overlap within {facts['tip_overlap']:.0f} units of the "
            "vertex, where a cell pays once for both" if "tip_overlap" in facts else ""))
    return f"not met ({', '.join(miss)})" + (": " + "; ".join(why) if why else "")


def shape_table(summary: dict, facts: dict | None = None) -> list[str]:
    """One row per shape: the BC drawing from the demos' start of each sampled method —
    coverage, share of seeds closed, return as a fraction of tracing the stroke — and the
    target's verdict with the geometry behind a miss (``facts``: shape -> :func:`stroke_facts`
    plus ``closed``)."""
    methods = [m for m in ("guided", "guided_phase", "knowledge", "naive")
               if any(m in s for s in summary.values())]
    head = ("| shape | " + " | ".join(f"{LABELS[m]}: coverage / closed / return" for m in methods)
            + " | target (guided BC >= 0.97 on every seed, closes) |"
            + (" target, phase state |" if "guided_phase" in methods else ""))
    lines = ["## All shapes", "", "BC policy drawn from the pen-down point its run learned (the "
             "best-earning point within the run's `eval.start_radius` of the demonstrations' start), "
             "mean ± sd over seeds; each seed is also another demonstrator (generated demonstrations of "
             "that seed; the paper's flower keeps its recorded ones). Guided: the paper's position state; "
             "with the phase state: the memory state (`--rl-state phase`), an ablation.",
             "", head, "|---|" + "---|" * (len(methods) + 1 + ("guided_phase" in methods))]
    facts = facts or {}
    for shape, s in summary.items():
        cells = []
        for m in methods:
            x = s.get(m)
            demo = f" (demos' start {_fmt(x, 'bc_coverage_demos', 3)})" if x and "bc_coverage_demos" in x else ""
            cells.append("n/a" if not x else f"{_fmt(x, 'bc_coverage', 3)}{demo} / "
                         f"{_fmt(x, 'bc_closed', pct=True)} / {_fmt(x, 'bc_return_fraction', 2)}")
        f = facts.get(shape)
        cells.append(shape_verdict(s.get("guided"), f["closed"] if f else True, f))
        if "guided_phase" in methods:
            cells.append(shape_verdict(s.get("guided_phase"), f["closed"] if f else True, f))
        lines.append(f"| {shape} | " + " | ".join(cells) + " |")
    return lines + [""]


def _facts(out: Path, results: list[dict]) -> dict:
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
        facts[sh] = {**stroke_facts(task.standard.points, task.standard.closed,
                                    task.config.line_halfwidth), "closed": task.standard.closed}
    return facts


def drawings_sheet(out: Path, summary: dict, results: list[dict], seed: int,
                   method: str = "guided") -> Path | None:
    """``drawings.png`` (``drawings_<method>.png`` for another method): every shape's BC
    drawing of ``method`` (seed ``seed``) from its pen-down point, with the stroke's undrawn
    points; None when no run has its ``bc_paths.npz``."""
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
            drawn = load_npz(run_dir / "bc_paths.npz", keys=(m["style"],))[m["style"]]
        except (KgrlError, KeyError, OSError):
            continue
        done = (", closed" if task.standard.closed else ", no gap") if m["closed"] else ""
        panels.append((f"{shape}: coverage {m['coverage']:.3f}{done}", task, drawn))
    name = "drawings.png" if method == "guided" else f"drawings_{method}.png"
    return plot_drawings(panels, Path(out) / name) if panels else None


def write_report(out: Path, summary: dict, results: list[dict], meta: dict) -> Path:
    lines = ["# kgrl experiment suite", "",
             f"Preset `{meta['preset']}`, seeds {meta['seeds']}, backend `{meta['backend']}`, "
             f"{meta['wall_time_s']:.0f} s wall time on this machine.", ""]
    failed = [r for r in results if r["status"] != "ok"]
    if len(summary) > 1:
        lines += shape_table(summary, _facts(out, results))
        seed0 = min(meta["seeds"])
        for method in ("guided", "guided_phase"):
            sheet = drawings_sheet(out, summary, results, seed0, method)
            if sheet:
                lines += [f"{LABELS[method]}: BC drawings, seed {seed0} (blue; green: pen down; "
                          "red: the stroke's undrawn points):", "", f"![{method} BC drawings]({sheet.name})", ""]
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
                  "### The paper's claims (§5.3)", ""]
        if meta["preset"] != "paper":
            lines += [f"Preset `{meta['preset']}` runs far below the paper's budgets (iterations, "
                      "environment steps, BC epochs): the verdicts below are not meaningful at "
                      "this budget; run the `paper` preset to check the claims.", ""]
        closed = all(r.get("stroke_closed", True) for r in results if r["shape"] == shape)
        lines += claims(s, results, shape, closed) + [""]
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


def _ratio(x: float) -> str:
    return f"{x:.2f}" if x < 10 else f"{x:.0f}"


def _cmaes_text(s: dict) -> str:
    """The CMA-ES comparison, every number and comparison computed."""
    c, g = s.get("cmaes"), s.get("guided")
    if not c or not g:
        return "(not run)"
    c_ret, g_ret = _val(c, "start_return"), _val(g, "bc_start_return")
    c_steps, g_steps = _val(c, "env_steps"), _val(g, "env_steps")
    parts = [f"CMA-ES reaches a return of {_fmt(c, 'start_return')} from the demonstrations' start "
             f"(coverage {_fmt(c, 'coverage', 3)}, closed in {_fmt(c, 'closed', pct=True)}) with "
             f"{_fmt(c, 'env_steps')} environment steps in {_fmt(c, 'wall_time_s', 1)} s; guided "
             f"sampled RL's BC policy earns {_fmt(g, 'bc_start_return')} from the same start after "
             f"{_fmt(g, 'env_steps')} pen-steps in {_fmt(g, 'wall_time_s', 1)} s."]
    if None not in (c_ret, g_ret):
        parts.append(f"From that start CMA-ES earns {_ratio(c_ret / g_ret)}× the guided BC policy's "
                     f"return" + (f" with {_ratio(g_steps / c_steps)}× fewer environment steps."
                                  if c_steps and g_steps and c_steps < g_steps else
                                  f" with {_ratio(c_steps / g_steps)}× as many environment steps."
                                  if c_steps and g_steps else "."))
    g_mean = _val(g, "bc_mean_return")
    if g_mean is not None:
        parts.append("CMA-ES optimises one trajectory from one start and has no policy elsewhere; "
                     f"the guided BC policy earns a mean return of {g_mean:.0f} over the "
                     "evaluation's random starts on the whole canvas.")
    return " ".join(parts)


__all__ = ["write_report", "claims", "plot_curves", "shape_table", "ClaimCriteria", "CRITERIA"]
