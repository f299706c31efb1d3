"""The paper's §5.3 claims, checked point by point against a suite's numbers: each verdict
follows from numeric criteria (:class:`ClaimCriteria`) shown under it; ``report.md``
(:mod:`kgrl.experiments.report`) prints them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ClaimCriteria:
    """The numbers behind each §5.3 verdict (shown beside it in the report)."""

    complete_coverage: float = 0.9
    """Claim 1: the guided BC policy's coverage from its learned pen-down point (in the paper's
    setting, ``eval.start_radius`` 0, the demonstrations' start itself) is at least this."""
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


def seed_mean(x: dict | None, key: str) -> float | None:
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
            c = np.asarray(r["curve"], dtype=float)[len(r["curve"]) // 2 :]
            if len(c) >= 2 and np.isfinite(c).all() and abs(c.mean()) > 0:
                cvs.append(float(c.std() / abs(c.mean())))
    return float(np.mean(cvs)) if cvs else None


class _Check:
    """One numeric criterion: ``value op threshold``, shown next to the verdict."""

    def __init__(self, text: str, value: float | None, op: str, threshold: float | None, fmt: str = ".0f"):
        self.text, self.value, self.op, self.threshold, self.fmt = text, value, op, threshold, fmt
        if value is None or threshold is None:
            self.ok = None
        else:
            self.ok = bool(
                value >= threshold
                if op == ">="
                else value > threshold
                if op == ">"
                else value < threshold
                if op == "<"
                else value <= threshold
            )

    def line(self) -> str:
        v = "n/a" if self.value is None else format(self.value, self.fmt)
        t = "n/a" if self.threshold is None else format(self.threshold, self.fmt)
        mark = {True: "yes", False: "**no**", None: "not measured"}[self.ok]
        return f"   - {self.text}: {v} {self.op} {t} — {mark}"


def _claim(title: str, checks: list[_Check], note: str = "") -> list[str]:
    oks = [c.ok for c in checks]
    verdict = "not measured" if any(o is None for o in oks) else "agree" if all(oks) else "disagree"
    return [
        f"{title} — **{verdict}** ({sum(o is True for o in oks)} of {len(oks)} criteria met)"
        + (f". {note}" if note else "")
    ] + [c.line() for c in checks]


def claims(
    s: dict,
    results: list[dict] | None = None,
    shape: str = "flower",
    closed: bool = True,
    criteria: ClaimCriteria = CRITERIA,
) -> list[str]:
    """§5.3, point by point: each verdict follows from the numeric criteria listed under it
    (thresholds in :data:`CRITERIA`); a criterion without numbers is "not measured". A claim
    is checked when the suite ran the methods it compares."""
    results = results or []
    g, n, dg, dn, k = (s.get(m) for m in ("guided", "naive", "ddpg_guided", "ddpg_naive", "knowledge"))
    out = []
    if g:
        out += _claim_complete(g, k, closed, criteria)
    if n and g:
        out += _claim_limited(n, g, results, shape, criteria)
    if dg and k:
        out += _claim_forgets(dg, k, criteria)
    if dn and g:
        out += _claim_fails(dn, g, dg, criteria)
    return out


def _claim_complete(g: dict, k: dict | None, closed: bool, C: ClaimCriteria) -> list[str]:
    """Claim 1 from guided sampled RL's numbers ``g`` and knowledge only's ``k``: its BC
    policy covers (and, for a ``closed`` stroke, closes) the stroke and it earns more over
    the canvas than the knowledge alone."""
    checks = [
        _Check(
            "BC coverage of the stroke from its learned pen-down point",
            seed_mean(g, "bc_coverage"),
            ">=",
            C.complete_coverage,
            ".3f",
        )
    ]
    if closed:
        checks.append(
            _Check("share of seeds whose BC drawing closes the stroke", seed_mean(g, "bc_closed"), ">=", 1.0, ".2f")
        )
    checks.append(
        _Check(
            "mean return over the canvas, guided vs knowledge only",
            seed_mean(g, "mean_return"),
            ">",
            seed_mean(k, "mean_return"),
        )
    )
    return _claim("1. *Guided sampled RL learns a complete, environment-adapted strategy*", checks)


def _claim_limited(n: dict, g: dict, results: list[dict], shape: str, C: ClaimCriteria) -> list[str]:
    """Claim 2 from naive (``n``) and guided (``g``) sampled RL's numbers and the learning
    curves of ``shape`` in ``results``: naive earns a small share of guided's return, on a
    curve that spreads more."""
    g_mean = seed_mean(g, "mean_return")
    cv_n, cv_g = _curve_cv(results, shape, "naive"), _curve_cv(results, shape, "guided")
    return _claim(
        "2. *Naive sampled RL earns limited, unstable rewards*",
        [
            _Check(
                "naive mean return",
                seed_mean(n, "mean_return"),
                "<",
                None if g_mean is None else C.limited * g_mean,
            ),
            _Check("relative spread of the naive curve (second half)", cv_n, ">=", C.unstable_cv, ".3f"),
            _Check("... against twice the guided curve's", cv_n, ">=", None if cv_g is None else 2 * cv_g, ".3f"),
        ],
    )


def _claim_forgets(dg: dict, k: dict, C: ClaimCriteria) -> list[str]:
    """Claim 3 from guided DDPG's numbers ``dg`` and knowledge only's ``k``: its first set
    earns near the knowledge's return, its last far less than its first."""
    first, k_mean = seed_mean(dg, "first_mean_return"), seed_mean(k, "mean_return")
    return _claim(
        "3. *Guided DDPG starts well, then forgets*",
        [
            _Check(
                "first recorded set's mean return (starts well: near knowledge only)",
                first,
                ">=",
                None if k_mean is None else C.starts_well * k_mean,
            ),
            _Check(
                "final mean return (forgets: it drops below its first set)",
                seed_mean(dg, "mean_return"),
                "<",
                None if first is None else C.forgets * first,
            ),
        ],
    )


def _claim_fails(dn: dict, g: dict, dg: dict | None, C: ClaimCriteria) -> list[str]:
    """Claim 4 from naive DDPG's numbers ``dn`` and guided sampled RL's ``g``: a small share
    of guided's return and little coverage; the note compares its environment steps with
    guided DDPG's (``dg``)."""
    g_mean = seed_mean(g, "mean_return")
    steps, g_steps = seed_mean(dn, "env_steps"), seed_mean(dg, "env_steps")
    budget = (
        f"It had {steps:.0f} environment steps, {ratio_text(steps / g_steps)}× guided DDPG's {g_steps:.0f}."
        if steps and g_steps
        else ""
    )
    return _claim(
        "4. *Naive DDPG fails*",
        [
            _Check(
                "naive DDPG mean return",
                seed_mean(dn, "mean_return"),
                "<",
                None if g_mean is None else C.fails * g_mean,
            ),
            _Check("its coverage from the demos' start", seed_mean(dn, "coverage"), "<", C.fails_coverage, ".3f"),
        ],
        budget,
    )


def ratio_text(x: float) -> str:
    return f"{x:.2f}" if x < 10 else f"{x:.0f}"


__all__ = ["ClaimCriteria", "CRITERIA", "claims", "seed_mean", "ratio_text"]
