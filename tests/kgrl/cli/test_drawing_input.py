"""Bad input to ``kgrl train --drawing``: one line naming the option or file, exit 2, refused
before any stroke is learned or any file written, and nothing read outside the folders named.
The real command in a subprocess where its exit code and its one line are the point; the
others through :func:`kgrl.cli.main` in-process (the same code, no interpreter start)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import kgrl
from kgrl.cli import main

ROOT = Path(kgrl.__file__).resolve().parents[1]
SVG = '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 200 200">{}</svg>'
WAVE = '<path id="wave" d="M 10 150 C 60 60 120 240 190 120"/>'
# 30 legs across the canvas: ~12,600 units, more than the automatic budget's 2,000 steps of 4
LONG = '<polyline id="long" points="' + " ".join(f"{(i % 2) * 200},{i * 200 / 30}" for i in range(31)) + '"/>'


def command(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """The ``kgrl`` command in a subprocess (its stderr, its exit code), within 120 s; it
    imports the kgrl these tests import."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run(
        [sys.executable, "-m", "kgrl", *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=120
    )


def run(argv: list[str], capsys) -> tuple[int, str]:
    """(exit code, stderr) of ``kgrl argv`` in-process; argparse's errors exit by SystemExit."""
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return code, err


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--drawing", ""], "--drawing '': name an SVG file, a folder of stroke CSVs or a shipped drawing"),
        (["--drawing", "page.svg"], r"page.svg: not an SVG file \(its root element is <html>, not <svg>\)"),
        (
            ["--drawing", "flower", "--drawing-sample-step", "1e-7"],
            "--drawing-sample-step must be >= 0.1 units, got 1e-07",
        ),
    ],
    ids=["empty", "not svg", "sample step"],
)
def test_a_bad_drawing_is_one_line_and_exit_2_from_the_command(tmp_path, argv, message):
    import re

    (tmp_path / "page.svg").write_text('<?xml version="1.0"?><html><body><svg/></body></html>')
    r = command(["train", "--out", "run", "--quick", "--no-progress", *argv], tmp_path)
    assert r.returncode == 2, r.stderr
    assert re.search(message, _one_line(r.stderr)), r.stderr
    assert not (tmp_path / "run").exists()  # nothing written


def test_an_svg_of_many_paths_is_refused_before_it_is_parsed(tmp_path, capsys):
    f = tmp_path / "many.svg"
    f.write_text(SVG.format("".join(f'<path d="M {i % 200} 0 L {i % 200} 9"/>' for i in range(20_000))))
    code, err = run(["train", "--drawing", str(f), "--out", str(tmp_path / "run"), "--quick"], capsys)
    assert code == 2 and "many.svg: more than 10,000 elements" in _one_line(err)


def _demos(folder: Path, points: np.ndarray, n: int = 3) -> Path:
    folder.mkdir(parents=True)
    for k in range(n):
        np.savetxt(folder / f"demo_{k}.csv", points + k, delimiter=",", header="x,y", comments="")
    return folder


def _stroke_points(svg: Path, k: int) -> np.ndarray:
    from kgrl.task.drawing import read_drawing

    return read_drawing(svg)[k].points


def test_a_stroke_id_never_leads_its_demonstrations_outside_demos(tmp_path, capsys):
    """``id="../outside"``: its demonstrations are looked for as ``00_outside/``, ``outside/``
    or ``00/`` inside --demos — never in the folder ``outside/`` beside it — and a folder
    inside that links outside is refused."""
    svg = tmp_path / "d.svg"
    svg.write_text(SVG.format('<path id="../outside" d="M 10 40 C 60 10 120 90 190 40"/>' + WAVE))
    demos = tmp_path / "demos"
    _demos(demos / "01_wave", _stroke_points(svg, 1))
    _demos(tmp_path / "outside", _stroke_points(svg, 0))  # beside --demos: not to be read
    argv = ["train", "--drawing", str(svg), "--demos", str(demos), "--out", str(tmp_path / "run"), "--quick"]
    code, err = run(argv, capsys)
    assert code == 2, err
    assert "no demonstrations for stroke ../outside (expected a folder 00_outside/ or outside/ in it)" in _one_line(err)
    (demos / "00_outside").symlink_to(tmp_path / "outside")
    code, err = run(argv, capsys)
    assert code == 2 and "00_outside leads outside the folder" in _one_line(err), err
    assert not (tmp_path / "run").exists()


def test_every_stroke_is_checked_before_any_is_learned(tmp_path, capsys):
    """A stroke too long for the automatic episode budget, or whose demonstrations are missing
    or unreadable, is refused before the others are learned: no run folder is made."""
    svg = tmp_path / "d.svg"
    svg.write_text(SVG.format(WAVE + LONG))
    out = tmp_path / "run"
    code, err = run(["train", "--drawing", str(svg), "--out", str(out), "--quick"], capsys)
    assert code == 2, err
    assert re_search(r"d.svg: stroke 01_long: the stroke is \d+ units long: .* set --task-episode-steps", err)
    svg.write_text(SVG.format(WAVE + '<circle id="dot" cx="100" cy="40" r="20"/>'))
    demos = tmp_path / "demos"
    _demos(demos / "00_wave", _stroke_points(svg, 0))
    argv = ["train", "--drawing", str(svg), "--demos", str(demos), "--out", str(out), "--quick"]
    code, err = run(argv, capsys)
    assert code == 2 and "no demonstrations for stroke dot" in _one_line(err), err
    (demos / "dot").mkdir()
    (demos / "dot" / "demo_0.csv").write_text("x,y\n10,10\nnot,a number\n")
    code, err = run(argv, capsys)
    assert code == 2 and re_search(r"stroke 01_dot: .*demo_0.csv, line 3: expected two numbers", err), err
    assert not out.exists()


def re_search(pattern: str, err: str):
    import re

    return re.search(pattern, _one_line(err))


def test_resuming_a_drawing_run_without_its_drawing_names_the_command(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "drawing.json").write_text(json.dumps({"source": "/somewhere/two.svg", "strokes": []}))
    code, err = run(["train", "--resume", "--out", str(out)], capsys)
    assert code == 2
    assert f"a drawing run; resume it with `kgrl train --drawing /somewhere/two.svg --resume --out {out}`" in err


def test_a_drawing_json_never_leads_a_resume_outside_its_run(tmp_path, capsys):
    svg = tmp_path / "d.svg"
    svg.write_text(SVG.format(WAVE))
    out = tmp_path / "run"
    out.mkdir()
    record = {"strokes": [{"name": "wave", "folder": "../../other_run"}], "order": [0]}
    (out / "drawing.json").write_text(json.dumps(record))
    code, err = run(["train", "--drawing", str(svg), "--resume", "--out", str(out), "--quick"], capsys)
    assert code == 2 and "stroke 0's folder '../../other_run' is not a folder of the drawing run" in _one_line(err)
