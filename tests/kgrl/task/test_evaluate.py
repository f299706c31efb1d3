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


def test_last_new_step_and_the_arms_path_ends_there(task):
    """A drawing that stops completing the stroke halfway: its last new step is where it
    left, and the arm's path (robot.online.policy.policy_path) ends there instead of inking on."""
    import types

    from robot.online.policy import policy_path

    trace = task.standard.resample(4.0)
    half = len(trace) // 2
    away = trace[half] + np.outer(np.arange(1, 40), [0.0, 4.0])  # straight up, off the stroke
    m = stroke_metrics(task, np.vstack([trace[: half + 1], away]))
    assert not m["closed"] and half - 2 <= m["last_new_step"] <= half + 1
    assert stroke_metrics(task, trace[:30])["last_new_step"] <= 29
    assert stroke_metrics(task, np.array([[5.0, 5.0], [9.0, 5.0]]))["last_new_step"] is None
    drawn = np.vstack([trace[: half + 1], away])

    def replay(pos):  # the polyline above, as a policy of the one pen
        i = np.argmin(np.linalg.norm(drawn - pos[0], axis=1))
        return (drawn[min(i + 1, len(drawn) - 1)] - pos[0])[None]

    know = types.SimpleNamespace(start=drawn[0])
    path, pm = policy_path(task, know, replay, len(drawn) - 1, full=False)
    assert len(path) == pm["last_new_step"] + 1 and len(path) < half + 5
    full, _ = policy_path(task, know, replay, len(drawn) - 1, full=True)
    assert len(full) == len(drawn)


def test_polyline_drawn_marks_the_points_a_drawing_reaches(task):
    from kgrl.task.scoring import polyline_coverage, polyline_drawn

    trace = task.standard.resample(4.0)
    drawn = polyline_drawn(task, trace[: len(trace) // 2])
    k = len(drawn)
    assert drawn[: k // 2 - 3].all() and not drawn[k // 2 + 3: k - 3].any()
    assert drawn.mean() == polyline_coverage(task, trace[: len(trace) // 2])
