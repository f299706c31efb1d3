"""Learning a drawing: one run per stroke in one folder, drawing.json, resume, refusals."""

import json
import os

import pytest

from kgrl.cli import main
from kgrl.errors import RunFolderError
from kgrl.experiments.drawing import stroke_seed

pytestmark = pytest.mark.slow  # a trained drawing (two strokes, ~15 s)


def test_every_stroke_is_a_run_with_its_own_standard(drawing_run):
    d = json.loads((drawing_run / "drawing.json").read_text())
    assert d["status"] == "done"
    assert [s["folder"] for s in d["strokes"]] == ["00_wave", "01_dot"]
    assert [s["closed"] for s in d["strokes"]] == [False, True]
    assert sorted(d["order"]) == [0, 1] and d["source_sha256"] and d["provenance"]
    for s, r in zip(d["strokes"], d["results"]):
        cfg = json.loads((drawing_run / s["folder"] / "config.json").read_text())
        assert cfg["standard_path"].endswith(f"standards/{s['folder']}.csv")
        assert cfg["standard_closed"] == ("yes" if s["closed"] else "no")
        k = d["strokes"].index(s)
        assert cfg["seed"] == cfg["rl"]["seed"] == cfg["demo"]["seed"] == stroke_seed(d["config"]["seed"], k)
        assert r["status"] == "done" and r["bc_coverage"] >= 0.9, r
        m = json.loads((drawing_run / s["folder"] / "metrics.json").read_text())
        assert m["bc"]["coverage"] == r["bc_coverage"]
        assert r["state"] == m["state"] == "position"  # 'auto': neither stroke comes back to itself
    said = (drawing_run.parent / "train_stdout.txt").read_text()
    assert "00_wave:" in said and "position state; BC coverage" in said
    assert len({stroke_seed(0, k) for k in range(50)}) == 50 and stroke_seed(0, 1) == stroke_seed(0, 1)


def test_resume_learns_only_the_unfinished_stroke(drawing_run, tmp_path, capsys):
    import shutil

    from kgrl.experiments.drawing import learn_drawing
    from kgrl.experiments.run import RunConfig
    from kgrl.task.drawing import read_drawing

    run = tmp_path / "run"
    shutil.copytree(drawing_run, run)
    before = json.loads((run / "01_dot" / "metrics.json").read_text())
    (run / "01_dot" / "metrics.json").unlink()  # as if interrupted before it finished
    kept = os.stat(run / "00_wave" / "metrics.json").st_mtime_ns
    d = json.loads((run / "drawing.json").read_text())
    svg = drawing_run.parent / "two.svg"
    rec = learn_drawing(
        run, read_drawing(svg), RunConfig.from_dict(d["config"]), svg, resume=True, log=lambda *a: None, progress=True
    )
    bar = capsys.readouterr().err.replace("\r", "\n").splitlines()
    assert any(line.startswith("strokes: 100%") and "1/1" in line for line in bar), bar  # the one left
    assert os.stat(run / "00_wave" / "metrics.json").st_mtime_ns == kept  # the finished one is kept
    after = json.loads((run / "01_dot" / "metrics.json").read_text())
    assert after["bc"]["coverage"] == before["bc"]["coverage"]  # resumed to the same result
    assert rec["status"] == "done"
    with pytest.raises(RunFolderError, match="already holds a drawing run"):
        learn_drawing(run, read_drawing(svg), RunConfig.from_dict(d["config"]), svg)
    with pytest.raises(RunFolderError, match=r"nothing to resume \(no drawing.json\)"):
        learn_drawing(tmp_path / "never", read_drawing(svg), RunConfig.from_dict(d["config"]), svg, resume=True)
    assert not (tmp_path / "never").exists()  # refused before anything is written


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--workers", "2"], "--workers: for the strokes of a --drawing"),
        (["--drawing-margin", "10"], "--drawing-margin: for the strokes of a --drawing"),
        (["--drawing", "flower", "--standard", "heart"], "--standard/--closed: a --drawing"),
        (["--drawing", "nope.svg"], "no such file or folder, and not a shipped drawing"),
        (["--drawing", "flower", "--address", "1.2.3.4:6379"], "--address: .* only with --backend ray"),
    ],
)
def test_drawing_options_are_refused_where_they_do_nothing(tmp_path, capsys, argv, message):
    assert main(["train", "--out", str(tmp_path / "r"), *argv]) == 2
    assert __import__("re").search(message, capsys.readouterr().err)


def test_a_drawing_run_given_where_one_stroke_is_expected_says_so(drawing_run, capsys):
    assert main(["robustness", "--policy", str(drawing_run), "--out", str(drawing_run.parent / "x")]) == 2
    assert "a drawing of several strokes, not one stroke's run" in capsys.readouterr().err
