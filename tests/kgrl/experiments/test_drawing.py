"""Learning a drawing: one run per stroke in one folder, drawing.json, resume, refusals."""

import json
import os
import re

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
    rec = learn_drawing(run, read_drawing(svg), RunConfig.from_dict(d["config"]), svg, resume=True, progress=True)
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
    assert re.search(message, capsys.readouterr().err)


def test_a_drawing_run_given_where_one_stroke_is_expected_says_so(drawing_run, capsys):
    assert main(["robustness", "--policy", str(drawing_run), "--out", str(drawing_run.parent / "x")]) == 2
    assert "a drawing of several strokes, not one stroke's run" in capsys.readouterr().err


def _copy(drawing_run, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(drawing_run, run)
    return run


def _untouched(run):
    """The drawing run's own files, to check that a refused resume wrote nothing."""
    return {p: p.read_bytes() for p in [run / "drawing.json", *sorted((run / "standards").iterdir())]}


CHANGED = {  # the same ids, another stroke (conftest's two.svg)
    "wave": ("C 30 20 50 100 90 50", "C 30 30 50 90 90 40"),
    "dot": ('r="10"', 'r="10" transform="rotate(90 50 20)"'),  # its box the same: the wave stays
}


@pytest.mark.parametrize("what", ["a finished stroke", "an interrupted stroke"])
def test_resume_refuses_a_stroke_that_changed_since_it_was_learned(drawing_run, tmp_path, capsys, what):
    """The SVG changed, its ids the same: a finished stroke (which would count as learned) or
    an interrupted one (which would resume on its old demonstrations and knowledge) is
    refused by name, and nothing is written."""
    run = _copy(drawing_run, tmp_path)
    name = "wave" if what == "a finished stroke" else "dot"
    if what == "an interrupted stroke":
        (run / "01_dot" / "metrics.json").unlink()
    svg = tmp_path / "changed.svg"
    text = (drawing_run.parent / "two.svg").read_text()
    assert CHANGED[name][0] in text
    svg.write_text(text.replace(*CHANGED[name]))
    kept = _untouched(run)
    assert main(["train", "--drawing", str(svg), "--resume", "--out", str(run), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    named = re.search(r"stroke\(s\) ([\w, ]+) not the one\(s\) their runs learned", err)
    assert len(err.splitlines()) == 1 and named, err
    # the wave's new curve moves the drawing's box, so the refit moves the dot too
    assert named[1].split(", ") == (["00_wave", "01_dot"] if name == "wave" else ["01_dot"])
    assert _untouched(run) == kept


def test_resume_refuses_other_demonstrations_or_options_than_a_stroke_learned_with(drawing_run, tmp_path, capsys):
    from kgrl.task.drawing import read_drawing

    run = _copy(drawing_run, tmp_path)
    svg = drawing_run.parent / "two.svg"
    demos = tmp_path / "demos"
    for s, folder in zip(read_drawing(svg), ("00_wave", "01_dot")):
        (demos / folder).mkdir(parents=True)
        for k in range(3):
            (demos / folder / f"demo_{k}.csv").write_text(
                "x,y\n" + "\n".join(f"{x:.3f},{y + k:.3f}" for x, y in s.points) + "\n"
            )
    kept = _untouched(run)
    resume = ["train", "--drawing", str(svg), "--resume", "--out", str(run), "--no-progress"]
    assert main([*resume, "--demos", str(demos)]) == 2
    err = capsys.readouterr().err
    assert "stroke 00_wave was learned from other demonstrations (generated ones)" in err, err
    assert main([*resume, "--rl-iterations", "7"]) == 2
    err = capsys.readouterr().err
    assert "--resume with options that differ from stroke 00_wave's run" in err
    assert "rl.iterations: run has 20, given 7" in err
    assert _untouched(run) == kept


def _env() -> dict:
    """The environment a child ``kgrl`` runs in: it imports the kgrl these tests import."""
    from pathlib import Path

    import kgrl

    root = str(Path(kgrl.__file__).resolve().parents[1])
    return {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}


def _command(args: list[str], cwd):
    """``kgrl args`` started in a subprocess of its own session: a signal sent to it reaches
    it alone, not its process group."""
    import subprocess
    import sys

    return subprocess.Popen(
        [sys.executable, "-m", "kgrl", *args],
        cwd=cwd,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _descendants(pid: int) -> list[int]:
    """Every process under ``pid`` (from /proc)."""
    from pathlib import Path

    parents = {}
    for p in Path("/proc").iterdir():
        try:
            parents[int(p.name)] = int((p / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (ValueError, OSError, IndexError):
            continue
    out, todo = [], [pid]
    while todo:
        parent = todo.pop()
        kids = [c for c, pp in parents.items() if pp == parent]
        out += kids
        todo += kids
    return out


def _alive(pid: int) -> bool:
    from pathlib import Path

    try:
        return (Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]) != "Z"
    except OSError:
        return False


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_signal_to_the_command_stops_its_strokes_and_says_how_to_resume(tmp_path, sig):
    """SIGTERM or SIGINT to the `kgrl train --drawing` process alone (not its group): it stops
    its workers at once — no stroke runs on to its end, no process is left — and prints the
    command that resumes the drawing, which then finishes it (run here)."""
    import shlex
    import signal
    import time

    (tmp_path / "two.svg").write_text(
        '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 100 80"><path id="wave" '
        'd="M 10 60 C 30 20 50 100 90 50"/><circle id="dot" cx="50" cy="20" r="10"/></svg>'
    )
    out = tmp_path / "run"
    # ~30 s a stroke on one core: both strokes are mid-RL when the signal arrives
    args = ["train", "--drawing", "two.svg", "--out", "run", "--no-progress", "--rl-iterations", "30"]
    p = _command([*args, "--bc-epochs", "400"], tmp_path)
    try:
        t0 = time.time()
        while (
            p.poll() is None
            and time.time() - t0 < 300
            and not all((out / s / "state.npz").exists() for s in ("00_wave", "01_dot"))
        ):
            time.sleep(0.05)
        assert p.poll() is None, p.communicate(timeout=60)
        under = _descendants(p.pid)
        assert len(under) >= 2, under  # its two workers (and multiprocessing's resource tracker)
        p.send_signal(getattr(signal, sig))
        _, err = p.communicate(timeout=120)
    finally:
        p.kill()
    assert p.returncode == (143 if sig == "SIGTERM" else 130), err
    assert not any((out / s / "metrics.json").exists() for s in ("00_wave", "01_dot")), "a stroke ran on to its end"
    t0 = time.time()
    while any(_alive(c) for c in under) and time.time() - t0 < 30:
        time.sleep(0.1)
    assert not [c for c in under if _alive(c)], "a worker outlived the command"
    hint = re.search(r"`(kgrl train [^`]+)`", err)
    assert "Traceback" not in err and hint and "--drawing two.svg --resume --out run" in hint[1], err
    again = _command(shlex.split(hint[1])[1:], tmp_path)
    try:
        said, err = again.communicate(timeout=900)
    finally:
        again.kill()
    assert again.returncode == 0, err
    assert "2 strokes, 2 to learn (0 finished)" in said
    d = json.loads((out / "drawing.json").read_text())
    assert d["status"] == "done" and all(r["status"] == "done" for r in d["results"])
    assert json.loads((out / "00_wave" / "config.json").read_text())["rl"]["iterations"] == 30  # its own options


def test_a_full_disk_in_a_strokes_worker_exits_1(tmp_path):
    """A stroke's run folder on a 32 KB file system (a tmpfs in a mount namespace): the worker
    runs out of space, and the command says so as a full disk — exit 1, one line — with the
    other files of the drawing run kept."""
    import shutil
    import subprocess
    import sys

    if not shutil.which("unshare") or subprocess.run(["unshare", "--mount", "--map-root-user", "true"]).returncode:
        pytest.skip("needs unshare --mount --map-root-user (user namespaces) for a small file system")
    (tmp_path / "one.svg").write_text(
        '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 100 80"><path id="wave" d="M 10 60 C 30 20 50 100 90 50"/></svg>'
    )
    (tmp_path / "run" / "00_wave").mkdir(parents=True)
    kgrl = f"{sys.executable} -m kgrl train --drawing one.svg --out run --quick --no-progress"
    r = subprocess.run(
        [
            "unshare",
            "--mount",
            "--map-root-user",
            "sh",
            "-c",
            f"mount -t tmpfs -o size=32k tmpfs run/00_wave && exec {kgrl}",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        env=_env(),
    )
    assert r.returncode == 1, r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "No space left on device, in stroke 00_wave" in line, r.stderr
    d = json.loads((tmp_path / "run" / "drawing.json").read_text())
    assert d["status"] == "failed" and d["failed"][0]["stroke"] == "00_wave"
    assert (tmp_path / "run" / "standards" / "00_wave.csv").is_file()
