"""The config's versions: every stored config.json of an older kgrl (tests/fixtures/configs/,
each written by the commit named, with that commit's defaults) becomes today's config of what
that run ran; today's round-trips; a version from the future is refused by name."""

import json
from pathlib import Path

import pytest

from kgrl.errors import ConfigError
from kgrl.experiments.run import RunConfig
from kgrl.migrations import VERSION, migrate, v0_to_v1, v1_to_v2, version_of

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "configs"


def _load(name: str) -> dict:
    return json.loads((FIXTURES / f"{name}.json").read_text())


def _cfg(name: str) -> RunConfig:
    return RunConfig.from_dict(_load(name), name)


def test_every_stored_config_is_version_0_and_loads():
    names = sorted(p.stem for p in FIXTURES.glob("v0_*.json"))
    assert len(names) >= 12
    for name in names:
        assert version_of(_load(name), name) == 0
        cfg = _cfg(name)
        assert RunConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg  # and round-trips as today's


def test_the_last_flat_layout_is_todays_defaults_but_what_changed_since():
    """c6e2570's defaults (the last flat layout) are today's but for what changed since, each
    kept as its runs ran: the drawing (the reward stop, 4 steps of overlap, no smoothing, no
    trim), a curve point every iteration, the auto rule without the circle cap. Red if a
    migration drops one of them or the tree changed another default."""
    from dataclasses import replace

    from kgrl.learn.rl_config import AutoRule
    from kgrl.task.line import LineConfig, RewardStop

    old = _cfg("v0_c6e2570")
    assert old.eval.line == LineConfig(stop="reward", reward=RewardStop(0.01), overlap=4, smooth=None, trim=False)
    assert old.eval.curve_every == 1 and old.rl.auto == AutoRule(circle_cap=False)
    today = replace(
        old,
        eval=replace(old.eval, line=LineConfig(), curve_every=RunConfig().eval.curve_every),
        rl=replace(old.rl, auto=AutoRule()),
    )
    assert today == RunConfig()


def test_each_era_runs_what_it_ran():
    """Red if an era's fill is lost or wrong (a field added since a file was written takes
    the value that run had, not today's default)."""
    s = _cfg("v0_before_state")  # 64a6efc, 2026-12-14: before the phase state
    assert (s.rl.state, s.rl.phase, s.register, s.bc.repair) == ("position", None, None, None)
    assert (s.knowledge.target, s.knowledge.basis_spacing, s.demo.offset_room) == ("stage", 0.0, 1e9)
    r = _cfg("v0_before_registration")  # cbc1e98, 2026-12-18
    assert r.register is None and r.bc.repair is None and r.knowledge.target == "stage"
    assert (r.rl.phase.gamma1, r.rl.phase.tip, r.rl.phase.rescue, r.rl.phase.skip_delay) == (0.9, None, False, False)
    assert r.rl.auto.distance == 3.0 and r.rl.gamma1 == 0.9  # as that file wrote them
    e = _cfg("v0_before_eased_offset")  # 5e542b8, 2026-12-20
    assert e.demo.offset_room == 1e9 and e.register is not None
    assert (e.bc.repair.start, e.bc.repair.keep, e.bc.repair.gap) == (False, "mean", 0.0)
    st = _cfg("v0_before_repair_start")  # 0c6fd9c
    assert (st.bc.repair.start, st.rl.phase.tip, st.knowledge.basis_spacing) == (False, None, 0.0)
    t = _cfg("v0_before_tip_rule")  # c818b7d
    assert t.rl.phase.tip is None and (t.bc.repair.start, t.bc.repair.keep) == (True, "worse")
    sk = _cfg("v0_before_skip_delay")  # 4d9bb99
    assert (sk.rl.phase.skip_delay, sk.rl.phase.rescue) == (False, False) and sk.rl.phase.tip is not None
    rs = _cfg("v0_before_rescue")  # bf8b85a: its detour_cost 1 is dropped (today's max(τ, P/ℓ))
    assert rs.rl.phase.rescue is False
    b = _cfg("v0_before_basis_spacing")  # 45c5822
    assert b.knowledge.basis_spacing == 0.0 and b.bc.repair.keep == "worse"
    k = _cfg("v0_before_repair_keep")  # d8422ae: one basis function per 15 units then
    assert (k.bc.repair.keep, k.bc.repair.gap, k.knowledge.basis_spacing) == ("worse", 0.0, 15.0)
    g = _cfg("v0_before_repair_gap")  # 66b4030
    assert (g.bc.repair.gap, g.bc.repair.keep) == (0.0, "mean")


def test_a_flat_config_with_options_becomes_its_tree():
    """c6e2570 with the phase state's options set, the refits off, no registration, two styles."""
    c = _cfg("v0_c6e2570_phase_options")
    assert c.rl.state == "phase" and c.rl.phase.radius == 12.0 and c.rl.phase.tip is None
    assert c.rl.phase.history.lag == 2 and c.rl.phase.rescue is False and c.rl.auto is None
    assert c.bc.repair is None and c.register is None and c.bc.phase.n_anchor == 8
    assert (c.bc.mlp.hidden, c.bc.mlp.epochs, c.bc.fourier.hidden) == (64, 900, 32)


def test_a_removed_rule_with_another_value_is_refused():
    d = _load("v0_before_rescue")
    d["rl"]["detour_cost"] = 0.5
    with pytest.raises(ConfigError, match="detour_cost 0.5: a rule since removed"):
        RunConfig.from_dict(d)


def test_each_step_takes_its_version_to_the_next():
    v1 = v0_to_v1(_load("v0_before_tip_rule"))
    assert v1["rl"]["tip_gamma1"] is False and v1["bc"]["repair_gap"] == 0.0  # filled, still flat
    assert v1_to_v2(v1)["rl"]["phase"]["tip"] is None and "tip_gamma1" not in v1_to_v2(v1)["rl"]
    flat = {**_load("v0_c6e2570"), "version": 1}
    assert migrate(flat) == migrate(_load("v0_c6e2570"))  # a complete flat file is version 1
    tree = RunConfig().to_dict()
    assert tree["version"] == VERSION and migrate(tree) == {k: v for k, v in tree.items() if k != "version"}


def test_a_partial_file_is_read_in_todays_layout():
    """A TOML of a few fields has no version: today's layout, its other fields defaults."""
    c = RunConfig.from_dict({"rl": {"n_cone": 5, "phase": {"radius": 10.0}}, "bc": {"epochs": 50}})
    assert c.rl.phase.radius == 10.0 and c.rl.phase.tip is not None and c.bc.repair.gap == 20.0
    with pytest.raises(ConfigError, match=r"unknown RLConfig field\(s\) \['phase_radius'\]"):
        RunConfig.from_dict({"rl": {"phase_radius": 10.0}})  # an old name in a partial file
    named = RunConfig.from_dict({"method": "guided", "rl": {"n_cone": 5, "phase": {"radius": 10.0}}})
    assert named.rl.phase.radius == 10.0  # a method and one section: still today's layout, not an old whole file


def test_a_partial_version_1_file_gets_todays_rules_where_it_says_nothing():
    """A hand-written version-1 file of a few flat fields: the rules it does not mention (the
    tip rule, the refits, the registration) are today's defaults, on."""
    c = RunConfig.from_dict(
        {
            "version": 1,
            "method": "guided",
            "rl": {"n_cone": 5, "state": "phase"},
            "bc": {"epochs": 50},
            "register": {"shift": 30.0},
        }
    )
    assert c.rl.n_cone == 5 and c.rl.phase is not None and c.rl.phase.tip is not None
    assert c.bc.epochs == 50 and c.bc.repair is not None and c.bc.repair.rounds == 2
    assert c.register is not None and c.register.shift == 30.0


def test_a_version_from_the_future_or_not_a_version_is_refused():
    d = RunConfig().to_dict()
    with pytest.raises(ConfigError, match=f"config.json: config version {VERSION + 1} is newer than this kgrl reads"):
        RunConfig.from_dict({**d, "version": VERSION + 1})
    for bad in (-1, "2", 2.0, True):
        with pytest.raises(ConfigError, match="version must be a whole number"):
            RunConfig.from_dict({**d, "version": bad})


def test_an_old_networks_config_loads():
    """A bc_*.pt.json of the flat layout (no version) rebuilds the same network."""
    from kgrl.config import dataclass_from_dict
    from kgrl.learn.bc import network_config
    from kgrl.learn.bc_config import BCConfig

    old = {"style": "fourier", "hidden": 128, "fourier_hidden": 16, "phase_hidden": 64, "n_phase": 8, "n_anchor": 12,
           "n_freq": 6, "n_centres": 24, "optimizer": "lbfgs", "epochs": 300, "mlp_epochs": 1500, "lr": 0.01,
           "weight_decay": 0.0, "augment": 4, "jitter": 4.0, "threads": 0, "seed": 3, "repair_rounds": 0,
           "repair_follow": 0.97, "repair_gap": 20.0, "repair_radius": 3.0, "repair_start": True,
           "repair_keep": "mean", "repair_iterations": 300}  # fmt: skip
    cfg = dataclass_from_dict(BCConfig, network_config(dict(old), "x"))
    assert (cfg.fourier.hidden, cfg.fourier.n_freq, cfg.phase.n_anchor, cfg.seed, cfg.repair) == (16, 6, 12, 3, None)
    with pytest.raises(ConfigError, match="network config version 9"):
        network_config({**old, "version": 9}, "x")
