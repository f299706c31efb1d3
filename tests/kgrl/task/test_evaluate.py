import numpy as np

from kgrl.task.evaluate import EvalConfig, eval_starts, evaluate_policy, stroke_metrics


def test_tracing_the_standard_closes_and_covers(task):
    path = task.standard.resample(4.0)
    m = stroke_metrics(task, path)
    assert m["coverage"] > 0.99 and m["closed"] and m["close_step"] <= len(path)
    assert m["mean_error"] < 0.5 and m["hausdorff"] < 2.5


def test_an_incomplete_or_offset_stroke(task):
    path = task.standard.resample(4.0)
    half = stroke_metrics(task, path[: len(path) // 2])
    assert 0.4 < half["coverage"] < 0.6 and not half["closed"] and half["close_step"] is None
    c = np.array([300.0, 250.0])
    off = c + (path - c) * 1.1  # ~9 units outside
    m = stroke_metrics(task, off)
    assert m["coverage"] < 0.2 and not m["closed"] and m["mean_error"] > 5


def test_eval_protocol(task):
    starts = eval_starts(task)
    assert starts.shape == (600, 2)
    np.testing.assert_array_equal(starts, eval_starts(task))
    cfg = EvalConfig(n_starts=50, steps=20)
    ev = evaluate_policy(task, lambda p: np.zeros_like(p), task.start, cfg)
    # a pen that never moves is paid its start cell once, nothing more
    s = eval_starts(task, cfg)
    cells = (s[:, 1] // 2).astype(int) * task.config.nx + (s[:, 0] // 2).astype(int)
    assert ev["mean_return"] == task.reward_map.ravel()[cells].mean()
    assert ev["coverage"] < 0.02 and not ev["closed"]


def test_last_new_step_and_the_learned_stop_end_the_arms_path_there(task):
    """A drawing that stops completing the stroke halfway: its last new step is where it
    left; the stop learned from its rewards (choose_stop) is there too, and the arm's path
    (robot.online.policy.policy_path) ends at that stop instead of inking on."""
    import types

    from kgrl.experiments.folder import LoadedPolicy
    from kgrl.task.evaluate import choose_stop
    from kgrl.task.line import LineConfig
    from robot.online.policy import policy_path

    trace = task.standard.resample(4.0)
    half = len(trace) // 2
    out = trace[half] - trace.mean(axis=0)  # outwards from the flower's middle, off the stroke
    away = trace[half] + np.outer(np.arange(1, 40), 4.0 * out / np.linalg.norm(out))
    m = stroke_metrics(task, np.vstack([trace[: half + 1], away]))
    assert not m["closed"] and half - 2 <= m["last_new_step"] <= half + 1
    assert stroke_metrics(task, trace[:30])["last_new_step"] <= 29
    assert stroke_metrics(task, np.array([[5.0, 5.0], [9.0, 5.0]]))["last_new_step"] is None
    drawn = np.vstack([trace[: half + 1], away])
    stop = choose_stop(task, drawn, closed=True)
    assert half - 4 <= stop <= half + 1  # past the stroke the steps earn (almost) nothing
    assert choose_stop(task, np.vstack([trace, trace[1:20]]), closed=True) <= len(trace)  # re-tracing earns nothing

    def replay(pos):  # the polyline above, as a policy of the one pen
        i = np.argmin(np.linalg.norm(drawn - pos[0], axis=1))
        return (drawn[min(i + 1, len(drawn) - 1)] - pos[0])[None]

    know = types.SimpleNamespace(start=drawn[0], stages=types.SimpleNamespace(cyclic=True, mean_traj=drawn))
    raw = LineConfig(smooth=None, trim=False)  # the policy's steps as they are: one point a step
    path, _ = policy_path(LoadedPolicy(task, know, replay, "replay", stop, raw))
    assert len(path) == stop + raw.overlap + 1  # the knowledge's closure: the overlap
    full, _ = policy_path(LoadedPolicy(task, know, replay, "replay", stop, raw), len(drawn) - 1)
    assert len(full) == len(drawn)
    budget, _ = policy_path(LoadedPolicy(task, know, replay, "replay", None, raw))  # no learned stop: the budget
    assert len(budget) == task.config.episode_steps + 1


def test_polyline_drawn_marks_the_points_a_drawing_reaches(task):
    from kgrl.task.scoring import polyline_coverage, polyline_drawn

    trace = task.standard.resample(4.0)
    drawn = polyline_drawn(task, trace[: len(trace) // 2])
    k = len(drawn)
    assert drawn[: k // 2 - 3].all() and not drawn[k // 2 + 3 : k - 3].any()
    assert drawn.mean() == polyline_coverage(task, trace[: len(trace) // 2])


def test_an_open_strokes_learned_stop_is_its_far_end():
    """Past an open stroke's end the pen earns only band cells: the stop is the last step
    that passed a cell of the line on new ground, however long the episode runs on."""
    from kgrl.task import Task
    from kgrl.task.evaluate import choose_stop
    from kgrl.task.shapes import standard

    t = Task(standard=standard("s_curve"))
    trace = t.standard.resample(4.0)
    overshoot = trace[-1] + np.outer(np.arange(1, 30), trace[-1] - trace[-2])
    path = np.vstack([trace, overshoot])
    stop = choose_stop(t, path, closed=False)
    assert stop >= len(trace) - 2 and np.linalg.norm(path[stop] - trace[-1]) <= t.config.line_halfwidth + 4
    # past the end no more than the line's cap round it and a step
    still = np.vstack([trace[:40], trace[40] + np.outer(np.arange(1, 30), [0.0, 0.0])])
    assert choose_stop(t, still, closed=False) <= 40
    assert choose_stop(t, np.array([[5.0, 5.0], [9.0, 5.0], [13.0, 5.0]]), closed=False) == 0  # earns nothing


def test_the_pen_goes_down_at_the_nearest_start_that_earns_within_its_tolerance_of_the_best():
    """Of the candidates within the start radius, the learned pen-down point is the one
    nearest the demonstrations' start among those earning at least (1 - tolerance) of the
    best, not the best itself: an approach through the bands earns a little more without
    drawing more. Checked against each candidate's own one-pen episode. Red if the tolerance
    or the distance tie-break is dropped (the pen then goes down farther away)."""
    from kgrl.task import StandardTrajectory, Task, TaskConfig
    from kgrl.task.core import rollout
    from kgrl.task.evaluate import EvalConfig, choose_pen_down

    xs = np.linspace(150, 450, 301)
    task = Task(TaskConfig(), StandardTrajectory(np.stack([xs, np.full_like(xs, 250.0)], 1), closed=False, name="line"))
    along = lambda p: np.tile([4.0, 0.0], (len(p), 1))
    start = np.array([166.0, 253.0])
    cfg = EvalConfig(n_starts=10, steps=100)
    pen, _ = choose_pen_down(task, along, start, cfg)
    r = np.arange(-12, 13) * 2.0
    grid = np.array([[x, y] for y in r for x in r if np.hypot(x, y) <= 25.0]) + start
    ret = np.array([rollout(task, g[None], along, 100, record=False, coverage=False)["returns"][0] for g in grid])
    good = ret >= ret.max() - 0.01 * ret.max()
    dist = np.linalg.norm(grid - start, axis=1)
    want = grid[good][np.argmin(dist[good])]
    np.testing.assert_allclose(pen, want)
    assert not np.allclose(want, grid[np.argmax(ret)])  # the tie-break matters here
    assert np.linalg.norm(pen - start) < np.linalg.norm(grid[np.argmax(ret)] - start)


def test_a_closed_stroke_is_closed_only_when_its_seam_is_drawn():
    """The flower drawn but for 14 units across its seam (7 before its start, 7 after) has a
    14-unit gap, cyclically: not closed. Red if the seam is treated as an open stroke's two
    ends (two 7-unit gaps, each under the 10-unit close gap)."""
    from kgrl.task import Task

    task = Task()
    dense = task.standard.resample(1.0)
    s = np.arange(len(dense), dtype=float)
    length = task.standard.length()
    open_seam = dense[(s >= 7) & (s <= length - 7)]
    m = stroke_metrics(task, open_seam)
    assert not m["closed"] and m["max_gap"] >= 12.0
    assert stroke_metrics(task, dense)["closed"]  # all of it: closed
    far = np.array([[300.0, 30.0]])  # 20 units missing away from the seam (a detour past them)
    inner = np.vstack([dense[s <= 300], far, dense[s >= 320]])
    assert not stroke_metrics(task, inner)["closed"]
