"""`kgrl record --drawing` in a real headless browser: a 3-stroke drawing drawn on the page as
its template, then whole demonstrations through pointer events with pen lifts — in another
order, with a stray dot, with a stroke missing — and the folder read back by `kgrl train
--drawing`; the page on a phone-sized window."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from kgrl.record.drawing import DrawingSession
from kgrl.record.server import RecordServer
from kgrl.task import load_demos
from kgrl.task.drawing import read_drawing, read_stroke_folder

pytestmark = pytest.mark.slow  # a browser (and, once, a small training run)

WORD = np.column_stack([np.linspace(110, 390, 36), 280 + 40 * np.sin(np.linspace(0, 4 * np.pi, 36))])
_T = np.linspace(0, 2 * np.pi, 25)
DOT = np.column_stack([470 + 18 * np.cos(_T), 410 + 18 * np.sin(_T)])  # a closed loop above the word
LINE = np.column_stack([np.linspace(90, 480, 24), np.full(24, 160.0)])
STROKES = [WORD, DOT, LINE]
DOCS = Path(__file__).resolve().parents[3] / "docs"


def _wait(driver, check, timeout=20):
    from selenium.webdriver.support.ui import WebDriverWait

    WebDriverWait(driver, timeout).until(lambda d: check(d))


def _text(driver, id_):
    from selenium.webdriver.common.by import By

    return driver.find_element(By.ID, id_).text


def _count(driver):
    return int(_text(driver, "count") or 0)


def _pixel(driver, p):
    """The canvas's RGBA at canvas point ``p`` (units, y up)."""
    return driver.execute_script(
        "const c = document.getElementById('canvas'), [W, H] = [c.width, c.height];"
        "return Array.from(c.getContext('2d').getImageData(Math.round(arguments[0] / 600 * W),"
        " Math.round((1 - arguments[1] / 500) * H), 1, 1).data);",
        float(p[0]),
        float(p[1]),
    )


def _reddish(rgba):
    r, g, b, a = rgba
    return a > 100 and r > 150 and g < 110 and b < 110


def _shot(driver, name):
    path = Path(os.environ.get("KGRL_RECORD_DOCS", DOCS)) / name
    driver.save_screenshot(str(path))
    return path


def test_a_drawing_recorded_in_the_browser_trains(chrome, pen, tmp_path, capsys, monkeypatch):
    from selenium.webdriver.common.by import By

    from kgrl.cli import main

    monkeypatch.chdir(tmp_path)  # the folder as a user names it (the page shows the train command)
    s = DrawingSession("my_sig", None, "", n=3)
    d = chrome(1200, 900)
    with RecordServer(s) as url:
        d.get(url)
        _wait(d, lambda d: "First draw the drawing itself" in _text(d, "prompt"))
        pen(d, STROKES)  # the template: three strokes, pen lifted between them
        _wait(d, lambda d: _text(d, "progress") == "Strokes drawn: 3")
        d.find_element(By.ID, "done-take").click()
        _wait(d, lambda d: "Draw the whole drawing over the faint one (3 strokes" in _text(d, "prompt"))
        assert [t.name for t in read_stroke_folder(s.out)] == ["00_stroke1", "01_stroke2", "02_stroke3"]
        assert read_stroke_folder(s.out)[1].closed  # the loop, closed as drawn

        pen(d, [WORD + 2, DOT - 1, LINE + [0, 2]])  # take 0, in the template's order: saved at the last lift
        _wait(d, lambda d: _count(d) == 1)
        assert "take_000 kept: drawn in the order stroke1, stroke2, stroke3" in _text(d, "verdict")

        pen(d, [LINE - [0, 2], DOT + 1, WORD - 1], kind="pen", pressure=0.7)  # take 1, backwards order
        _wait(d, lambda d: _count(d) == 2)
        assert "drawn in the order stroke3, stroke2, stroke1" in _text(d, "verdict")

        stray = np.array([[300.0, 450.0], [301.0, 450.0]])
        pen(d, [stray, WORD, DOT, LINE])  # take 2: a stray dot first
        _wait(d, lambda d: d.find_elements(By.CSS_SELECTOR, "#verdict.flagged"))
        v = _text(d, "verdict")
        assert "take_002 does not fit" in v and "drawn stroke 1 is extra: a dot" in v
        assert _reddish(_pixel(d, stray[0])), _pixel(d, stray[0])  # highlighted where it was drawn
        assert _count(d) == 2 and "1 demonstration(s) did not fit" in _text(d, "rejected")
        flagged = _shot(d, "record_drawing_flagged.png")

        pen(d, [WORD, LINE])  # take 3: the loop missing; Done sends it as it is
        _wait(d, lambda d: "still to draw: stroke2" in _text(d, "progress"))
        d.find_element(By.ID, "done-take").click()
        _wait(d, lambda d: "take_003 does not fit" in _text(d, "verdict"))
        assert "'stroke2' (stroke 2 of 3) is missing" in _text(d, "verdict")
        assert _reddish(_pixel(d, DOT[6])), _pixel(d, DOT[6])  # the missing stroke highlighted
        _shot(d, "record_drawing_missing.png")

        pen(d, [DOT, WORD + [1, 1], LINE])  # take 4: fits; the third kept
        _wait(d, lambda d: _count(d) == 3)
        assert "take_004 kept" in _text(d, "verdict")
        _wait(d, lambda d: d.find_element(By.ID, "done").is_displayed())
        assert _text(d, "train") == "kgrl demo --from my_sig --out runs/my_sig"
        good = _shot(d, "record_drawing.png")
    assert flagged.stat().st_size > 10_000 and good.stat().st_size > 10_000

    # the folder: 3 kept takes split into their strokes, 2 kept aside, the order as drawn
    assert sorted(p.name for p in (s.out / "takes").iterdir()) == ["take_000.json", "take_001.json", "take_004.json"]
    assert sorted(p.name for p in (s.out / "rejected").iterdir()) == ["take_002.json", "take_003.json"]
    meta = json.loads((s.out / "record.json").read_text())
    assert meta["takes"]["take_001"]["template_of"] == [2, 1, 0] and meta["takes"]["take_001"]["device"] == "pen"
    assert meta["takes"]["take_004"]["order"] == ["stroke2", "stroke1", "stroke3"]
    assert meta["rejected"]["take_002"]["template_of"] == [-1, 0, 1, 2]
    for folder, shape in zip(["00_stroke1", "01_stroke2", "02_stroke3"], STROKES):
        files = sorted((s.out / folder).glob("demo_*.csv"))
        assert [f.name for f in files] == ["demo_000.csv", "demo_001.csv", "demo_004.csv"]
        for f in files:
            a = np.loadtxt(f, delimiter=",", skiprows=1)
            assert np.abs(a[:, :2].mean(0) - shape.mean(0)).max() < 6  # it is that stroke, y up
            assert a[0, 2] == 0 and (np.diff(a[:, 2]) >= 0).all()
            assert 0.05 < a[-1, 2] < 10  # seconds: ~10 ms a pointer move (not ms, not frames)
        p = np.loadtxt(files[1], delimiter=",", skiprows=1)[:, 3]
        assert np.allclose(p, 0.7, atol=0.01)  # the pen's pressure in take 1

    # read back by `kgrl train --drawing DIR` (DIR is its own --demos) in a small config
    run = tmp_path / "run"
    small = ["--rl-iterations", "2", "--bc-epochs", "5", "--no-bc-repair", "--workers", "1"]
    assert main(["train", "--drawing", str(s.out), "--out", str(run), "--no-progress", *small]) == 0
    said = capsys.readouterr().out
    assert "drawing run in" in said and "3 strokes" in said
    drawing = json.loads((run / "drawing.json").read_text())
    assert [x["folder"] for x in drawing["strokes"]] == ["00_00_stroke1", "01_01_stroke2", "02_02_stroke3"]
    for x, folder in zip(drawing["strokes"], ["00_stroke1", "01_stroke2", "02_stroke3"]):
        cfg = json.loads((run / x["folder"] / "config.json").read_text())
        assert cfg["demos_path"] == str((s.out / folder).resolve())  # the recorded demonstrations
        assert len(load_demos(cfg["demos_path"])) == 3 and (run / x["folder"] / "metrics.json").is_file()


def test_the_page_on_a_phone_sized_window(chrome, pen, tmp_path, no_disk_space):
    from selenium.webdriver.common.by import By

    folder = tmp_path / "template"
    folder.mkdir()
    for name, p in zip(("word", "loop", "line"), STROKES):
        (folder / f"{name}.csv").write_text("x,y\n" + "\n".join(f"{x},{y}" for x, y in p) + "\n")
    s = DrawingSession(tmp_path / "rec", read_drawing(folder), str(folder), n=2)
    d = chrome(500, 900)
    # a phone's screen: 400 x 800 CSS pixels, the page's viewport meta obeyed (headless Chromium
    # keeps its window at least 500 wide, so the viewport is set through the DevTools protocol)
    d.execute_cdp_cmd(
        "Emulation.setDeviceMetricsOverride", {"width": 400, "height": 800, "deviceScaleFactor": 2, "mobile": True}
    )
    with RecordServer(s) as url:
        d.get(url)
        _wait(d, lambda d: "Draw the whole drawing" in _text(d, "prompt"))
        view = d.execute_script(
            "const r = e => document.getElementById(e).getBoundingClientRect();"
            "return {w: innerWidth, h: innerHeight, scroll: document.documentElement.scrollWidth,"
            " canvas: r('canvas').toJSON(), done: r('done-take').toJSON(), clear: r('clear').toJSON(),"
            " undo: r('undo').toJSON()};"
        )
        assert view["w"] == 400 and view["h"] == 800 and view["scroll"] <= view["w"], (
            view
        )  # nothing wider than the window
        c = view["canvas"]
        assert c["left"] >= 0 and c["right"] <= view["w"] and c["width"] > 0.8 * view["w"], view
        assert abs(c["height"] / c["width"] - 500 / 600) < 0.02  # scaled, not stretched
        for b in ("done", "clear", "undo"):  # every button on the screen, under the canvas
            assert view[b]["top"] >= c["bottom"] and view[b]["bottom"] <= view["h"] and view[b]["right"] <= view["w"]
        page = d.page_source
        assert "http" not in page.split("<body")[1].replace("http://", "")  # no CDN
        no_disk_space.enable()  # the disk is full when the take is saved: said on the page, kept there
        pen(d, [LINE, WORD, DOT], kind="touch")
        _wait(d, lambda d: "the disk is full: nothing was saved" in _text(d, "message"))
        assert _text(d, "progress").startswith("Strokes drawn: 3 of 3") and _count(d) == 0
        no_disk_space.disable()
        d.find_element(By.ID, "done-take").click()  # the same strokes, sent again
        _wait(d, lambda d: _count(d) == 1)
        assert "take_000 kept: drawn in the order line, word, loop" in _text(d, "verdict")
        _shot(d, "record_drawing_phone.png")
        d.find_element(By.ID, "undo").click()
        _wait(d, lambda d: _count(d) == 0)
    meta = json.loads((s.out / "record.json").read_text())
    assert meta["discarded"]["take_000"]["device"] == "touch"
    assert sorted(p.name for p in (s.out / "discarded" / "02_word").iterdir()) == ["demo_000.csv"]


SMALL_LEARN = ("--no-video", "--no-rerun", "--quick", "--rl-iterations", "2", "--bc-epochs", "20", "--no-bc-repair")
"""`kgrl demo` options of a learn from the page in a test: a small config, no video."""


def test_the_page_learns_the_recording_and_shows_the_arms_drawing(chrome, http, tmp_path):
    """`kgrl record --learn RUN`: once the takes are in, *Learn and draw it* runs `kgrl demo
    --from` in a child; the page shows its lines, refuses new takes while it reads the folder,
    then shows the simulated arm's drawing and the deploy command."""
    from selenium.webdriver.common.by import By

    from kgrl.record.learn import Learner

    folder = tmp_path / "template"
    folder.mkdir()
    for name, p in zip(("word", "loop", "line"), STROKES):
        (folder / f"{name}.csv").write_text("x,y\n" + "\n".join(f"{x},{y}" for x, y in p) + "\n")
    s = DrawingSession(tmp_path / "rec", read_drawing(folder), str(folder), n=2)
    s.learner = Learner(s.out, tmp_path / "learned", SMALL_LEARN)
    rng = np.random.default_rng(0)
    d = chrome(1200, 900)
    with RecordServer(s) as url:
        port = http.port_of(url)

        def take(order):  # the strokes in that order, a little tremor, 3 s apart
            return [http.timed(STROKES[j] + rng.normal(0, 0.5, STROKES[j].shape), 3.0 * i) for i, j in enumerate(order)]

        assert http.post(port, "/api/take", {"strokes": take([0, 1, 2])})[0] == 200
        status, r = http.post(port, "/api/learn", {})
        assert status == 400 and "learning needs 2 demonstrations of the drawing at least; 1 recorded" in r["error"]
        assert http.post(port, "/api/take", {"strokes": take([2, 0, 1])})[0] == 200
        d.get(url)
        _wait(d, lambda d: d.find_element(By.ID, "learn").is_displayed())
        d.find_element(By.ID, "learn").click()
        _wait(d, lambda d: "Learning every stroke" in _text(d, "learn-status"))
        assert s.learner.running
        status, r = http.post(port, "/api/take", {"strokes": take([0, 1, 2])})  # the child reads the folder
        assert status == 400 and "being learned from these demonstrations" in r["error"], r
        assert http.raw(port, http.request(port, "GET", "/api/learned.png"))[0] == 404
        _wait(d, lambda d: d.find_element(By.ID, "learned").is_displayed(), timeout=240)
        assert d.execute_script("return document.getElementById('learned').naturalWidth") > 100
        assert _text(d, "learn-status") == f"Learned and drawn: {tmp_path / 'learned'}"
        assert "[2/2] drawing them with the simulated Franka Panda" in _text(d, "learn-lines")
        assert _text(d, "deploy-command") == f"kgrl deploy {tmp_path / 'learned' / 'draw'} --host ROBOT"
        _shot(d, "record_drawing_learned.png")
        assert _text(d, "learn") == "Learn it again" and s.learner.state()["next"] == str(tmp_path / "learned-2")
    score = json.loads((tmp_path / "learned" / "draw" / "score.json").read_text())
    assert score["n_strokes"] == 3 and score["travel_ink_points"] == 0
    drawing = json.loads((tmp_path / "learned" / "run" / "drawing.json").read_text())
    for x in drawing["strokes"]:  # learned from the page's two takes
        cfg = json.loads((tmp_path / "learned" / "run" / x["folder"] / "config.json").read_text())
        assert len(load_demos(cfg["demos_path"])) == 2
