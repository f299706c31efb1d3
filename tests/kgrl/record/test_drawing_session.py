"""A drawing's recording through its API, without a browser: the folder it writes (what `kgrl
train --drawing` reads), takes that fit and takes that do not, undo, and bad input."""

import json

import numpy as np
import pytest

from kgrl.cli import main
from kgrl.errors import ConfigError, DemoFileError
from kgrl.record.cache import DemoCache, unlike_others
from kgrl.record.drawing import MAX_TAKE_STROKES, DrawingSession, recording_demos
from kgrl.record.server import RecordServer
from kgrl.task import TaskConfig, load_demos
from kgrl.task.drawing import MAX_STROKES, read_drawing, read_stroke_folder

WORD = np.column_stack([np.linspace(100, 400, 120), 260 + 30 * np.sin(np.linspace(0, 6 * np.pi, 120))])
_T = np.linspace(0, 2 * np.pi, 61)
DOT = np.column_stack([450 + 14 * np.cos(_T), 380 + 14 * np.sin(_T)])  # closed: ends meet
LINE = np.column_stack([np.linspace(80, 480, 80), np.full(80, 150.0)])


@pytest.fixture
def template_dir(tmp_path):
    """A folder of three stroke CSVs: word, dot (closed), underline."""
    d = tmp_path / "template"
    d.mkdir()
    for name, p in (("a_word", WORD), ("b_dot", DOT), ("c_underline", LINE)):
        (d / f"{name}.csv").write_text("x,y\n" + "\n".join(f"{x},{y}" for x, y in p) + "\n")
    return d


@pytest.fixture
def served(tmp_path, template_dir):
    s = DrawingSession(tmp_path / "rec", read_drawing(template_dir), str(template_dir), n=3)
    with RecordServer(s, timeout=2.0) as url:
        yield s, int(url.rstrip("/").rsplit(":", 1)[1])


def _take(http, order, seed=0, extra=(), reverse=()):
    """A take drawn in ``order`` (template indices), each stroke traced with a little tremor,
    0.3 s pen lifts between; ``extra`` strokes drawn first."""
    rng = np.random.default_rng(seed)
    strokes, t = [], 0.0
    for p in [*extra, *[[WORD, DOT, LINE][j] for j in order]]:
        p = p[::-1] if any(p is [WORD, DOT, LINE][j] for j in reverse) else p
        q = p + rng.normal(0, 1.0, p.shape)
        strokes.append(http.timed(q, t0=t))
        t += 0.01 * len(q) + 0.3
    return strokes


def _files(s):
    return sorted(p.relative_to(s.out).as_posix() for p in s.out.rglob("*") if p.is_file() and p.name != ".record.lock")


def test_takes_in_any_order_are_split_into_their_strokes_demonstrations(served, http, template_dir):
    s, port = served
    for k, order in enumerate(([0, 1, 2], [2, 1, 0], [1, 2, 0])):
        strokes = _take(http, order, seed=k)
        for m in range(1, len(strokes)):  # each pen lift: the assignment so far, nothing saved
            status, r = http.post(port, "/api/take", {"strokes": strokes[:m], "device": "pen"})
            assert status == 200 and "pending" in r and "result" not in r
            assert r["pending"]["assignment"]["template_of"] == order[:m]
        status, r = http.post(port, "/api/take", {"strokes": strokes, "device": "pen"})
        assert status == 200 and r["result"]["kept"] and r["result"]["take"] == f"take_{k:03d}", r
        assert r["result"]["assignment"]["template_of"] == order and r["count"] == k + 1
    folders = ["00_a_word", "01_b_dot", "02_c_underline"]
    assert _files(s) == sorted(
        [f"{f}.csv" for f in folders]
        + [f"{f}/demo_{k:03d}.csv" for f in folders for k in range(3)]
        + [f"takes/take_{k:03d}.json" for k in range(3)]
        + ["record.json"]
    )
    # stroke 'underline' of take 1 (drawn first there) is its own demonstration, t from 0
    a = np.loadtxt(s.out / "02_c_underline" / "demo_001.csv", delimiter=",", skiprows=1)
    assert (s.out / "02_c_underline" / "demo_001.csv").read_text().startswith("x,y,t,pressure\n")
    assert a[0, 2] == 0 and np.allclose(np.diff(a[:, 2]), 0.01, atol=1e-3) and np.allclose(a[:, 3], 0.5)
    assert np.abs(a[:, 1] - 150).mean() < 2  # it is the underline's points
    take = json.loads((s.out / "takes" / "take_001.json").read_text())
    assert take["order"] == ["c_underline", "b_dot", "a_word"] and take["device"] == "pen"
    assert [st["template"] for st in take["strokes"]] == [2, 1, 0] and take["strokes"][0]["points"][0][2] == 0
    assert take["strokes"][1]["points"][0][2] > take["strokes"][0]["points"][-1][2]  # the take's own clock
    meta = json.loads((s.out / "record.json").read_text())
    assert meta["kind"] == "drawing" and meta["template"]["source"] == str(template_dir)
    assert [st["folder"] for st in meta["template"]["strokes"]] == folders
    assert [st["closed"] for st in meta["template"]["strokes"]] == [False, True, False]
    assert meta["takes"]["take_002"]["template_of"] == [1, 2, 0] and meta["takes"]["take_002"]["rate_hz"] == 100
    assert meta["provenance"]["kgrl_version"] and meta["next_take"] == 3 and meta["assign"]["max_distance"] == 40
    # what `kgrl train --drawing DIR` reads: the template, and DIR itself as the demonstrations
    assert recording_demos(s.out) == s.out
    assert [st.name for st in read_stroke_folder(s.out)] == folders
    assert all(len(load_demos(s.out / f)) == 3 for f in folders)


@pytest.mark.parametrize(
    "extra,order,done,match",
    [
        ([np.array([[300.0, 440.0], [301.0, 441.0]])], [0, 1, 2], False, "drawn stroke 1 is extra: a dot"),
        ([], [0, 2], True, "'b_dot' (stroke 2 of 3) is missing"),
        ([np.column_stack([np.linspace(40, 90, 30), np.linspace(470, 490, 30)])], [1, 2], True, "unlike every"),
    ],
)
def test_a_take_that_does_not_fit_is_kept_aside_and_said_why(served, http, extra, order, done, match):
    s, port = served
    assert http.post(port, "/api/take", {"strokes": _take(http, [0, 1, 2])})[1]["result"]["kept"]
    before = {f: (s.out / f).read_bytes() for f in _files(s) if f != "record.json"}
    status, r = http.post(port, "/api/take", {"strokes": _take(http, order, extra=extra), "done": done})
    assert status == 200 and not r["result"]["kept"] and r["result"]["take"] == "take_001"
    assert any(match in p for p in r["result"]["problems"]), r["result"]["problems"]
    assert r["count"] == 1 and r["rejected"] == 1
    rej = json.loads((s.out / "rejected" / "take_001.json").read_text())
    assert (
        not rej["kept"]
        and rej["problems"] == r["result"]["problems"]
        and len(rej["strokes"]) == len(extra) + len(order)
    )
    assert {f: (s.out / f).read_bytes() for f in before} == before  # the kept take untouched
    assert not list(s.out.glob("*/demo_001.csv"))  # nothing of it learned from
    assert http.post(port, "/api/take", {"strokes": _take(http, [2, 0, 1])})[1]["result"]["take"] == "take_002"


def test_a_stroke_drawn_backwards_is_flagged(served, http):
    s, port = served
    status, r = http.post(port, "/api/take", {"strokes": _take(http, [0, 1, 2], reverse=[0])})
    assert status == 200 and not r["result"]["kept"] and r["result"]["assignment"]["reversed"] == [True, False, False]
    assert "drawn stroke 1 ('a_word') was drawn backwards" in r["result"]["problems"][0]


def test_undo_and_discard_move_a_take_whole_and_never_give_its_number_again(served, http):
    s, port = served
    for k in range(3):
        http.post(port, "/api/take", {"strokes": _take(http, [0, 1, 2], seed=k)})
    status, r = http.post(port, "/api/undo", {})
    assert status == 200 and r["count"] == 2 and [t["take"] for t in r["takes"]] == ["take_000", "take_001"]
    status, r = http.post(port, "/api/discard", {"take": "take_000"})
    assert status == 200 and [t["take"] for t in r["takes"]] == ["take_001"]
    gone = sorted(p.relative_to(s.out / "discarded").as_posix() for p in (s.out / "discarded").rglob("*.*"))
    assert gone == sorted(
        [f"{f}/demo_{k:03d}.csv" for f in ("00_a_word", "01_b_dot", "02_c_underline") for k in (0, 2)]
        + ["takes/take_000.json", "takes/take_002.json"]
    )
    r = http.post(port, "/api/take", {"strokes": _take(http, [0, 1, 2], seed=9)})[1]
    assert r["result"]["take"] == "take_003"  # not 002 nor 000
    assert http.post(port, "/api/discard", {"take": "take_000"})[0] == 400  # already taken back
    assert http.post(port, "/api/discard", {"take": "../record"})[0] == 400
    assert recording_demos(s.out) == s.out  # every stroke folder still holds as many


@pytest.mark.parametrize(
    "body,match",
    [
        ({"strokes": []}, "a demonstration of 0 strokes"),
        ({}, "a demonstration of 0 strokes"),
        (
            {"strokes": [[[100, 100, 0, 0.5]]] * (MAX_TAKE_STROKES + 100)},
            f"of {MAX_TAKE_STROKES + 100} strokes, more than",
        ),
        ({"strokes": [[[100, "x", 0, 0.5]]]}, "stroke 1 is a list of [x, y, t, pressure] numbers"),
        ({"strokes": [[[100, float("nan"), 0, 0.5]]]}, "stroke 1 has NaN or infinite values"),
        ({"strokes": [[[1, 2, 0, 0.5], [1, 2, 0.2, 0.5]], [[3, 4, 0.1, 0.5]]]}, "time stamps overlap"),
        ({"strokes": "all of them"}, "a demonstration of 0 strokes"),
    ],
)
def test_a_bad_take_is_one_clear_line_and_nothing_saved_is_lost(served, http, body, match):
    s, port = served
    http.post(port, "/api/take", {"strokes": _take(http, [0, 1, 2])})
    before = {f: (s.out / f).read_bytes() for f in _files(s)}
    raw = json.dumps(body).encode()
    status, r, _ = http.raw(port, http.request(port, "POST", "/api/take", raw))
    assert status == 400 and match in r["error"] and "\n" not in r["error"], r
    assert {f: (s.out / f).read_bytes() for f in _files(s)} == before


def test_a_full_disk_in_the_middle_of_a_take_leaves_no_part_of_it(served, http, monkeypatch):
    import errno

    import kgrl.record.takes as takes

    s, port = served
    http.post(port, "/api/take", {"strokes": _take(http, [0, 1, 2])})
    before = {f: (s.out / f).read_bytes() for f in _files(s)}
    real, calls = takes.write_new, []

    def third_fails(path, data):
        calls.append(path)
        if len(calls) == 3:  # the take file and one stroke written, the second stroke fails
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, data)

    monkeypatch.setattr(takes, "write_new", third_fails)
    status, r = http.post(port, "/api/take", {"strokes": _take(http, [0, 1, 2], seed=3)})
    assert status == 507 and r["error"].startswith("the disk is full")
    assert {f: (s.out / f).read_bytes() for f in _files(s)} == before and recording_demos(s.out) == s.out
    monkeypatch.setattr(takes, "write_new", real)
    assert http.post(port, "/api/take", {"strokes": _take(http, [0, 1, 2], seed=3)})[1]["result"]["take"] == "take_001"


def test_a_template_drawn_on_the_page_is_checked_as_train_reads_it(tmp_path, http):
    s = DrawingSession(tmp_path / "rec", None, "", n=2)
    with RecordServer(s) as url:
        port = http.port_of(url)
        assert http.raw(port, http.request(port, "GET", "/api/state"))[1]["need_template"]
        assert http.post(port, "/api/take", {"strokes": [http.timed(WORD)]})[0] == 400  # no template yet
        tiny = np.column_stack([np.linspace(300, 320, 10), np.full(10, 100.0)])
        status, r = http.post(port, "/api/template", {"strokes": [http.timed(WORD), http.timed(tiny)]})
        assert status == 400 and "stroke 2 of the drawing is 20 units long" in r["error"], r
        assert "--drawing-min-length 60" in r["error"] and not list(s.out.glob("*.csv"))
        many = [http.timed(LINE + [0, k * 3]) for k in range(MAX_STROKES + 1)]
        status, r = http.post(port, "/api/template", {"strokes": many})
        assert status == 400 and f"a template of {MAX_STROKES + 1} strokes, more than {MAX_STROKES}" in r["error"]
        open_dot = DOT[:-3] + [0, 0]  # a hand-drawn loop that ends near its start: closed
        status, r = http.post(
            port, "/api/template", {"strokes": [http.timed(WORD), http.timed(open_dot), http.timed(LINE)]}
        )
        assert status == 200 and not r["need_template"] and [t["closed"] for t in r["template"]] == [False, True, False]
        assert http.post(port, "/api/template", {"strokes": [http.timed(WORD)]})[0] == 400  # only once
        r = http.post(port, "/api/take", {"strokes": _take(http, [1, 0, 2])})[1]
        assert r["result"]["kept"] and r["result"]["assignment"]["template_of"] == [1, 0, 2]
    strokes = read_stroke_folder(s.out)
    assert [st.name for st in strokes] == ["00_stroke1", "01_stroke2", "02_stroke3"] and strokes[1].closed
    assert json.loads((s.out / "template.json").read_text())["strokes"][0][0][2] == 0
    again = DrawingSession(s.out, None, "", n=2, append=True)  # --new-drawing --append: the same template
    assert again.template is not None and len(again.take_files()) == 1


def test_an_out_folder_that_holds_something_else_is_refused(tmp_path, template_dir):
    tpl = read_drawing(template_dir)
    single = tmp_path / "single"
    single.mkdir()
    (single / "demo_000.csv").write_text("x,y\n1,2\n3,4\n")
    with pytest.raises(ConfigError, match="holds the demonstrations of a single stroke"):
        DrawingSession(single, tpl, "t")
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.csv").write_text("x,y\n1,2\n3,4\n")
    with pytest.raises(ConfigError, match=r"already holds CSV files \(notes.csv\) that are no recording"):
        DrawingSession(other, tpl, "t")
    s = DrawingSession(tmp_path / "rec", tpl, "t")
    from kgrl.record.takes import post_take

    rng = np.random.default_rng(0)
    post_take(
        s,
        {
            "strokes": [
                np.column_stack(
                    [p + rng.normal(0, 1, p.shape), 0.01 * np.arange(len(p)) + 2 * k, np.full(len(p), 0.5)]
                ).tolist()
                for k, p in enumerate((WORD, DOT, LINE))
            ]
        },
    )
    with pytest.raises(ConfigError, match=r"already holds 1 demonstration\(s\) of a drawing; pass --append"):
        DrawingSession(s.out, tpl, "t")
    with pytest.raises(ConfigError, match="records another drawing"):
        DrawingSession(s.out, read_drawing("signature"), "signature", append=True)
    assert len(DrawingSession(s.out, tpl, "t", append=True).take_files()) == 1
    again = DrawingSession(s.out, read_drawing(s.out), str(s.out), append=True)  # --drawing DIR --out DIR
    assert again.folders == ["00_a_word", "01_b_dot", "02_c_underline"] and len(again.take_files()) == 1
    from kgrl.record.session import RecordSession

    with pytest.raises(ConfigError, match="holds a drawing's recording"):
        RecordSession(s.out, WORD, "word", append=True)


def test_an_incomplete_recording_is_refused_by_train_in_one_line(served, http, tmp_path, capsys):
    s, port = served
    for k in range(2):
        http.post(port, "/api/take", {"strokes": _take(http, [0, 1, 2], seed=k)})
    (s.out / "01_b_dot" / "demo_001.csv").unlink()
    with pytest.raises(
        DemoFileError, match=r"01_b_dot holds 1 demonstration\(s\), the others 00_a_word 2, 02_c_underline 2"
    ):
        recording_demos(s.out)
    assert main(["train", "--drawing", str(s.out), "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "01_b_dot holds 1 demonstration(s)" in err[0] and not (tmp_path / "run").exists()
    for f in (s.out / "01_b_dot").glob("*.csv"):
        f.unlink()
    with pytest.raises(DemoFileError, match=r"01_b_dot holds 0 demonstration"):
        recording_demos(s.out)
    assert recording_demos(tmp_path / "nothing") is None and recording_demos("flower") is None


def test_a_template_of_more_strokes_than_the_limit_is_one_line(tmp_path, capsys):
    paths = "".join(f'<path id="p{k}" d="M {k * 10} 0 L {k * 10} 100"/>' for k in range(MAX_STROKES + 1))
    (tmp_path / "many.svg").write_text(f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 600 100">{paths}</svg>')
    code = main(["record", "--drawing", str(tmp_path / "many.svg"), "--out", str(tmp_path / "rec"), "--no-browser"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and f"more than {MAX_STROKES} strokes" in err[0]
    assert not (tmp_path / "rec").exists()
    for argv, match in (
        (["--drawing", "flower", "--standard", "heart"], "give no --standard"),
        (["--drawing", "flower", "--new-drawing"], "give it or --drawing, not both"),
        (["--drawing", ""], "--drawing '': name an SVG file"),
        (["--drawing", "nope.svg"], "no such file or folder, and not a shipped drawing"),
        (["--new-drawing", "--assign-max-distance", "-1"], "--assign-max-distance must be > 0"),
        (["--standard", "heart", "--learn", str(tmp_path / "run")], "--learn learns a drawing from its page"),
    ):
        assert main(["record", *argv, "--out", str(tmp_path / "rec"), "--no-browser"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and match in err[0], (argv, err)


def test_the_unlike_check_agrees_with_the_knowledges_outlier_rule(tmp_path):
    from kgrl.record.session import RecordSession, Stroke
    from kgrl.task.shapes import standard

    s = RecordSession(tmp_path / "d", standard("heart").points, "heart")
    for k, name in enumerate(["heart", "heart", "star", "heart", "heart"]):
        p = standard(name).points[::20] + k
        s.add(
            Stroke.parse(
                {"points": np.column_stack([p, 0.01 * np.arange(len(p)), np.full(len(p), 0.5)]).tolist()}, TaskConfig()
            )
        )
    files, _, resampled = s._snapshot()
    mine = DemoCache(TaskConfig())
    for f in files:
        mine.get(f)
    assert mine.unlike_others(files) == unlike_others(resampled) == [2]  # the star, by both rules


@pytest.mark.slow  # a child `kgrl demo`
def test_a_learn_still_running_stops_with_the_record_command(tmp_path, template_dir, http, monkeypatch, capsys):
    """Ctrl-C to `kgrl record --learn`: the learn's child and its workers stop with it (its
    process group is gone), and the recording is kept as it was."""
    import os
    import threading
    import time

    from kgrl.record import learn

    made = []
    real = learn.Learner.start

    def start(self):  # the learner the command makes, pressed at once from "the page"
        made.append(self)
        return real(self)

    monkeypatch.setattr(learn.Learner, "start", start)
    rec = tmp_path / "rec"
    args = ["record", "--drawing", str(template_dir), "--out", str(rec), "--no-browser", "--n", "2"]
    args += ["--learn", str(tmp_path / "learned")]
    port_seen = []

    def page():  # two takes and a learn through the page's API, then Ctrl-C to the command
        while not port_seen:
            time.sleep(0.05)
        for k in range(2):
            http.post(port_seen[0], "/api/take", {"strokes": _take(http, [0, 1, 2], seed=k)})
        status, r = http.post(port_seen[0], "/api/learn", {})
        assert status == 200 and r["learn"]["running"], r
        time.sleep(3.0)  # the child is importing or learning
        os.kill(os.getpid(), 2)

    from kgrl.record import server

    class Seen(server.RecordServer):
        def __enter__(self):
            port_seen.append(self.port)
            return super().__enter__()

    monkeypatch.setattr(server, "RecordServer", Seen)
    t = threading.Thread(target=page, daemon=True)
    t.start()
    assert main(args) == 0
    t.join(10)
    (learner,) = made
    assert learner.proc.poll() is not None  # the child is gone ...
    with pytest.raises(ProcessLookupError):
        os.killpg(learner.proc.pid, 0)  # ... and every process of its group
    assert len(list((rec / "takes").glob("take_*.json"))) == 2  # the recording as it was
    assert "stopped with 2 demonstration(s) of the drawing" in capsys.readouterr().out


def test_each_learn_goes_to_a_folder_of_its_own(tmp_path):
    """RUN, then RUN-2, RUN-3, ...: never a folder that exists."""
    from kgrl.record.learn import Learner

    learner = Learner(tmp_path / "rec", tmp_path / "learned")
    assert learner.next_run() == tmp_path / "learned"
    (tmp_path / "learned").mkdir()
    (tmp_path / "learned-2").mkdir()
    assert learner.next_run() == tmp_path / "learned-3"


@pytest.mark.slow  # two child processes that import kgrl
def test_a_second_learn_shows_its_own_lines_and_a_failure_says_its_exit_code(tmp_path):
    """A learn that fails (here: an option `kgrl demo` does not know) ends with its exit
    code on the page and no picture; the next one's lines replace it."""
    import time

    from kgrl.record.learn import Learner

    learner = Learner(tmp_path / "rec", tmp_path / "learned", ("--no-such-option-1",))

    def finished():
        deadline = time.monotonic() + 60
        while learner.running and time.monotonic() < deadline:
            time.sleep(0.1)
        return learner.state()

    learner.start()
    first = finished()
    assert first["code"] == 2 and not first["picture"] and "--no-such-option-1" in "\n".join(first["lines"])
    assert first["lines"][-1] == "(kgrl demo ended with exit code 2)"
    with pytest.raises(FileNotFoundError):
        learner.picture()
    learner.extra = ("--no-such-option-2",)
    learner.start()
    second = finished()
    assert second["lines"][0].startswith("$ kgrl demo --from") and "--no-such-option-2" in second["lines"][0]
    assert not any("option-1" in line for line in second["lines"])
    learner.stop()
