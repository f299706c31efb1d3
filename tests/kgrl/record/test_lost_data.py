"""Nothing recorded is lost: numbers are never given twice, nothing is overwritten, several
sessions and processes write one folder safely, and `kgrl demos` does not write over
demonstrations."""

import json
import os
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from kgrl.cli import main
from kgrl.record.server import RecordServer
from kgrl.record.session import RecordSession, Stroke
from kgrl.record.store import FolderLock, move_aside, next_number, write_new
from kgrl.task import TaskConfig
from kgrl.task.shapes import standard

HEART = standard("heart").points


def _stroke(k: int) -> Stroke:
    p = HEART[::20] + [k % 7, k % 5]
    return Stroke.parse(
        {"points": np.column_stack([p, 0.01 * np.arange(len(p)), np.full(len(p), 0.5)]).tolist()}, TaskConfig()
    )


def test_undo_never_gives_a_number_again_and_never_overwrites_what_was_undone(tmp_path):
    s = RecordSession(tmp_path / "d", HEART, "heart")
    for k in range(3):
        s.add(_stroke(k))
    s.discard()  # undo demo_002
    assert s.add(_stroke(3)).name == "demo_003.csv"
    s.discard()  # undo demo_003: demo_002 in discarded/ is kept as it was
    gone = sorted(p.name for p in (s.out / "discarded").iterdir())
    assert gone == ["demo_002.csv", "demo_003.csv"]
    assert (s.out / "discarded" / "demo_002.csv").read_bytes() == _stroke(2).csv()
    assert (s.out / "discarded" / "demo_003.csv").read_bytes() == _stroke(3).csv()
    assert s.add(_stroke(4)).name == "demo_004.csv"  # not 002, not 003
    meta = json.loads((s.out / "record.json").read_text())
    assert sorted(meta["demos"]) == ["demo_000.csv", "demo_001.csv", "demo_004.csv"]
    assert sorted(meta["discarded"]) == ["demo_002.csv", "demo_003.csv"] and meta["next_demo"] == 5


def test_a_number_in_record_json_is_not_given_again_even_when_its_file_is_gone(tmp_path):
    s = RecordSession(tmp_path / "d", HEART, "heart")
    s.add(_stroke(0))
    s.discard()
    (s.out / "discarded" / "demo_000.csv").unlink()  # the user tidied discarded/ by hand
    assert s.add(_stroke(1)).name == "demo_001.csv"


def test_a_folder_from_before_with_a_clash_in_discarded_keeps_both(tmp_path):
    out = tmp_path / "d"
    (out / "discarded").mkdir(parents=True)
    (out / "discarded" / "demo_002.csv").write_bytes(_stroke(9).csv())  # left by the old numbering
    for k in range(3):
        (out / f"demo_{k:03d}.csv").write_bytes(_stroke(k).csv())
    s = RecordSession(out, HEART, "heart", append=True)
    s.discard("demo_002.csv")
    assert (out / "discarded" / "demo_002.csv").read_bytes() == _stroke(9).csv()
    assert (out / "discarded" / "demo_002-1.csv").read_bytes() == _stroke(2).csv()
    assert s.add(_stroke(5)).name == "demo_003.csv"


def test_store_writes_new_files_only_and_moves_without_replacing(tmp_path):
    f = write_new(tmp_path / "a.csv", b"one")
    with pytest.raises(FileExistsError):
        write_new(f, b"two")
    assert f.read_bytes() == b"one" and [p.name for p in tmp_path.iterdir()] == ["a.csv"]  # no temporary left
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "a.csv").write_bytes(b"old")
    assert move_aside(f, tmp_path / "b").name == "a-1.csv"
    assert (tmp_path / "b" / "a.csv").read_bytes() == b"old" and not f.exists()
    assert next_number([tmp_path / "b", tmp_path / "none"], "a") == 0  # 'a-1' is no 'a_N'
    (tmp_path / "b" / "take_007-2.json").write_bytes(b"{}")
    assert next_number([tmp_path / "b"], "take", 3) == 8 and next_number([tmp_path / "b"], "take", 12) == 12


def test_the_folder_lock_excludes_other_threads_and_is_reentrant(tmp_path):
    order = []
    lock = FolderLock(tmp_path)
    with lock, FolderLock(tmp_path):  # re-entrant, also through another FolderLock of the folder
        t = threading.Thread(target=lambda: (FolderLock(tmp_path).__enter__(), order.append("other")))
        t.start()
        t.join(0.3)
        order.append("me")
    t.join(5)
    assert order == ["me", "other"]


def test_the_folder_lock_excludes_another_process(tmp_path):
    """A child process holds the lock and, just before letting it go, writes a file: once this
    process has the lock, the file is there."""
    code = (
        "import sys, time; from pathlib import Path; from kgrl.record.store import FolderLock\n"
        "with FolderLock(sys.argv[1]):\n"
        "    print('held', flush=True); time.sleep(0.5); Path(sys.argv[1], 'child-done').write_text('1')\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    p = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert _first_line(p, 30).strip() == "held"
        with FolderLock(tmp_path):
            assert (tmp_path / "child-done").exists()
    finally:
        p.communicate(timeout=30)
    assert p.returncode == 0


def test_two_servers_on_one_folder_save_every_stroke_once(tmp_path, http):
    out = tmp_path / "d"
    a = RecordSession(out, HEART, "heart", n=24)
    b = RecordSession(out, HEART, "heart", n=24, append=True)
    with RecordServer(a) as ua, RecordServer(b) as ub:
        ports = [http.port_of(ua), http.port_of(ub)]
        jobs = [(ports[k % 2], k) for k in range(24)]
        with ThreadPoolExecutor(8) as pool:
            answers = list(
                pool.map(lambda j: http.post(j[0], "/api/stroke", {"points": _stroke(j[1]).points.tolist()}), jobs)
            )
    assert [s for s, _ in answers] == [200] * 24, [r for s, r in answers if s != 200][:3]
    files = sorted(p.name for p in out.glob("demo_*.csv"))
    assert files == [f"demo_{k:03d}.csv" for k in range(24)]
    meta = json.loads((out / "record.json").read_text())
    assert sorted(meta["demos"]) == files and len(meta["sessions"]) == 2


def _start(tmp_path, *extra):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    cmd = [sys.executable, "-m", "kgrl", "record", "--standard", "heart", "--n", "60", "--no-browser", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)


def _first_line(p, timeout=60.0) -> str:
    got = []
    t = threading.Thread(target=lambda: got.append(p.stdout.readline()), daemon=True)
    t.start()
    t.join(timeout)
    return got[0] if got else ""


@pytest.mark.slow  # two `kgrl record` processes, 60 strokes (~7 s): the case of issue 49
def test_two_record_processes_on_one_folder_save_every_stroke(tmp_path, http):
    out = tmp_path / "d"
    procs = [_start(tmp_path, "--out", str(out))]
    try:
        first = _first_line(procs[0])
        assert "the drawing page is at" in first, first
        procs.append(_start(tmp_path, "--out", str(out), "--append"))
        second = _first_line(procs[1])
        assert "the drawing page is at" in second, second
        ports = [http.port_of(line.split(" at ")[1].split(" ")[0]) for line in (first, second)]
        with ThreadPoolExecutor(8) as pool:
            answers = list(
                pool.map(
                    lambda k: http.post(ports[k % 2], "/api/stroke", {"points": _stroke(k).points.tolist()}), range(60)
                )
            )
        assert [s for s, _ in answers] == [200] * 60, [r for s, r in answers if s != 200][:3]
    finally:
        for p in procs:
            p.terminate()
        errs = [p.communicate(timeout=20)[1] for p in procs]
    assert not any("Traceback" in e or "Error" in e for e in errs), errs
    files = sorted(p.name for p in out.glob("demo_*.csv"))
    assert files == [f"demo_{k:03d}.csv" for k in range(60)]
    meta = json.loads((out / "record.json").read_text())
    assert sorted(meta["demos"]) == files


def test_kgrl_demos_does_not_write_over_demonstrations(tmp_path, capsys):
    rec = tmp_path / "recorded"
    s = RecordSession(rec, HEART, "heart")
    s.add(_stroke(0))
    before = {p.name: p.read_bytes() for p in rec.iterdir() if p.is_file()}
    assert main(["demos", "--out", str(rec)]) == 2
    err = capsys.readouterr().err
    assert "holds demonstrations recorded by kgrl record (record.json)" in err and len(err.strip().splitlines()) == 1
    assert main(["demos", "--out", str(rec), "--overwrite"]) == 2  # a recording: never
    assert {p.name: p.read_bytes() for p in rec.iterdir() if p.is_file()} == before
    gen = tmp_path / "generated"
    assert main(["demos", "--out", str(gen), "--demo-n-demos", "4"]) == 0
    capsys.readouterr()
    assert main(["demos", "--out", str(gen), "--demo-n-demos", "2"]) == 2
    assert (
        "already holds demonstrations (demo_000.csv" in capsys.readouterr().err
        and len(list(gen.glob("demo_*.csv"))) == 4
    )
    assert main(["demos", "--out", str(gen), "--demo-n-demos", "2", "--overwrite"]) == 0
    assert sorted(p.name for p in gen.glob("demo_*.csv")) == ["demo_000.csv", "demo_001.csv"]  # none of the 4 left
