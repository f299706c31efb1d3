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
