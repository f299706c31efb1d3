import json

import pytest

from kgrl.cli import main  # robot subcommands plug in through the entry point


@pytest.mark.slow
def test_draw_path_file(tmp_path, scene, capsys):
    f = tmp_path / "line.csv"
    f.write_text("x,y\n280,250\n300,260\n320,250\n")
    out = tmp_path / "d"
    assert main(["draw", "--path", str(f), "--out", str(out), "--no-video", "--no-progress"]) == 0
    s = json.loads((out / "score.json").read_text())
    assert s["inked_fraction"] > 0.95 and "path file" in s["source"]
    assert "ink score" in capsys.readouterr().out


@pytest.mark.slow
def test_demo_smoke(tmp_path, scene, capsys):
    out = tmp_path / "demo"
    args = [
        "demo",
        "--out",
        str(out),
        "--no-progress",
        "--no-video",
        "--rl-iterations",
        "2",
        "--rl-n-cone",
        "2",
        "--rl-n-local",
        "1",
        "--bc-epochs",
        "20",
        "--eval-n-starts",
        "20",
        "--bc-styles",
        "fourier",
        "--steps",
        "40",
    ]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "final" in summary["learning"] and "ink_score" in summary["drawing"]
    for f in ("run/metrics.json", "run/bc_fourier.pt", "draw/drawing.png", "draw/run.rrd", "draw/joint_trajectory.csv"):
        assert (out / f).exists(), f


def test_draw_needs_a_source(capsys):
    import pytest

    with pytest.raises(SystemExit):
        main(["draw", "--out", "x"])
    assert "one of the arguments" in capsys.readouterr().err


def test_an_unknown_mujoco_gl_is_one_line_naming_the_valid_backends(tmp_path):
    """MuJoCo refuses an unknown MUJOCO_GL when it is imported (a traceback from the parser's
    set-up, before any robot command ran); kgrl says it in one line, exit 2, nothing written.
    kgrl's own commands do not import MuJoCo and still run."""
    import os
    import subprocess
    import sys

    value = "bogus"
    env = dict(os.environ, MUJOCO_GL=value)
    out = tmp_path / "d"
    r = subprocess.run(
        [sys.executable, "-m", "kgrl.cli", "draw", "--knowledge", "--no-video", "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.splitlines() == [
        f"kgrl: error: MUJOCO_GL={value!r} is not a MuJoCo rendering backend: set egl (headless), "
        "osmesa (software) or glfw (a display), or unset it (kgrl uses egl)"
    ]
    assert not out.exists()
    r = subprocess.run([sys.executable, "-m", "kgrl.cli", "env"], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0 and "reference score" in r.stdout, r.stderr
