"""`kgrl record` in a real headless browser (Debian's chromium + chromedriver, selenium):
synthetic pointer strokes on the page, checked in the files they leave."""

import json
import os
import socket
import sys
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from kgrl.errors import ConfigError
from kgrl.record.server import RecordServer
from kgrl.record.session import RecordSession
from kgrl.task import load_demos
from kgrl.task.shapes import standard

pytestmark = pytest.mark.slow  # the whole module: run by CI, not by the fast tier


@pytest.fixture
def browser(chrome):
    """A headless Chromium of 1200 x 900 (the record folder's ``chrome`` fixture), closed after."""
    return chrome(1200, 900)


@pytest.fixture
def heart_session(tmp_path):
    s = RecordSession(tmp_path / "demos", standard("heart").points, "heart", n=3)
    with RecordServer(s) as url:
        yield s, url


def _draw(driver, points, kind="mouse", pressure=0.5):
    """Draw ``points`` (canvas units, y up) on the page's canvas with a pointer of ``kind``."""
    from selenium.webdriver.common.actions import interaction
    from selenium.webdriver.common.actions.action_builder import ActionBuilder
    from selenium.webdriver.common.actions.pointer_input import PointerInput
    from selenium.webdriver.common.by import By

    canvas = driver.find_element(By.ID, "canvas")
    w, h = canvas.size["width"], canvas.size["height"]
    off = lambda p: (int((p[0] / 600 - 0.5) * w), int((0.5 - p[1] / 500) * h))
    ptr = PointerInput(getattr(interaction, f"POINTER_{kind.upper()}"), kind)
    ab = ActionBuilder(driver, mouse=ptr, duration=10)
    x, y = off(points[0])
    ab.pointer_action.move_to(canvas, x, y)
    ab.pointer_action.pointer_down(pressure=pressure)
    for p in points[1:]:
        x, y = off(p)
        ab.pointer_action.move_to(canvas, x, y, pressure=pressure)
    ab.pointer_action.pointer_up()
    ab.perform()


def _wait(driver, check, timeout=10):
    from selenium.webdriver.support.ui import WebDriverWait

    WebDriverWait(driver, timeout).until(lambda d: check(d))


def _count(driver):
    from selenium.webdriver.common.by import By

    return int(driver.find_element(By.ID, "count").text)


def _heart(shift=(0.0, 0.0), every=25, reverse=False):
    p = standard("heart").points[::every] + np.asarray(shift)
    return p[::-1] if reverse else p


def test_three_strokes_are_saved_in_canvas_units_with_times_and_pressure(browser, heart_session, tmp_path):
    from selenium.webdriver.common.by import By

    s, url = heart_session
    browser.get(url)
    _wait(browser, lambda d: d.find_element(By.ID, "total").text == "3")
    _draw(browser, _heart(), "mouse")
    _wait(browser, lambda d: _count(d) == 1)
    _draw(browser, _heart((3, -2)), "pen", pressure=0.8)
    _wait(browser, lambda d: _count(d) == 2)
    _draw(browser, _heart((-2, 3)), "mouse")
    _wait(browser, lambda d: _count(d) == 3)
    shot = Path(os.environ.get("KGRL_RECORD_SCREENSHOT", tmp_path / "record_page.png"))
    _wait(
        browser,
        lambda d: d.execute_script(
            "const i = document.getElementById('preview'); return i.complete && i.naturalWidth > 0"
        ),
        60,
    )
    browser.save_screenshot(str(shot))
    assert shot.stat().st_size > 10_000
    files = sorted(s.out.glob("demo_*.csv"))
    assert [f.name for f in files] == ["demo_000.csv", "demo_001.csv", "demo_002.csv"]
    a = np.loadtxt(files[1], delimiter=",", skiprows=1)
    assert Path(files[1]).read_text().splitlines()[0].strip() == "x,y,t,pressure"
    assert (np.diff(a[:, 2]) >= 0).all() and a[0, 2] == 0 and a[-1, 2] > 0  # seconds, increasing
    assert np.allclose(a[:, 3], 0.8, atol=0.01)  # the pen's pressure
    # y up, canvas units: the drawing lies on the heart it was drawn over
    d = standard("heart").distance(a[:, :2])
    assert np.median(d) < 6 and a[:, 1].max() > 300
    meta = json.loads((s.out / "record.json").read_text())
    assert meta["standard"] == "heart" and meta["demos"]["demo_001.csv"]["device"] == "pen"
    assert meta["demos"]["demo_000.csv"]["rate_hz"] > 0 and "provenance" in meta
    assert len(load_demos(s.out)) == 3  # what `kgrl train --demos` reads
    # the knowledge preview and the command to train are shown
    assert browser.find_element(By.ID, "done").is_displayed()
    assert "kgrl train --standard heart --demos" in browser.find_element(By.ID, "train").text


def test_undo_outlier_flag_and_discard(browser, tmp_path):
    from selenium.webdriver.common.by import By

    s = RecordSession(tmp_path / "demos", standard("heart").points, "heart", n=6)
    with RecordServer(s) as url:
        browser.get(url)
        for k, shift in enumerate([(0, 0), (2, 1), (-1, 2)]):
            _draw(browser, _heart(shift))
            _wait(browser, lambda d, k=k: _count(d) == k + 1)
        browser.find_element(By.ID, "undo").click()
        _wait(browser, lambda d: _count(d) == 2)
        assert (s.out / "discarded" / "demo_002.csv").exists()  # taken back, not lost
        _draw(browser, _heart((1, 1)))
        _wait(browser, lambda d: _count(d) == 3)
        # the number taken back is never given again: the new stroke is demo_003
        assert sorted(f.name for f in s.out.glob("demo_*.csv")) == ["demo_000.csv", "demo_001.csv", "demo_003.csv"]
        star = standard("star").points[::25]  # another stroke: flagged at once
        _draw(browser, star)
        _wait(browser, lambda d: _count(d) == 4)
        _wait(browser, lambda d: d.find_elements(By.CSS_SELECTOR, "#demos li.outlier"))
        flagged = browser.find_elements(By.CSS_SELECTOR, "#demos li.outlier")
        assert len(flagged) == 1 and "demo_004.csv" in flagged[0].text
        flagged[0].find_element(By.TAG_NAME, "button").click()
        _wait(browser, lambda d: _count(d) == 3)
        assert (s.out / "discarded" / "demo_004.csv").exists() and (s.out / "discarded" / "demo_002.csv").exists()


def test_bad_strokes_reload_and_two_pages(browser, heart_session):
    from selenium.webdriver.common.by import By

    s, url = heart_session
    browser.get(url)
    _wait(browser, lambda d: d.find_element(By.ID, "total").text == "3")
    _draw(browser, _heart()[:2])  # two points: too short
    _wait(browser, lambda d: "too short" in d.find_element(By.ID, "message").text)
    assert not list(s.out.glob("demo_*.csv"))
    _draw(browser, _heart())
    _wait(browser, lambda d: _count(d) == 1)
    browser.refresh()  # reloaded mid-recording: the count comes back from the folder
    _wait(browser, lambda d: _count(d) == 1)
    browser.switch_to.new_window("tab")  # a second page at once sees and adds to the same session
    browser.get(url)
    _wait(browser, lambda d: _count(d) == 1)
    _draw(browser, _heart((1, 2)))
    _wait(browser, lambda d: _count(d) == 2)
    browser.switch_to.window(browser.window_handles[0])
    _draw(browser, _heart((2, 1)))
    _wait(browser, lambda d: _count(d) == 3)
    assert len(list(s.out.glob("demo_*.csv"))) == 3 and len(set(p.name for p in s.out.glob("demo_*.csv"))) == 3


def _listening(port: int) -> list[str]:
    out = []
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, st = line.split()[1], line.split()[3]
        ip, p = local.split(":")
        if int(p, 16) == port and st == "0A":
            out.append(socket.inet_ntoa(bytes.fromhex(ip)[::-1]))
    return out


@pytest.mark.skipif(not os.path.exists("/proc/net/tcp"), reason="needs Linux /proc/net/tcp")
def test_the_server_binds_this_machine_only_and_answers_bad_requests(tmp_path):
    s = RecordSession(tmp_path / "d", standard("heart").points, "heart", n=2)
    with RecordServer(s) as url:
        port = int(url.rstrip("/").rsplit(":", 1)[1])
        assert _listening(port) == ["127.0.0.1"]

        def post(path, body: bytes):
            req = urllib.request.Request(
                url + path.lstrip("/"), data=body, method="POST", headers={"Content-Type": "application/json"}
            )
            try:
                with urllib.request.urlopen(req, timeout=10) as r:
                    return r.status, json.loads(r.read())
            except urllib.error.HTTPError as e:
                return e.code, json.loads(e.read())

        assert post("/api/stroke", b"not json")[0] == 400
        code, r = post("/api/stroke", json.dumps({"points": [[1, 2, 0, 0.5]]}).encode())
        assert code == 400 and "too short" in r["error"]
        code, r = post("/api/stroke", json.dumps({"points": [[1, 2, 0, 0.5]] * 6}).encode())
        assert code == 400 and "not a dot" in r["error"]
        code, r = post("/api/undo", b"{}")
        assert code == 400 and "nothing to take back" in r["error"]
        try:
            urllib.request.urlopen(url + "api/preview.png", timeout=10)
            raise AssertionError("a preview of no demonstrations")
        except urllib.error.HTTPError as e:
            assert e.code == 400 and "at least 2 demonstrations" in json.loads(e.read())["error"]
    assert _listening(port) == []  # stopped, nothing left listening


def test_an_out_folder_with_demonstrations_needs_append(tmp_path):
    out = tmp_path / "d"
    out.mkdir()
    (out / "demo_000.csv").write_text("x,y,t,pressure\n1,2,0,0.5\n3,4,0.1,0.5\n")
    with pytest.raises(ConfigError, match="already holds 1 demonstration.*--append"):
        RecordSession(out, standard("heart").points, "heart")
    s = RecordSession(out, standard("heart").points, "heart", append=True)
    assert s.state()["count"] == 1  # kept, and counted


def test_new_standard_is_recorded_first(tmp_path):
    from kgrl.record.session import Stroke
    from kgrl.task import TaskConfig

    s = RecordSession(tmp_path / "d", None, "", n=2)
    assert s.state()["need_standard"]
    pts = np.column_stack(
        [
            standard("tick").points[::10],
            np.linspace(0, 1, 20)[: len(standard("tick").points[::10])],
            np.full(len(standard("tick").points[::10]), 0.5),
        ]
    )
    f = s.add(Stroke.parse({"points": pts.tolist(), "device": "touch"}, TaskConfig()))
    assert f == tmp_path / "d" / "standard" / "standard.csv" and not s.state()["need_standard"]
    assert s.state()["train"].startswith(f"kgrl train --standard {f} --demos {tmp_path / 'd'}")
    assert not list((tmp_path / "d").glob("*.csv"))  # not one of the demonstrations `--demos` reads
    again = RecordSession(tmp_path / "d", None, "", n=2, append=True)  # reopened: the same standard
    assert again.name == str(f) and np.allclose(again.standard, s.standard, atol=1e-3)


def test_record_command_prints_the_address_and_stops_on_sigterm(tmp_path, spawn):
    import signal

    p = spawn(
        [
            sys.executable,
            "-m",
            "kgrl.cli",
            "record",
            "--standard",
            "heart",
            "--out",
            str(tmp_path / "d"),
            "--no-browser",
            "--n",
            "2",
        ]
    )
    line = p.wait_for("kgrl record: the drawing page is at http://127.0.0.1:", timeout=60)
    url = line.split(" at ")[1].split(" ")[0]
    with urllib.request.urlopen(url, timeout=10) as r:
        page = r.read().decode()
    assert "<canvas" in page and "http" not in page.split("<body")[1].replace("http://", "")  # no CDN
    try:
        urllib.request.urlopen(url + "drawing.html", timeout=10)
        raise AssertionError("a single stroke's server serves the drawing page")
    except urllib.error.HTTPError as e:
        assert e.code == 404
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=30)
    assert "stopped with 0 demonstration(s)" in out and "Traceback" not in err
