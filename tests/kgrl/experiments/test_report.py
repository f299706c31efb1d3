"""The report's verdicts follow from the numbers, including numbers that should contradict
the paper."""

import numpy as np
import pytest

from kgrl.experiments.claims import claims
from kgrl.experiments.report import _cmaes_text, write_report


def stat(v):
    return {"mean": v, "sd": 0.0, "n": 3}


def summary(**over):
    base = {
        "guided": {
            "mean_return": 37000,
            "bc_coverage": 0.99,
            "bc_closed": 1.0,
            "env_steps": 2e7,
            "bc_start_return": 37300,
            "bc_mean_return": 36800,
            "wall_time_s": 40,
        },
        "naive": {"mean_return": 1200, "coverage": 0.03},
        "ddpg_guided": {"mean_return": 4500, "first_mean_return": 14100, "env_steps": 5100},
        "ddpg_naive": {"mean_return": 700, "coverage": 0.09, "env_steps": 10000},
        "knowledge": {"mean_return": 14900},
        "cmaes": {"start_return": 36100, "coverage": 0.92, "closed": 0.67, "env_steps": 480000, "wall_time_s": 4},
    }
    for path, v in over.items():
        m, k = path.split("__")
        base[m][k] = v
    return {m: {k: stat(v) for k, v in d.items()} for m, d in base.items()}


def curves(naive_sd=0.4, guided_sd=0.01):
    rng = np.random.default_rng(0)
    out = []
    for m, level, sd in (("naive", 1200, naive_sd), ("guided", 37000, guided_sd)):
        for seed in range(3):
            c = level * (1 + sd * rng.standard_normal(100))
            out.append({"method": m, "shape": "flower", "status": "ok", "seed": seed, "curve": c.tolist()})
    return out


def verdicts(lines):
    return [ln.split("— **")[1].split("**")[0] for ln in lines if ln[:2] in ("1.", "2.", "3.", "4.")]


def test_paper_like_numbers_agree():
    assert verdicts(claims(summary(), curves())) == ["agree"] * 4


def test_adversarial_numbers_disagree():
    s = summary(
        guided__mean_return=10000,  # below knowledge only: not adapted
        ddpg_guided__first_mean_return=3000,  # did not start near knowledge
        ddpg_naive__mean_return=30000,
    )  # naive DDPG did fine
    v = verdicts(claims(s, curves(naive_sd=0.001)))  # a flat naive curve: not unstable
    assert v == ["disagree"] * 4


def test_each_criterion_is_shown_with_its_numbers():
    text = "\n".join(claims(summary(guided__bc_coverage=0.5), curves()))
    assert "BC coverage of the stroke from its learned pen-down point: 0.500 >= 0.900 — **no**" in text
    assert "14100 >= 11920 — yes" in text  # 0.8 x knowledge only's 14900


def test_budget_sentence_is_computed_not_fixed():
    s = summary(ddpg_naive__env_steps=60, ddpg_guided__env_steps=80)
    claim4 = [ln for ln in claims(s, curves()) if ln.startswith("4.")][0]
    assert "60 environment steps, 0.75× guided DDPG's 80" in claim4 and "twice" not in claim4


def test_missing_numbers_are_not_measured():
    s = summary()
    del s["guided"]["bc_coverage"]
    s["naive"]["mean_return"]["mean"] = None
    v = verdicts(claims(s, curves()))
    assert v[0] == "not measured" and v[1] == "not measured"


def test_open_stroke_has_no_closing_criterion():
    text = "\n".join(claims(summary(guided__bc_closed=0.0), curves(), closed=False))
    assert "closes the stroke" not in text and verdicts(text.splitlines())[0] == "agree"


def test_cmaes_paragraph_follows_the_numbers():
    a = _cmaes_text(summary())
    assert "0.97× the guided BC policy's return with 42× more environment steps" not in a
    assert "0.97× the guided BC policy's return with 42× fewer environment steps" in a
    b = _cmaes_text(summary(cmaes__start_return=74600, cmaes__env_steps=4e7))
    assert "2.00× the guided BC policy's return with 2.00× as many environment steps" in b


def test_small_presets_say_verdicts_are_not_meaningful(tmp_path):
    res = curves()
    meta = {"preset": "smoke", "seeds": [0], "backend": "local", "wall_time_s": 1.0}
    write_report(tmp_path, {"flower": summary()}, res, meta)
    assert "not meaningful at this budget" in (tmp_path / "report.md").read_text()
    write_report(tmp_path, {"flower": summary()}, res, {**meta, "preset": "paper"})
    assert "not meaningful" not in (tmp_path / "report.md").read_text()


def test_stroke_facts_and_shape_verdicts():
    from kgrl.experiments.report import shape_table, shape_verdict, stroke_facts
    from kgrl.task.canvas import TaskConfig
    from kgrl.task.shapes import standard

    eight = standard("figure_eight", TaskConfig())
    circle = standard("circle", TaskConfig())
    assert stroke_facts(eight.points, True)["crossings"] == 1
    assert stroke_facts(circle.points, True)["crossings"] == 0
    zig = stroke_facts(standard("zigzag", TaskConfig()).points, False)
    stat = lambda m, lo: {"mean": m, "sd": 0.0, "min": lo, "n": 3}
    assert zig["crossings"] == 0 and zig["sharpest_turn_deg"] > 90
    # a right-angle corner: the two legs' ±3 bands overlap within 3 / sin(45°) of the vertex
    corner = stroke_facts(np.array([[100.0, 100.0], [200.0, 100.0], [200.0, 200.0]]), False)
    assert corner["sharpest_turn_deg"] == pytest.approx(90.0)
    assert corner["tip_overlap"] == pytest.approx(3 * np.sqrt(2))
    assert stroke_facts(circle.points, True, halfwidth=1.0)["tip_overlap"] == pytest.approx(1.0, abs=1e-3)
    tip = shape_verdict({"bc_coverage": stat(0.9, 0.9), "bc_closed": stat(0.0, 0.0)}, True, {**corner, "closed": True})
    assert "turns up to 90° within 4 units: its legs' reward bands overlap within 4 units" in tip
    good = {"bc_coverage": stat(0.99, 0.98), "bc_closed": stat(1.0, 1.0)}
    assert shape_verdict(good, True, None) == "met"
    one_seed_short = {"bc_coverage": stat(0.99, 0.95), "bc_closed": stat(1.0, 1.0)}
    assert shape_verdict(one_seed_short, True, None).startswith("not met (min coverage 0.950)")
    open_ = {"bc_coverage": stat(0.99, 0.98), "bc_closed": stat(0.0, 0.0)}
    assert shape_verdict(open_, False, None) == "met"
    assert shape_verdict(open_, True, None) == "not met (closed on 0% of seeds)"
    two_of_three = {"bc_coverage": stat(0.98, 0.975), "bc_closed": stat(2 / 3, 0.0)}
    assert shape_verdict(two_of_three, True, None) == "not met (closed on 67% of seeds)"
    v = shape_verdict(
        {"bc_coverage": stat(0.46, 0.45), "bc_closed": stat(0.0, 0.0)},
        True,
        {**stroke_facts(eight.points, True), "closed": True},
    )
    assert "crosses itself 1x: a position-only policy" in v  # most of it missed: the branch
    rows = shape_table(
        {"figure_eight": {"guided": one_seed_short}},
        {"figure_eight": {"crossings": 1, "sharpest_turn_deg": 10.0, "closed": True}},
    )
    assert "not met (min coverage 0.950): crosses itself 1x |" in "\n".join(rows)  # a fact, no claim
