"""Drawings of several strokes, end to end, as a user runs them: ``kgrl train --drawing``
then ``kgrl draw --policy`` (open loop, and closed loop with ``--closed-loop``).

    python scripts/bench_drawing.py [--drawings flower house signature] [--closed-loop] [--out DIR] [--smoke]

Targets: every stroke's guided BC coverage >= 0.97 (its run's own evaluation) and its ink
coverage on the arm; what else it drew (its BC drawing and its ink: precision >= 0.99, stray
<= 5 units, length <= 1.10x, 1.15x closed, wobble <= max(0.3, the demonstrations')); no ink
laid while travelling; the whole drawing within the joint limits; learning on 2 cores within 2x the longest stroke's own ``kgrl train`` time plus a
third of it per extra stroke (the longest stroke is trained alone once to measure that).
``--smoke``: a drawing of two strokes (``SMOKE_SVG``) learned by 2-iteration runs
(``_smoke.TINY_RUN``), drawn open and closed loop.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _smoke

SMOKE_SVG = (
    '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 100 80">'
    '<path id="wave" d="M 10 60 C 30 20 50 100 90 50"/>'
    '<circle id="dot" cx="50" cy="20" r="10"/></svg>'
)
"""The smoke run's drawing: an open wave and a closed circle above it."""


def _kgrl(*args: str) -> float:
    """Wall time of one ``kgrl`` command; exit 1 (a drawing that broke a joint limit, recorded
    in its score.json) is a result, anything else an error."""
    t0 = time.perf_counter()
    rc = subprocess.run(
        [sys.executable, "-m", "kgrl.cli", *args, "--no-progress"], stdout=subprocess.DEVNULL
    ).returncode
    if rc not in (0, 1) or (rc == 1 and args[0] != "draw"):
        raise SystemExit(f"kgrl {' '.join(args)}: exit {rc}")
    return time.perf_counter() - t0


LINE = ("precision", "stray_length", "length_ratio", "wobble")
"""What else a stroke drew beside its coverage (``kgrl.task.line.line_metrics``)."""


def _bc_line(run: Path) -> dict:
    """A stroke's BC drawing, from its learned pen-down to its learned stop (metrics.json's
    ``bc.drawn``), with the demonstrations' wobble."""
    m = json.loads((run / "metrics.json").read_text())
    return {**{k: m["bc"]["drawn"][k] for k in LINE}, "demos_wobble": m["demos"]["wobble"]}


def bench(name: str, out: Path, closed_loop: bool, size=()) -> dict:
    """One drawing (a shipped name or an SVG file) learned, its longest stroke learned alone,
    and drawn; ``size``: options of every ``kgrl train``."""
    stem = Path(name).stem
    run, draw = out / stem / "run", out / stem / "draw"
    learn_s = _kgrl("train", "--drawing", name, *size, "--out", str(run))
    d = json.loads((run / "drawing.json").read_text())
    longest = max(range(len(d["strokes"])), key=lambda k: d["strokes"][k]["length"])
    s = d["strokes"][longest]
    single_s = _kgrl(
        "train",
        "--standard",
        str(run / "standards" / f"{s['folder']}.csv"),
        "--closed" if s["closed"] else "--no-closed",
        *size,
        "--out",
        str(out / stem / "longest"),
    )
    draw_s = _kgrl("draw", "--policy", str(run), "--out", str(draw), "--no-video")
    sc = json.loads((draw / "score.json").read_text())
    res = {
        "drawing": stem,
        "strokes": len(d["strokes"]),
        "learn_s": learn_s,
        "longest_stroke_s": single_s,
        "budget_s": single_s * (2 + (len(d["strokes"]) - 1) / 3),
        "draw_s": draw_s,
        "bc_coverage": [r["bc_coverage"] for r in d["results"]],
        "ink_coverage": [x["ink_coverage"] for x in sorted(sc["strokes"], key=lambda x: x["folder"])],
        "bc_line": [_bc_line(run / r["folder"]) for r in d["strokes"]],
        "ink_line": [{k: x[f"ink_{k}"] for k in LINE} for x in sorted(sc["strokes"], key=lambda x: x["folder"])],
        "drawing_precision": sc["drawing_precision"],
        "drawing_stray_length": sc["drawing_stray_length"],
        "travel_ink_points": sc["travel_ink_points"],
        "joint_limits_ok": sc["joint_limits_ok"],
    }
    if closed_loop:
        res["closed_draw_s"] = _kgrl(
            "draw", "--policy", str(run), "--out", str(out / stem / "closed"), "--no-video", "--closed-loop"
        )
        c = json.loads((out / stem / "closed" / "score.json").read_text())
        res["closed_ink_coverage"] = [x["ink_coverage"] for x in sorted(c["strokes"], key=lambda x: x["folder"])]
        res["closed_travel_ink_points"] = c["travel_ink_points"]
        res["closed_joint_limits_ok"] = c["joint_limits_ok"]
    return res


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--drawings", nargs="+", default=None, help="default flower house signature; --smoke SMOKE_SVG")
    ap.add_argument("--closed-loop", action="store_true", help="also draw each in closed loop (--smoke: always)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None, help="default OUT/bench_drawing.json")
    _smoke.add_smoke(ap)
    args = ap.parse_args(argv)
    _smoke.outputs(args, "bench_drawing")
    out = args.out or Path(tempfile.mkdtemp(prefix="kgrl_bench_drawing_"))
    if args.drawings is None and args.smoke:
        out.mkdir(parents=True, exist_ok=True)
        (out / "two.svg").write_text(SMOKE_SVG)
        args.drawings = [str(out / "two.svg")]
    size = _smoke.TINY_RUN if args.smoke else ()
    closed = args.closed_loop or args.smoke
    rows = [bench(n, out, closed, size) for n in args.drawings or ["flower", "house", "signature"]]
    print(
        f"{'drawing':10s} {'n':>2s} {'learn s':>8s} {'budget s':>8s} {'min BC cov':>10s} "
        f"{'min ink cov':>11s} {'travel ink':>10s} {'limits':>6s}"
    )
    for r in rows:
        print(
            f"{r['drawing']:10s} {r['strokes']:2d} {r['learn_s']:8.1f} {r['budget_s']:8.1f} "
            f"{min(r['bc_coverage']):10.3f} {min(r['ink_coverage']):11.3f} {r['travel_ink_points']:10d} "
            f"{'ok' if r['joint_limits_ok'] else 'NO':>6s}"
            + (
                f"  closed loop: min ink cov {min(r['closed_ink_coverage']):.3f}, travel ink "
                f"{r['closed_travel_ink_points']}"
                if "closed_ink_coverage" in r
                else ""
            )
        )
    for r in rows:
        ink = r["ink_line"]
        print(
            f"{r['drawing']:10s} ink: min precision {min(x['precision'] for x in ink):.3f}, max stray "
            f"{max(x['stray_length'] for x in ink):.0f} units, max length {max(x['length_ratio'] for x in ink):.2f}x, "
            f"max wobble {max(x['wobble'] for x in ink):.2f} (demos' max "
            f"{max(x['demos_wobble'] for x in r['bc_line']):.2f}); whole drawing precision {r['drawing_precision']:.3f}"
        )
    path = args.json or out / "bench_drawing.json"
    _smoke.write(path, rows)
    print(f"-> {path}")
    return rows


if __name__ == "__main__":
    main()
