"""Every benchmark in scripts/ runs: ``python scripts/X.py --smoke`` in a temporary folder exits
0 and writes its result ``X.json`` (and, for one that runs commands, its folder ``X/``) there
(scripts/_smoke.py). A script added to scripts/ is covered without editing this test; a
benchmark broken by a change elsewhere (an option renamed, a command that now asks before
moving a robot) turns it red instead of rotting unseen.

The smoke sizes are seconds each (the figures mean nothing); the whole set about 2-3 minutes
on two cores.
"""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
BENCHMARKS = sorted(p.stem for p in SCRIPTS.glob("*.py") if not p.name.startswith("_"))

PROMISES = {
    "bench_deploy": [
        "bench_deploy/deploy/deploy.json",
        "bench_deploy/deploy/deploy.png",
        "bench_deploy/run/policy.npz",
    ],
    "bench_draw": ["bench_draw/bare/score.json", "bench_draw/rerun/run.rrd", "bench_draw/video/drawing.mp4"],
    "bench_drawing": ["bench_drawing/two/draw/score.json", "bench_drawing/two/closed/score.json"],
    "bench_robustness": ["bench_robustness/robustness/robustness.json", "bench_robustness/robustness/robustness.md"],
    "bench_shapes": ["bench_shapes/report.md", "bench_shapes/metrics.json"],
    "bench_suite": ["bench_suite/report.md"],
    "bench_all": ["bench_all/deploy/deploy/deploy.json", "bench_all/demo/summary.json"],
}
"""Files a script's smoke run writes besides ``X.json``, where it says it does (beyond the check
every script gets)."""

TIMEOUT_S = 600
"""Per script: far above a smoke run on a busy machine (a hung one fails, it does not stall CI)."""


def _run(script: Path, cwd: Path) -> tuple[int, str, str]:
    """``script --smoke`` in ``cwd``, in its own process group: killed with every child it
    started (a ``kgrl`` command, franky-sim) when it overruns, and whatever it left after it."""
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    p = subprocess.Popen(
        [sys.executable, str(script), "--smoke"],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = p.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate(timeout=60)
        pytest.fail(f"{script.name} --smoke ran over {TIMEOUT_S} s; its last words:\n{out[-2000:]}\n{err[-2000:]}")
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)  # a child it left behind
        except ProcessLookupError:
            pass
    return p.returncode, out, err


def test_every_script_is_found():
    assert {"bench_all", "bench_core", "bench_deploy", "bench_draw"} <= set(BENCHMARKS)


@pytest.mark.slow
@pytest.mark.parametrize("name", BENCHMARKS)
def test_a_benchmark_runs_in_its_smoke_size(name, tmp_path):
    rc, out, err = _run(SCRIPTS / f"{name}.py", tmp_path)
    assert rc == 0 and "Traceback" not in err, f"exit {rc}\n{out[-3000:]}\n{err[-3000:]}"
    result = json.loads((tmp_path / f"{name}.json").read_text())
    assert result, f"{name}.json is empty"
    folder = tmp_path / name
    assert not folder.exists() or any(folder.iterdir()), f"{name}/ is empty"
    for f in PROMISES.get(name, []):
        assert (tmp_path / f).is_file() and (tmp_path / f).stat().st_size > 0, f
    written = {p.name for p in tmp_path.iterdir()}
    assert written <= {f"{name}.json", name}, f"written beside its outputs: {sorted(written)}"
