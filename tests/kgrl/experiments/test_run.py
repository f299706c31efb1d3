import json
import logging
from dataclasses import asdict

import numpy as np
import pytest
import torch

from kgrl.errors import RunFolderError
from kgrl.experiments.run import RunConfig
from kgrl.experiments.training import train
from kgrl.io import load_npz
from kgrl.learn.bc import BCConfig
from kgrl.learn.bc_config import MLPNet
from kgrl.learn.rl_config import PhaseConfig
from kgrl.learn.sampled_rl import RLConfig
from kgrl.task import DemoConfig
from kgrl.task.evaluate import EvalConfig
from kgrl.task.policy import MemoryPolicy
from kgrl.task.stroke import StandardTrajectory


def tiny(method="guided", iterations=4, record_at=(2, 4), **kw):
    return RunConfig(
        method=method,
        record_at=record_at,
        bc_styles=("fourier", "mlp"),
        rl=RLConfig(
            iterations=iterations,
            n_cone=3,
            n_local=2,
            max_steps=25,
            seed=1,
            refinements=3,  # before iterations 1, 2, 3
            state="position",
        ),  # the mlp style clones the position state only
        bc=BCConfig(epochs=30, mlp=MLPNet(epochs=30)),
        eval=EvalConfig(n_starts=60),
        **kw,
    )


@pytest.fixture(scope="module")
def guided_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    return out, train(out, tiny(), progress=False)


@pytest.mark.slow
def test_run_folder_contents(guided_run):
    out, m = guided_run
    for f in (
        "config.json",
        "policy.npz",
        "bc_fourier.pt",
        "bc_mlp.pt",
        "metrics.json",
        "fig7_trajectories.png",
        "fig8_bc.png",
        "fig9_reward_curve.png",
        "fig10_policy.png",
        "records/iter_002.npz",
        "records/iter_004.npz",
        "knowledge/knowledge.npz",
        "bc_paths.npz",
        "demos/demos.npz",
    ):
        assert (out / f).exists(), f
    saved = json.loads((out / "metrics.json").read_text())
    for key in ("mean_return", "coverage", "closed"):
        assert key in saved["final"] and key in saved["bc"]
    assert len(saved["history"]) == 4 and saved["wall_time_s"] > 0
    assert set(saved["records"]) == {"2", "4"}
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["seed"] == 0 and cfg["rl"]["seed"] == 1
    pol, know = load_npz(out / "policy.npz"), load_npz(out / "knowledge" / "knowledge.npz")
    n_know = len(know["points"])
    assert saved["n_refined"] > 0 and len(pol["points"]) == n_know + saved["n_refined"]
    np.testing.assert_array_equal(pol["points"][:n_know], know["points"])
    assert pol["actions"].shape == pol["points"].shape and len(pol["stage"]) == len(pol["points"])
    sd = torch.load(out / "bc_mlp.pt", weights_only=True)
    assert "net.0.weight" in sd


def test_existing_folder_needs_resume(guided_run):
    out, _ = guided_run
    with pytest.raises(RunFolderError, match="--resume"):
        train(out, tiny(), progress=False)


@pytest.mark.slow
def test_resume_continues_to_the_same_result(tmp_path, guided_run):
    _, full = guided_run
    out = tmp_path / "r"
    train(out, tiny(iterations=2, record_at=(2,)), progress=False)
    cfg = json.loads((out / "config.json").read_text())
    cfg["rl"]["iterations"] = 4  # as if the first attempt had been interrupted after 2
    cfg["record_at"] = [2, 4]
    (out / "config.json").write_text(json.dumps(cfg))
    (out / "metrics.json").unlink()
    m = train(out, tiny(), resume=True, progress=False)
    assert [h["mean_return"] for h in m["history"]] == [h["mean_return"] for h in full["history"]]
    a = load_npz(out / "policy.npz")["actions"]
    np.testing.assert_array_equal(a, load_npz(guided_run[0] / "policy.npz")["actions"])


def test_nothing_to_resume(tmp_path):
    with pytest.raises(RunFolderError, match="nothing to resume"):
        train(tmp_path / "x", tiny(), resume=True, progress=False)


@pytest.mark.slow
def test_the_bar_shows_the_last_curve_point_between_points(tmp_path, capsys):
    """The curve is taken every ``eval.curve_every`` iterations (here at the records, 2 and 4):
    the bar keeps showing the last mean return in between (iteration 1 has none yet)."""
    m = train(tmp_path / "bar", tiny(), progress=True)
    err = capsys.readouterr().err
    assert [h["mean_return"] is None for h in m["history"]] == [True, False, True, False]
    last = m["history"][-1]["mean_return"]
    assert f"mean_return={last:.0f}" in err.rsplit("guided RL", 1)[-1]


@pytest.mark.slow  # a trained run (knowledge, BC, figures: ~7 s)
def test_knowledge_only_run(tmp_path):
    """Experiment 5: the sampled policy is a_know at every sample point (eq. 6, target times
    from the run's seed) at the step bound — rebuilt here from the saved knowledge."""
    from kgrl.knowledge import Knowledge, unit

    m = train(tmp_path / "k", tiny(method="knowledge", seed=3), progress=False)
    assert m["history"] == [] and not (tmp_path / "k" / "state.npz").exists()
    know = Knowledge.load(tmp_path / "k" / "knowledge")
    expect = 4.0 * unit(know.knowledge_action(know.points, np.random.default_rng(3), know.point_stage))
    np.testing.assert_allclose(load_npz(tmp_path / "k" / "policy.npz")["actions"], expect)
    other = train(tmp_path / "k2", tiny(method="knowledge", seed=4), progress=False)
    assert other["final"]["mean_return"] != m["final"]["mean_return"]  # the seed reaches it
    assert m["bc"]["fit"]["mean_angle_error_deg"] < 45


def test_progress_csv_and_provenance(guided_run):
    import csv

    out, m = guided_run
    rows = list(csv.DictReader((out / "progress.csv").open()))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    assert [float(r["mean_return"]) if r["mean_return"] else None for r in rows] == [
        h["mean_return"] for h in m["history"]
    ]
    cfg = RunConfig.from_dict(json.loads((out / "config.json").read_text()))
    every, at = cfg.eval.curve_every, set(cfg.record_at) | {cfg.rl.iterations}
    points = [h["iteration"] for h in m["history"] if h["mean_return"] is not None]
    assert points == [i for i in (1, 2, 3, 4) if i % every == 0 or i in at]  # the curve's points, no others
    prov = json.loads((out / "provenance.json").read_text())
    assert len(prov) == 1 and prov[0]["kgrl_version"] and prov[0]["packages"]["numpy"]
    assert prov[0]["timestamp"] and isinstance(prov[0]["command"], list)
    assert m["provenance"]["packages"]["torch"] == torch.__version__
    from kgrl.provenance import git_commit

    assert prov[0]["git"] == git_commit()  # None outside a checkout


def test_state_is_one_atomic_file(guided_run):
    out, _ = guided_run
    assert not (out / "state.json").exists()
    st = load_npz(out / "state.npz")
    meta = json.loads(str(st["meta"]))
    assert meta["iteration"] == 4 and len(meta["history"]) == 4 and "rng" in meta


def test_pen_down_episodes_are_counted_and_saved(guided_run):
    out, m = guided_run
    cfg = EvalConfig(n_starts=60)
    r = (
        np.arange(-np.floor(cfg.start_radius / cfg.start_spacing), np.floor(cfg.start_radius / cfg.start_spacing) + 1)
        * cfg.start_spacing
    )
    g = np.stack(np.meshgrid(r, r), -1).reshape(-1, 2)
    n_cand = int((np.hypot(g[:, 0], g[:, 1]) <= cfg.start_radius).sum())
    steps = m["task"].get("episode_steps", 200)
    es = m["env_steps"]
    # the network's: a pen-down search per fit and its two drawings per round (kgrl.learn.repair)
    rounds = len(m["bc"]["fit"]["repair"]["rounds"])
    assert es["pen_down"] == n_cand * steps
    assert es["pen_down_bc_fourier"] == rounds * (n_cand * steps + 2 * steps)
    assert es["rl"] == sum(h["pen_steps"] for h in m["history"]) > 0
    assert es["total"] == sum(v for k, v in es.items() if k != "total")
    pol = load_npz(out / "policy.npz")
    assert str(pol["state"]) == "position" == m["state"]  # given: the run's mlp style needs it
    assert m["state_choice"] == {"given": "position", "state": "position", "gamma1": 0.97}
    assert json.loads((out / "config.json").read_text())["rl"]["state"] == "position"
    assert pol["pen_down"].tolist() == m["final"]["start"]
    assert "from_demos_start" in m["bc"] and "coverage" in m["bc"]["from_demos_start"]


def test_the_registration_is_counted_and_its_demonstrations_are_the_knowledge(guided_run):
    from kgrl.knowledge import Knowledge

    out, m = guided_run
    reg = json.loads((out / "knowledge" / "registration.json").read_text())
    assert m["registration"] == reg and reg["env_steps"] == reg["episodes"] * 200  # the flower: 200 steps
    assert m["env_steps"]["register"] == reg["env_steps"] > 0
    assert reg["return_after"] >= reg["return_before"]
    # the saved demonstrations are the given ones (6 units off the line, the paper profile);
    # the knowledge, extracted from them moved by p*, lies on the line
    from kgrl.task import StandardTrajectory

    flower = StandardTrajectory.flower()
    raw = load_npz(out / "demos" / "demos.npz")
    off = np.mean([flower.distance(d).mean() for d in raw.values()])
    know = Knowledge.load(out / "knowledge")
    assert off > 4 and flower.distance(know.promp.mean()).mean() < 0.5 * off


@pytest.mark.slow
def test_a_phase_run_draws_with_its_tracker(tmp_path, caplog):

    from robot.online.policy import load_policy, policy_path

    d = tiny(standard_path="elle").to_dict()
    cfg = RunConfig.from_dict(
        {**d, "bc_styles": ["fourier"], "rl": {**d["rl"], "state": "auto"}, "bc": {**d["bc"], "mlp": None}}
    )
    with caplog.at_level(logging.INFO, logger="kgrl"):
        m = train(tmp_path / "run", cfg, progress=False)
    said = [r.getMessage() for r in caplog.records if r.name == "kgrl.experiments.training"]
    assert m["state"] == "phase"  # 'auto': the phase state
    assert m["state_choice"]["closest_return"] < 1 and m["state_choice"]["gamma1"] == 0.9  # a loop
    assert said[0].startswith("state 'phase' (auto: the demonstrations' mean comes back within 0.")
    assert said[0].endswith("γ1 0.9: it crosses itself (below 3))")
    meta = json.loads((tmp_path / "run" / "bc_fourier.pt.json").read_text())
    assert meta["input"] == "position+phase"
    for style in ("fourier", "sampled"):
        lp = load_policy(tmp_path / "run", style)
        know, policy = lp.know, lp.policy
        assert isinstance(policy, MemoryPolicy)
        want = m["bc"]["start"] if style == "fourier" else m["final"]["start"]
        assert know.start.tolist() == want  # the saved pen-down point, not a new search
        path, metrics = policy_path(lp, full=True)
        assert np.allclose(path[0], want)
    # the BC episode and drawing the arm gets are the ones the run evaluated
    saved = load_npz(tmp_path / "run" / "bc_paths.npz")
    lp = load_policy(tmp_path / "run", "fourier")
    know, policy = lp.know, lp.policy
    np.testing.assert_allclose(policy_path(lp)[0], saved["drawn_fourier"], atol=1e-3)
    saved = saved["fourier"]
    path, _ = policy_path(lp, full=True)
    np.testing.assert_allclose(path, saved, atol=1e-3)  # float32 network: batch of 1 vs 2


def test_the_state_choice_is_recorded_beside_the_config_and_the_config_keeps_what_was_given(tmp_path):
    """A flower run with the 'auto' state: the rule picks the position state (the flower never
    comes within 24 units of itself); config.json keeps 'auto' and the phase's options as
    given, and the choice is a record of its own (state_choice.json). Red if the choice is
    written into the config, or not written."""
    from kgrl.experiments.run import Run

    run = Run(tmp_path / "r", RunConfig())
    saved = json.loads((tmp_path / "r" / "config.json").read_text())
    assert saved["version"] == 2 and saved["rl"]["state"] == "auto" and saved["rl"]["phase"] == asdict(PhaseConfig())
    choice = json.loads((tmp_path / "r" / "state_choice.json").read_text())
    assert choice["given"] == "auto" and choice["state"] == "position" == run.choice.state
    assert run.cfg == RunConfig()  # the run's config is the one given, not rewritten


def test_a_network_of_the_other_state_is_refused(tmp_path, guided_run):
    import shutil

    from robot.online.policy import load_policy

    out, _ = guided_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    cfg = json.loads((run / "config.json").read_text())
    cfg["rl"]["state"] = "phase"
    (run / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(
        RunFolderError, match="state_choice.json: made for the state 'position', but config.json gives 'phase'"
    ):
        load_policy(run, "fourier")
    (run / "state_choice.json").write_text(json.dumps({"given": "phase", "state": "phase", "gamma1": 0.9}))
    with pytest.raises(RunFolderError, match="metrics.json: state 'position', but the run chose 'phase'"):
        load_policy(run, "fourier")
    m = json.loads((run / "metrics.json").read_text())
    (run / "metrics.json").write_text(json.dumps({**m, "state": "phase"}))
    with pytest.raises(RunFolderError, match="does not fit the run's phase state"):
        load_policy(run, "fourier")
    with pytest.raises(RunFolderError, match="a policy of the position state"):
        load_policy(run, "sampled")


def test_a_new_run_writes_its_own_demonstrations_and_a_resumed_one_reads_them(tmp_path):
    from kgrl.experiments.run import Run
    from kgrl.task import generate_demos, save_demos

    out = tmp_path / "run"
    cfg = RunConfig(register=None)
    stale = [d + 1.0 for d in generate_demos(StandardTrajectory.flower(), DemoConfig(n_demos=3))]
    save_demos(stale, out / "demos")  # left over in --out, with no run beside it
    run = Run(out, cfg)
    own = generate_demos(run.task.standard, cfg.demo, cfg.task)
    on_disk = load_npz(out / "demos" / "demos.npz")
    for got in (run.demos, [on_disk[k] for k in sorted(on_disk)]):
        assert len(got) == len(own) and all(np.array_equal(a, b) for a, b in zip(got, own))
    save_demos(stale, out / "demos")  # what a resumed run learned from is what it reads
    again = Run(out, None, resume=True).demos
    assert len(again) == 3 and all(np.array_equal(a, b) for a, b in zip(again, stale))


def test_a_run_folders_knowledge_records_the_basis_count_its_config_rule_gave(tmp_path):
    from kgrl.experiments.run import check_knowledge
    from kgrl.knowledge import KnowledgeConfig, extract_knowledge
    from kgrl.task import generate_demos
    from kgrl.task.shapes import standard

    # a run folder's knowledge records the count it used; its config.json the rule
    demos = generate_demos(standard("spiral"), DemoConfig(seed=0))
    cfg = RunConfig(knowledge=KnowledgeConfig(basis_spacing=10.0))
    know = extract_knowledge(demos, cfg.knowledge)
    assert know.config.n_basis > 40
    check_knowledge(know, cfg, tmp_path)  # the folder's own: accepted
    with pytest.raises(RunFolderError, match="basis_spacing"):
        check_knowledge(know, RunConfig(knowledge=KnowledgeConfig(basis_spacing=20.0)), tmp_path)
    with pytest.raises(RunFolderError, match="n_basis"):
        check_knowledge(know, RunConfig(knowledge=KnowledgeConfig(basis_spacing=0.0)), tmp_path)
