import json

import numpy as np
import pytest

from kgrl.errors import ConfigError
from kgrl.experiments.suite import Backend, Sweep, make_jobs, run_jobs, run_suite

pytestmark = pytest.mark.slow  # the whole module: run by CI, not by the fast tier


def test_jobs_and_waves(tmp_path):
    first, second = make_jobs(tmp_path, Sweep(["guided", "ddpg_guided"], [0, 1], [""], "smoke"))
    assert [j["method"] for j in second] == ["ddpg_guided"] * 2
    assert sorted(j["method"] for j in first) == ["guided", "guided", "knowledge", "knowledge"]
    assert second[0]["knowledge_run"] == str(tmp_path / "flower" / "knowledge_s0")
    with pytest.raises(ConfigError, match="unknown method"):
        make_jobs(tmp_path, Sweep(["sac"], [0], [""], "smoke"))


def test_suite_reports_failures_and_keeps_the_rest(tmp_path, capsys):
    bad = tmp_path / "bad.csv"  # a valid stroke whose run fails: too long for the step budget
    ys = np.where(np.arange(40) % 2 == 0, 50.0, 450.0)
    bad.write_text("x,y\n" + "\n".join(f"{50 + 12.5 * i},{y}" for i, y in enumerate(ys)) + "\n")
    sweep = Sweep(methods=["knowledge", "cmaes"], seeds=[0], shapes=("", str(bad)), preset="smoke")
    res = run_suite(tmp_path / "out", sweep, Backend(workers=1), progress=True)
    status = {(r["shape"], r["method"]): r["status"] for r in res["runs"]}
    bar = capsys.readouterr().err.replace("\r", "\n").splitlines()
    assert any(line.startswith("runs: 100%") and "4/4" in line for line in bar), (
        bar
    )  # every run counted, failed ones too
    assert status[("flower", "knowledge")] == "ok" and status[("flower", "cmaes")] == "ok"
    assert status[("bad", "knowledge")] == "failed"
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["failed"] and "more than the automatic budget" in m["failed"][0]["error"]
    report = (tmp_path / "out" / "report.md").read_text()
    assert "Failed runs" in report and "| 5 knowledge only |" in report


SMOKE = Sweep(methods=["guided", "ddpg_guided", "cmaes"], seeds=[0], preset="smoke")


@pytest.fixture(scope="module")
def local_results(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    return run_suite(out, SMOKE, Backend(workers=2))


def _finals(res):
    return {(r["method"], r["seed"]): r["final"] for r in res["runs"]}


def test_process_pool_equals_in_process(tmp_path, local_results):
    serial = run_suite(tmp_path, SMOKE, Backend(workers=1))
    assert all(r["status"] == "ok" for r in local_results["runs"])
    assert _finals(serial) == _finals(local_results)
    report = (tmp_path / "report.md").read_text()
    assert "The paper's claims" in report and "3 guided DDPG" in report


def test_ray_backend_gives_identical_results(tmp_path, local_results):
    ray = pytest.importorskip("ray")
    try:
        res = run_suite(tmp_path, SMOKE, Backend("ray", workers=2))
    finally:
        ray.shutdown()
    assert _finals(res) == _finals(local_results)


def test_unknown_backend(tmp_path):
    with pytest.raises(ConfigError, match="backend must be"):
        run_jobs([{"x": 1}], backend="dask")


def test_shape_sweep_over_names_and_profiles(tmp_path):
    """--shapes all expands to the suite; profiles multiply the shapes; the report gets a
    cross-shape table with the BC drawing's numbers."""
    from kgrl.task.shapes import SHAPES

    first, _ = make_jobs(tmp_path, Sweep(["guided"], [0], ["all"], "smoke", ("paper", "offline")))
    assert len(first) == 2 * len(SHAPES)
    assert {j["shape"] for j in first} >= {"heart", "heart-offline", "tick-offline"}
    with pytest.raises(ConfigError, match="unknown demonstration profile"):
        make_jobs(tmp_path, Sweep(["guided"], [0], ["heart"], "smoke", ("sloppy",)))
    sweep = Sweep(["guided", "knowledge"], [0], ("heart", "s_curve"), "smoke", ("online",))
    res = run_suite(tmp_path / "s", sweep, Backend(workers=1))
    assert set(res["summary"]) == {"heart-online", "s_curve-online"}
    frac = res["summary"]["heart-online"]["guided"]["bc_return_fraction"]["mean"]
    assert 0 < frac < 1.2
    report = (tmp_path / "s" / "report.md").read_text()
    assert "## All shapes" in report and "| s_curve-online |" in report
    assert "![guided BC drawings](drawings.png)" in report
    assert (tmp_path / "s" / "drawings.png").stat().st_size > 10_000
    # the sheet draws what each run saved: its BC drawing from the pen-down point
    from kgrl.experiments.run import load_run_task
    from kgrl.io import load_npz
    from kgrl.task.evaluate import stroke_metrics

    run_dir = tmp_path / "s" / "heart-online" / "guided_s0"
    task, _ = load_run_task(run_dir)
    drawn = load_npz(run_dir / "bc_paths.npz")["fourier"]
    bc = json.loads((run_dir / "metrics.json").read_text())["bc"]
    np.testing.assert_allclose(drawn[0], bc["start"])
    assert stroke_metrics(task, drawn)["coverage"] == bc["coverage"]


def test_the_papers_profile_runs_in_the_papers_setting():
    """Experiments 1-5 (the paper's demonstrations): density sampling, fixed sampled states,
    the drawing from the demos' start; issue 9's profiles: the package's defaults."""
    from kgrl.experiments.suite import _run_config
    from kgrl.learn.sampled_rl import RLConfig

    paper = _run_config({"method": "guided", "seed": 1, "preset": "paper"})
    assert (paper.rl.refinements, paper.sampling.band, paper.eval.start_radius) == (0, 0.0, 0.0)
    assert paper.rl.iterations == 100 and paper.rl.seed == 1
    mine = _run_config({"method": "guided", "seed": 1, "preset": "paper", "demo_profile": "offline"})
    assert mine.rl.refinements == RLConfig().refinements > 0 and mine.sampling.band > 0
    assert mine.eval.start_radius > 0


def test_a_sweeps_rl_options_reach_every_run_and_bad_ones_stop_it_before_any_runs(tmp_path):
    """bench_shapes.py --rl-*: every job (the knowledge runs experiment 3 needs as well) runs
    with them, over the paper's setting too; an unknown field, a wrong type or the sweep's
    own method/seed is an error from make_jobs, before a run starts."""
    from kgrl.experiments.suite import _run_config

    opts = {"state": "auto", "phase.skip_delay": False, "iterations": 7}
    first, second = make_jobs(
        tmp_path, Sweep(["guided", "ddpg_guided"], [0], ["heart"], "smoke", ("online", "paper"), opts)
    )
    assert len(first) == 4 and len(second) == 2
    for j in first:
        cfg = _run_config(j)
        if j["method"] == "guided":
            assert (cfg.rl.state, cfg.rl.phase.skip_delay, cfg.rl.iterations) == ("auto", False, 7), j["out"]
        else:  # experiment 3's knowledge run: the knowledge policy's own fields only
            assert j["method"] == "knowledge" and (cfg.rl.state, cfg.rl.phase.skip_delay) == ("auto", True)
            assert cfg.rl.iterations != 7
    plain = _run_config(make_jobs(tmp_path, Sweep(["guided"], [0], ["heart"], "smoke", ("online",)))[0][0])
    assert (plain.rl.state, plain.rl.phase, plain.rl.iterations) == ("position", None, 3)
    for bad, msg in (
        ({"phase.skip_dlay": True}, "phase.skip_dlay: no such field of PhaseConfig"),
        ({"phase.skip_delay": "yes"}, "phase.skip_delay must be true or false"),
        ({"seed": 3}, r"may not set \['seed'\]"),
    ):
        with pytest.raises(ConfigError, match=msg):
            make_jobs(tmp_path, Sweep(["guided"], [0], ["heart"], "smoke", ("online",), bad))
    # an option no method of the sweep reads is refused, not accepted and ignored
    with pytest.raises(ConfigError, match=r"\['iterations'\] are read by none of its methods \['knowledge'\]"):
        make_jobs(tmp_path, Sweep(["knowledge"], [0], ["heart"], "smoke", ("online",), {"iterations": 7}))
    with pytest.raises(ConfigError, match=r"\['phase.skip_delay'\] are read by none"):
        make_jobs(
            tmp_path, Sweep(["naive", "ddpg_naive"], [0], ["heart"], "smoke", ("online",), {"phase.skip_delay": False})
        )
    with pytest.raises(ConfigError, match=r"\['phase.skip_delay'\] are read by none of its methods \['guided'\]"):
        make_jobs(
            tmp_path, Sweep(["guided"], [0], ["heart"], "smoke", ("online",), {"phase.skip_delay": False})
        )  # position
    naive = make_jobs(
        tmp_path,
        Sweep(["naive", "guided"], [0], ["heart"], "smoke", ("online",), {"phase.skip_delay": False, "state": "auto"}),
    )[0]
    assert _run_config(naive[0]).rl.phase is None and _run_config(naive[1]).rl.phase.skip_delay is False
    assert not any(tmp_path.iterdir())  # nothing ran, nothing written


def test_bench_shapes_refuses_an_unknown_rl_option_by_name():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parents[3] / "scripts" / "bench_shapes.py"
    r = subprocess.run(
        [sys.executable, str(script), "--rl-phase-skip-delay", "--rl-iterations", "many"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "--rl-iterations: invalid integer value: 'many'" in r.stderr, r.stderr
    r = subprocess.run(
        [sys.executable, str(script), "--methods", "guided", "--shapes", "no_such_shape"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "error: --shapes no_such_shape: neither a suite shape" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
