"""Issue 9 item 3: rules that derive scale from the stroke and its demonstrations, the
pen-down point of a drawing, and the paper's flower setting kept exactly."""

import numpy as np
import pytest

from kgrl.errors import ConfigError
from kgrl.knowledge.extract import KnowledgeConfig, derived_t_thre, extract_knowledge
from kgrl.knowledge.sampling import SamplingConfig, sample_task_space
from kgrl.learn.sampled_rl import RLConfig, SampledRL
from kgrl.task import DemoConfig, Task, TaskConfig, generate_demos
from kgrl.task.evaluate import EvalConfig, choose_pen_down, drawing_start, evaluate_policy
from kgrl.task.shapes import standard
from kgrl.task.stroke import StandardTrajectory


def test_derived_t_thre_on_known_spacings():
    line = lambda step: np.stack([np.arange(400) * step, np.zeros(400)], 1)
    assert derived_t_thre(line(1.4), 20.0) == 20  # paper flower's sampling: the paper's 20
    assert derived_t_thre(line(0.5), 20.0) == 48  # ceil(1.2 * 20 / 0.5)
    assert derived_t_thre(line(0.44), 20.0) == 55
    assert derived_t_thre(line(0.5), 10.0) == 24
    assert derived_t_thre(np.zeros((10, 2)), 20.0) == 20  # a pen that never moved


def test_derived_t_thre_gives_the_tick_length_cut_stages_and_the_flower_the_papers():
    derived = KnowledgeConfig(t_thre=0)
    flower = extract_knowledge(generate_demos(StandardTrajectory.flower(), DemoConfig(seed=0)), derived)
    assert flower.config.t_thre == 20
    tick = extract_knowledge(generate_demos(standard("tick"), DemoConfig(seed=0)), derived)
    assert tick.config.t_thre > 40
    dur = tick.stages.t_end - tick.stages.t_start
    # with the paper's 20 steps, 95 % of the tick's stages were cut by time (~9 units each)
    assert np.mean(dur >= tick.config.t_thre) < 0.5
    fixed = extract_knowledge(generate_demos(standard("tick"), DemoConfig(seed=0)))  # default 20
    assert fixed.config.t_thre == 20 and fixed.stages.n > tick.stages.n


def test_sampling_band_densifies_areas_near_the_demonstrations_only():
    cfg = TaskConfig()
    demo = [np.array([[112.0, 112.0], [113.0, 113.0]])]  # two points in area (4, 4)
    paper, dens = sample_task_space(cfg, demo, SamplingConfig(band=0))
    n_areas = dens.size
    assert len(paper) == n_areas - 1 + 4  # empty areas: 1 point; the demo's area: 2 × 2
    banded, _ = sample_task_space(cfg, demo, SamplingConfig(band=25))
    # areas whose centre is within 25 + 12.5 units of a demo point: (4, 4) and its 8
    # neighbours (centres <= 35.4 away), not the next ring (>= 49 away) → 9 × 9 points
    assert len(banded) == n_areas - 9 + 9 * 9
    narrow, _ = sample_task_space(cfg, demo, SamplingConfig(band=10))  # its own area only
    assert len(narrow) == n_areas - 1 + 9
    inside = np.abs(banded - 112.5).max(axis=1) < 12.5
    assert inside.sum() == 9
    with pytest.raises(ConfigError, match="band"):
        SamplingConfig(band=-1)


def _candidates(radius, spacing):
    r = np.arange(-np.floor(radius / spacing), np.floor(radius / spacing) + 1) * spacing
    g = np.stack(np.meshgrid(r, r), -1).reshape(-1, 2)
    return g[np.hypot(g[:, 0], g[:, 1]) <= radius]


def test_drawing_start_finds_where_an_open_stroke_begins():
    """Demonstrations that begin 16 units into a straight stroke: the pen goes down at the
    stroke's first point, and the drawing covers it from there."""
    xs = np.linspace(150, 450, 301)
    task = Task(TaskConfig(), StandardTrajectory(np.stack([xs, np.full_like(xs, 250.0)], 1), closed=False, name="line"))
    along = lambda p: np.tile([4.0, 0.0], (len(p), 1))
    demos_start = np.array([166.0, 253.0])
    paper_cfg = EvalConfig(n_starts=10, steps=100, start_radius=0)
    assert np.array_equal(drawing_start(task, along, demos_start, paper_cfg), demos_start)
    pen = drawing_start(task, along, demos_start, EvalConfig(n_starts=10, steps=100))
    assert np.linalg.norm(pen - demos_start) <= 25.0
    assert pen[0] <= 152 and abs(pen[1] - 250) <= 2
    cfg = EvalConfig(n_starts=10, steps=100)
    pen2, env_steps = choose_pen_down(task, along, demos_start, cfg)
    assert np.array_equal(pen2, pen) and env_steps == 100 * len(_candidates(25.0, 2.0))
    # evaluation draws from the point it is given, and searches nothing itself
    ev = evaluate_policy(task, along, demos_start, cfg, pen_down=pen)
    paper = evaluate_policy(task, along, demos_start, cfg)
    assert ev["coverage"] > 0.99 and paper["coverage"] < 0.95
    assert ev["start"] == pen.tolist() and paper["start_offset"] == 0.0
    assert ev["from_demos_start"]["coverage"] == paper["coverage"]
    with pytest.raises(ConfigError, match="pen-down candidates"):
        EvalConfig(start_radius=500, start_spacing=0.5)


def test_the_papers_flower_setting_is_unchanged():
    """The paper's configuration — sampling by density alone (band 0), no refinement, the pen
    down at the demonstrations' start, 40 basis functions, t_thre 20 (default, and the derived value here), γ1 0.9 — gives
    the same numbers as before the scale rules (recorded from the code of 2026-12-12, seed 0,
    3 iterations)."""
    task = Task()
    demos = generate_demos(task.standard, DemoConfig(seed=0))
    know = extract_knowledge(demos, KnowledgeConfig(target="stage", basis_spacing=0.0), sampling=SamplingConfig(band=0))
    assert (len(know.points), know.stages.n, know.config.t_thre) == (751, 31, 20)
    assert float(know.points.sum()) == 414650.0
    rl = SampledRL(task, know, RLConfig(iterations=3, seed=0, refinements=0, gamma1=0.9, state="position"))
    for _ in range(3):
        rl.step()
    np.testing.assert_allclose(rl.Q.sum(), 100645.91209473659, rtol=1e-9)
    np.testing.assert_allclose(np.abs(rl.a).sum(), 3753.2409734977737, rtol=1e-9)
    ev = evaluate_policy(task, rl.policy, know.start, EvalConfig(n_starts=50, start_radius=0))
    np.testing.assert_allclose(ev["mean_return"], 31001.416000000005, rtol=1e-9)
    assert ev["start_return"] == 33250.0


def test_the_paper_preset_is_the_papers_setting_in_one_place(tmp_path):
    """`kgrl train --preset paper` and the suite's paper profile give the same setting."""
    from kgrl.cli import make_parser
    from kgrl.cli.train import config_for
    from kgrl.experiments.suite import _run_config

    p = make_parser(extra=[])
    out = str(tmp_path / "r")
    cfg = config_for(p.parse_args(["train", "--preset", "paper", "--out", out]), out, False)
    assert (
        cfg.sampling.band,
        cfg.rl.refinements,
        cfg.eval.start_radius,
        cfg.rl.state,
        cfg.register,
        cfg.knowledge.target,
        cfg.knowledge.basis_spacing,
        cfg.rl.gamma1,
        cfg.bc.repair,
        cfg.bc.epochs,
    ) == (0.0, 0, 0.0, "position", None, "stage", 0.0, 0.9, None, 600)
    suite = _run_config({"method": "guided", "seed": 0, "preset": "paper", "demo_profile": "paper"})
    assert (suite.sampling, suite.rl, suite.eval, suite.register, suite.knowledge) == (
        cfg.sampling,
        cfg.rl,
        cfg.eval,
        cfg.register,
        cfg.knowledge,
    )
    assert suite.bc.epochs == 600
    default = config_for(p.parse_args(["train", "--out", out]), out, False)
    assert default.sampling.band > 0 and default.rl.refinements > 0 and default.eval.start_radius > 0
    assert default.knowledge.target == "ahead" and default.rl.gamma1 == 0.97
    assert default.bc.epochs == 300
    # a size the preset sets (600 BC iterations) is the command's where it gives one
    sized = config_for(p.parse_args(["train", "--preset", "paper", "--bc-epochs", "50", "--out", out]), out, False)
    assert sized.bc.epochs == 50 and sized.rl.gamma1 == 0.9
    # an option the preset sets is refused, not overwritten unread
    for words, opt in (
        (["--rl-state", "phase"], "--rl-state"),
        (["--k-target", "ahead"], "--k-target"),
        (["--s-band", "10"], "--s-band"),
        (["--reg"], "--reg"),
        (["--reg-shift", "20"], "--reg-shift"),
        (["--rl-gamma1", "0.95"], "--rl-gamma1"),
        (["--k-basis-spacing", "15"], "--k-basis-spacing"),
        (["--bc-repair"], "--bc-repair"),
        (["--bc-repair-rounds", "2"], "--bc-repair-rounds"),
        (["--bc-repair-gap", "10"], "--bc-repair-gap"),  # the paper's single fit reads none of the refits'
    ):
        with pytest.raises(ConfigError, match=f"^{opt} with --preset paper: the paper's setting sets "):
            config_for(p.parse_args(["train", "--preset", "paper", *words, "--out", out]), out, False)
    # an option the preset's setting leaves unread is refused by name
    with pytest.raises(ConfigError, match="^--k-ahead-max is read by the 'ahead' target only, and target is 'stage'"):
        config_for(p.parse_args(["train", "--preset", "paper", "--k-ahead-max", "20", "--out", out]), out, False)
    with pytest.raises(ConfigError, match="^--rl-phase-radius is read only with the phase state"):
        config_for(p.parse_args(["train", "--preset", "paper", "--rl-phase-radius", "20", "--out", out]), out, False)


def test_basis_count_scales_with_the_demonstrations_length():
    from kgrl.knowledge.extract import basis_count

    line = lambda length: np.stack([np.linspace(0, length, 300), np.zeros(300)], 1)[None]
    assert basis_count(line(600.0), 40, 15.0) == 40  # the flower's length: the floor
    assert basis_count(line(2000.0), 40, 15.0) == 134  # ceil(2000 / 15)
    assert basis_count(line(2000.0), 40, 50.0) == 40
    # the length of the demonstrations' mean, not of each: two copies 10 units apart
    two = np.concatenate([line(2000.0), line(2000.0) + [0.0, 10.0]])
    assert basis_count(two, 40, 15.0) == 134
    with pytest.raises(ConfigError, match="basis_spacing"):
        KnowledgeConfig(basis_spacing=-1.0)
    with pytest.raises(ConfigError, match="^basis_spacing must be 0 .* or >= 1 unit"):
        KnowledgeConfig(basis_spacing=0.01)  # a million functions for a word: refused, not built
    assert basis_count(line(600.0), 40, 1.0) == 300  # at most one function per aligned point
    demos = [line(600.0)[0] + [0.0, 250.0 + k] for k in range(3)]
    assert extract_knowledge(demos, KnowledgeConfig(basis_spacing=1.0)).config.n_basis == 300


def test_a_long_strokes_tips_are_kept_by_a_basis_per_length():
    """40 basis functions over a 2,400-unit zigzag (one per 60 units) round its vertices off
    by 6.6 units; one per 15 units comes within 3.8, and the knowledge's config records the
    count used."""
    t = np.linspace(0, 1, 1200)
    x = 60 + 480 * t
    y = 250 + 60 * (2 * np.abs((t * 10) % 2 - 1) - 1)  # 10 legs of ~240 units each
    demos = [np.stack([x, y], 1) + 0.3 * k for k in range(4)]
    vertex = np.array([[60 + 480 * k / 10, 250 + 60 * (1 if k % 2 == 0 else -1)] for k in range(1, 10)])
    worst = {}
    for spacing in (0.0, 15.0):
        know = extract_knowledge(demos, KnowledgeConfig(basis_spacing=spacing))
        mean = know.promp.mean()
        worst[spacing] = np.linalg.norm(vertex[:, None] - mean[None], axis=2).min(1).max()
        assert know.config.n_basis == know.promp.mu_w.shape[1]
    assert know.config.n_basis == int(np.ceil(np.linalg.norm(np.diff(np.mean(demos, 0), axis=0), axis=1).sum() / 15))
    assert worst[0.0] > 6.0 and worst[15.0] < 4.0, worst  # 6.6 and 3.8 units
