"""A signature from the recording page to the simulated arm, timed as a person meets it.

    python scripts/bench_signature.py [--repeats 3] [--takes 5] [--out DIR] [--smoke]

1. **Recorded**: the shipped signature's strokes are the template of a ``kgrl record
   --drawing`` session (:class:`kgrl.record.drawing.DrawingSession` behind the real
   :class:`kgrl.record.server.RecordServer`); ``--takes`` demonstrations of the whole drawing
   are POSTed to it over HTTP as the page sends them — each with its strokes in a new random
   order, at an uneven speed (a slowly varying pen speed, a different pace per take) and
   0.2-0.8 s pen lifts — and the page's answer must keep every take.
2. **Learned**: ``kgrl train --drawing RECORDING`` (the whole command, a fresh folder each
   time) ``--repeats`` times; the shipped signature's own ``kgrl train --drawing signature
   --demo-n-demos 5`` as often (the issue's target: median <= 40 s on 2 cores).
3. **Drawn**: ``kgrl demo --from RECORDING --no-video --no-rerun`` once: learned again at
   the demo's setting and drawn with the simulated arm; each stroke's ink coverage,
   precision and stray ink, and the ink laid while travelling (0 is the target).

Each timing is stated with the machine's reading (``sum(range(10**8))`` in seconds, just
before it: ~1.2 s on an idle hour of the 2-core VM, more when it is busy). Targets: every
stroke's BC coverage >= 0.97, the signature's median learning time <= 40 s, no travel ink.
``--smoke``: two strokes of the signature (the dot and the cross), two takes, 2-iteration runs
(``_smoke.TINY_RUN``), one repeat.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import _smoke
import numpy as np


def machine_reading() -> float:
    """Seconds of ``sum(range(10**8))`` here and now: how busy the machine is."""
    t0 = time.perf_counter()
    sum(range(10**8))
    return round(time.perf_counter() - t0, 2)


def person_take(demos: list[np.ndarray], rng: np.random.Generator) -> list[list]:
    """One take as the page sends it: ``demos[k]`` (units, one demonstration of stroke k) in a
    random order, each ``[[x, y, t, pressure], ...]`` at a pen speed that drifts (50-250 units/s
    around the take's pace), 0.2-0.8 s of pen lift between strokes."""
    pace = rng.uniform(90.0, 160.0)
    t, out = 0.0, []
    for k in rng.permutation(len(demos)):
        p = demos[k]
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        s = np.r_[0.0, np.cumsum(seg)]
        wave = 1.0 + 0.5 * np.sin(2 * np.pi * s / rng.uniform(60, 200) + rng.uniform(0, 2 * np.pi))
        speed = np.clip(pace * wave[1:], 50.0, 250.0)
        times = t + np.r_[0.0, np.cumsum(seg / speed)]
        pressure = np.clip(0.5 + 0.1 * rng.standard_normal(len(p)), 0.05, 1.0)
        out.append(np.column_stack([p, times, pressure]).tolist())
        t = times[-1] + rng.uniform(0.2, 0.8)
    return out


def _post(url: str, path: str, obj) -> dict:
    req = urllib.request.Request(
        url.rstrip("/") + path, json.dumps(obj).encode(), {"Content-Type": "application/json"}, method="POST"
    )
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


def record(folder: Path, strokes, n_takes: int, seed: int) -> dict:
    """``n_takes`` takes of ``strokes`` recorded into ``folder`` through the recording server."""
    from kgrl.record.drawing import DrawingSession
    from kgrl.record.server import RecordServer
    from kgrl.task.demos import DemoConfig, generate_demos
    from kgrl.task.stroke import StandardTrajectory

    rng = np.random.default_rng(seed)
    per_stroke = [
        generate_demos(
            StandardTrajectory(s.points, closed=s.closed, name=s.name),
            DemoConfig(profile="online", n_demos=n_takes, seed=seed + k),
        )
        for k, s in enumerate(strokes)
    ]
    session = DrawingSession(folder, strokes, "signature", n=n_takes)
    kept = []
    with RecordServer(session) as url:
        for i in range(n_takes):
            answer = _post(url, "/api/take", {"strokes": person_take([d[i] for d in per_stroke], rng), "device": "pen"})
            if not answer.get("result", {}).get("kept"):
                raise SystemExit(f"take {i}: the page did not keep it: {answer}")
            kept.append(answer["result"]["take"])
    return {"takes": kept, "strokes": [s.name for s in strokes]}


def kgrl(*args: str) -> float:
    """Wall time (s) of one ``kgrl`` command; a failure stops the benchmark."""
    t0 = time.perf_counter()
    rc = subprocess.run(
        [sys.executable, "-m", "kgrl.cli", *args, "--no-progress"], stdout=subprocess.DEVNULL
    ).returncode
    if rc != 0:
        raise SystemExit(f"kgrl {' '.join(args)}: exit {rc}")
    return time.perf_counter() - t0


def learn(name: str, source: str, out: Path, repeats: int, size: tuple) -> dict:
    """``kgrl train --drawing source`` ``repeats`` times, each into a fresh folder."""
    runs = []
    for r in range(repeats):
        reading = machine_reading()
        folder = out / f"{name}_{r}"
        s = kgrl("train", "--drawing", source, *size, "--out", str(folder))
        d = json.loads((folder / "drawing.json").read_text())
        runs.append(
            {"seconds": round(s, 1), "reading_s": reading, "bc_coverage": [x["bc_coverage"] for x in d["results"]]}
        )
    return {"median_s": statistics.median(r["seconds"] for r in runs), "runs": runs}


def draw_from(recording: Path, out: Path, size: tuple) -> dict:
    """``kgrl demo --from recording`` once: its time and what the simulated arm drew."""
    reading = machine_reading()
    s = kgrl("demo", "--from", str(recording), "--out", str(out), "--no-video", "--no-rerun", *size)
    sc = json.loads((out / "draw" / "score.json").read_text())
    rows = sorted(sc["strokes"], key=lambda x: x["folder"])
    return {
        "seconds": round(s, 1),
        "reading_s": reading,
        "ink_coverage": [x["ink_coverage"] for x in rows],
        "ink_precision": [x["ink_precision"] for x in rows],
        "ink_stray_length": [x["ink_stray_length"] for x in rows],
        "travel_ink_points": sc["travel_ink_points"],
    }


def main(argv=None) -> dict:
    from kgrl.task.drawing import read_drawing

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=None, help="timed learning runs of each (default 3; --smoke 1)")
    ap.add_argument("--takes", type=int, default=None, help="demonstrations recorded (default 5; --smoke 2)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the recorded takes")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None, help="default OUT/bench_signature.json")
    _smoke.add_smoke(ap)
    args = ap.parse_args(argv)
    _smoke.outputs(args, "bench_signature")
    _smoke.sizes(args, repeats=(3, 1), takes=(5, 2))
    out = args.out or Path(tempfile.mkdtemp(prefix="kgrl_bench_signature_"))
    out.mkdir(parents=True, exist_ok=True)
    strokes = read_drawing("signature")
    if args.smoke:
        strokes = [s for s in strokes if s.name in ("dot", "cross")]
    size = _smoke.TINY_RUN if args.smoke else ()
    res = {"recording": record(out / "recording", strokes, args.takes, args.seed)}
    res["recorded"] = learn("recorded", str(out / "recording"), out, args.repeats, size)
    if not args.smoke:
        res["shipped"] = learn("shipped", "signature", out, args.repeats, ("--demo-n-demos", "5"))
    res["demo_from"] = draw_from(out / "recording", out / "demo", size)
    for key in ("recorded", "shipped"):
        if key in res:
            r = res[key]
            print(
                f"{key:9s} learned in {r['median_s']:.1f} s (median of {len(r['runs'])}; readings "
                f"{', '.join(str(x['reading_s']) for x in r['runs'])} s), min BC coverage "
                f"{min(min(x['bc_coverage']) for x in r['runs']):.3f}"
            )
    d = res["demo_from"]
    print(
        f"demo --from: {d['seconds']:.1f} s, min ink coverage {min(d['ink_coverage']):.3f}, min precision "
        f"{min(d['ink_precision']):.3f}, max stray {max(d['ink_stray_length']):.0f} units, travel ink "
        f"{d['travel_ink_points']} points"
    )
    path = args.json or out / "bench_signature.json"
    _smoke.write(path, res)
    print(f"-> {path}")
    return res


if __name__ == "__main__":
    main()
