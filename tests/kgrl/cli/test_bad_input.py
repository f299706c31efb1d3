"""Bad input of every kind gets a clear message naming the option or file — never a
traceback, never a silent accept. Each case runs the real ``kgrl`` command in-process."""

import json
import re
import shutil

import gymnasium as gym
import numpy as np
import pytest

import kgrl  # noqa: F401  (registers the env)
from kgrl.cli import main

TINY = [
    "--no-progress",
    "--rl-iterations",
    "2",
    "--rl-n-cone",
    "2",
    "--rl-n-local",
    "1",
    "--rl-max-steps",
    "10",
    "--bc-epochs",
    "5",
    "--eval-n-starts",
    "10",
    "--bc-styles",
    "fourier",
]


def run(argv, capsys):
    """(exit code, stderr) of ``kgrl argv``; argparse's own errors exit through SystemExit."""
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("bad") / "run"
    assert main(["train", "--out", str(out), *TINY]) == 0
    return out


TRAIN_OPTIONS = [
    (["--bc-epochs", "0"], "--bc-epochs must be >= 1 and finite, got 0"),
    (["--bc-epochs", "-5"], "--bc-epochs must be >= 1"),
    (["--seed", "-1"], "--seed: must be >= 0"),
    (["--seed", "x"], "--seed: expected an integer"),
    (["--bc-threads", "-1"], "--bc-threads must be >= 0"),
    (["--bc-lr", "0"], "--bc-lr must be > 0"),
    (
        ["--no-bc-repair", "--bc-repair-follow", "0.9"],
        "--bc-repair-follow is read only by the refits (--no-bc-repair and --preset paper turn them off), "
        "and this run's bc.repair is off; drop it",
    ),
    (["--bc-repair-rounds", "0"], "--bc-repair-rounds must be >= 1"),
    (["--bc-repair-rounds", "1", "--bc-repair-iterations", "0"], "--bc-repair-iterations must be >= 1"),
    (["--eval-steps", "-1"], "--eval-steps must be >= 0"),
    (["--eval-n-starts", "0"], "--eval-n-starts must be >= 1"),
    (["--eval-close-gap", "-1"], "--eval-close-gap must be >= 0"),
    (["--rl-action-length", "-1"], "--rl-action-length must be >= 0"),
    (["--bc-augment", "-2"], "--bc-augment must be >= 0"),
    (["--bc-jitter", "nan"], "--bc-jitter must be >= 0 and finite, got nan"),
    (["--rl-curriculum-iters", "-1"], "--rl-curriculum-iters must be >= 0"),
    (["--rl-alpha-a", "2"], "--rl-alpha-a must be in [0, 1]"),
    (["--rl-gamma1", "-0.1"], "--rl-gamma1 must be in [0, 1]"),
    (["--rl-iterations", "0"], "--rl-iterations must be >= 1"),
    (["--rl-bootstrap", "sometimes"], "--rl-bootstrap must be one of 'elapsed', 'paper', got 'sometimes'"),
    (["--record-at", "500"], r"--record-at: \[500\] outside the run's iterations 1..2"),
    (["--record-at", "0"], "--record-at: must be >= 1"),
    (["--bc-styles", "cnn"], r"--bc-styles: unknown style\(s\) \['cnn'\]"),
    (["--bc-styles", "fourier", "fourier"], r"--bc-styles: \['fourier', 'fourier'\] names a style twice"),
    (["--bc-mlp-hidden", "8"], r"--bc-mlp-hidden is read only for a run that clones the mlp style"),
    (["--rl-n-cone", "1e12"], "--rl-n-cone must be <= 10,000 explorations a sample point"),
    (["--task-width", "nan"], "--task-width must be > 0 and finite, got nan"),
    (["--task-cell", "0"], "--task-cell must be > 0"),
    (["--task-episode-steps", "-5"], "--task-episode-steps must be >= 0"),
    (["--task-budget-margin", "0.5"], "--task-budget-margin must be >= 1"),
    (["--k-sigma-y", "0"], "--k-sigma-y must be > 0"),
    (["--k-l-thre", "-3"], "--k-l-thre must be > 0"),
    (["--k-stage-rule", "vote"], "stage_rule must be 'density' or 'nearest'"),
    (["--s-area", "0"], "--s-area must be > 0"),
    (["--cone-abs-min", "5"], "need 0 <= abs_min <= abs_max"),
    (["--demo-n-demos", "0"], "n-demos must be in 1..1000"),
    (["--demo-tremor", "-1"], "--demo-tremor must be >= 0"),
    (["--method", "ppo"], "--method: invalid choice"),
    (["--reg-grid-step", "0"], "--reg-grid-step must be > 0"),
    (["--reg-shift", "100000"], r"--reg-shift .*translations \(one episode each\); at most 10,201"),
    (
        ["--method", "naive", "--reg-shift", "20"],
        "--reg-shift is read only by guided RL's registration, and the method is 'naive'",
    ),
    (["--preset", "paper", "--reg-generations", "5"], "--reg-generations with --preset paper: the paper's setting"),
    (
        ["--method", "knowledge"],
        "--rl-iterations, --rl-n-cone, --rl-n-local, --rl-max-steps are read only by the RL learners, "
        "and the method is 'knowledge'; drop them",
    ),
    (["--method", "knowledge", "--rl-gamma1", "0.5"], "--rl-max-steps, --rl-gamma1 are read only by the RL learners"),
    (["--method", "knowledge", "--cone-abs-max", "3"], "--rl-max-steps, --cone-abs-max are read only by the RL"),
    (
        ["--method", "naive", "--rl-refinements", "2"],
        "--rl-refinements is read only by guided RL, and the method is 'naive'; drop it",
    ),
    (
        ["--method", "naive", "--rl-stage-window", "2", "--cone-theta-guide", "1"],
        "--rl-stage-window, --cone-theta-guide are read only by guided RL",
    ),
    # naive RL's state is always 'position': the phase state's options are not read either
    (
        ["--method", "naive", "--rl-phase-radius", "10", "--rl-phase-skip-delay"],
        "--rl-phase-radius is read only with the phase state of guided RL",
    ),
    (["--rl-loop-distance", "3"], "--rl-loop-distance is now --rl-phase-tip-loop-distance"),
    (["--quick", "--rl-iterations", "3", "--record-at", "3"], None),
]


@pytest.mark.parametrize("extra,match", TRAIN_OPTIONS, ids=[" ".join(a) for a, _ in TRAIN_OPTIONS])
def test_train_option_out_of_range(tmp_path, capsys, extra, match):
    out = tmp_path / "r"
    if match is None:  # --quick keeps a size the command gives (it ran, with 3 iterations)
        code, err = run(["train", "--out", str(out), *TINY, *extra], capsys)
        assert code == 0 and json.loads((out / "config.json").read_text())["rl"]["iterations"] == 3, err
        return
    code, err = run(["train", "--out", str(out), *TINY, *extra], capsys)
    assert code == 2
    assert match in err or re.search(match, err), err
    assert not (out / "metrics.json").exists()


def test_an_rl_option_with_the_knowledge_method_is_refused_and_its_own_are_read(tmp_path, capsys):
    """The knowledge policy alone runs no RL: an RL learner's option, a cone's or --record-at
    is refused (one alone is "it"); the options it reads — its state's — are accepted."""
    from kgrl.cli import make_parser
    from kgrl.cli.train import config_for

    code, err = run(
        ["train", "--out", str(tmp_path / "r"), "--no-progress", "--method", "knowledge", "--rl-refinements", "2"],
        capsys,
    )
    assert code == 2 and "--rl-refinements is read only by guided RL, and the method is 'knowledge'" in err, err
    assert "drop it" in err
    code, err = run(
        ["train", "--out", str(tmp_path / "r"), "--no-progress", "--method", "knowledge", "--record-at", "1"], capsys
    )
    assert code == 2 and "--record-at with --method knowledge: it records RL iterations" in err, err
    args = make_parser(extra=[]).parse_args(
        [
            "train",
            "--method",
            "knowledge",
            "--rl-state",
            "phase",
            "--rl-phase-radius",
            "10",
            "--rl-action-length",
            "3",
            "--bc-epochs",
            "5",
            "--out",
            str(tmp_path / "k"),
        ]
    )
    c = config_for(args, tmp_path / "k", False)
    assert (c.method, c.rl.state, c.rl.phase.radius, c.rl.action_length, c.bc.epochs) == (
        "knowledge",
        "phase",
        10.0,
        3.0,
        5,
    )


def test_out_naming_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("")
    for cmd in (
        ["train", *TINY],
        ["demos"],
        ["knowledge"],
        ["experiments", "--smoke"],
        ["draw", "--knowledge"],
        ["demo"],
    ):
        code, err = run([cmd[0], "--out", str(f), *cmd[1:]], capsys)
        assert code == 2 and "is a file, not a folder" in err, (cmd, err)
    code, err = run(["train", *TINY, "--out", str(f / "sub")], capsys)  # under a file: no folder can be made
    assert code == 2 and f"{f} is a file, so {f / 'sub'} cannot be a folder" in err, err


@pytest.mark.slow
def test_resume_with_conflicting_options_is_refused(run_dir, capsys):
    code, err = run(
        ["train", "--out", str(run_dir), "--resume", *TINY[:-2], "--bc-styles", "fourier", "--rl-iterations", "7"],
        capsys,
    )
    assert code == 2 and "rl.iterations: run has 2, given 7" in err
    code, err = run(["train", "--out", str(run_dir), *TINY], capsys)  # no --resume
    assert code == 2 and "--resume" in err


@pytest.mark.slow
def test_resume_with_its_own_options_is_accepted(run_dir, capsys):
    assert main(["train", "--out", str(run_dir), "--resume", "--no-progress"]) == 0


@pytest.mark.parametrize(
    "name,content,match",
    [
        ("single.csv", "x,y\n3,4\n", "at least 2 points, got 1"),
        ("flat.csv", "x,y\n3,4\n3,4\n", "all 2 points are the same"),
        ("empty.csv", "", "empty file"),
        ("bin.csv", b"PK\x03\x04\x00\x00binary", "a binary file"),
        ("latin.csv", "x,y\n1,2\n3,4\n# d\xe9j\xe0\n".encode("latin-1"), "not UTF-8 text"),
        ("off.csv", "x,y\n1,2\n900,2\n", "outside the canvas"),
        ("std.txt", "x,y\n1,2\n", "unknown extension"),
    ],
)
def test_bad_standard_file(tmp_path, capsys, name, content, match):
    f = tmp_path / name
    f.write_bytes(content if isinstance(content, bytes) else content.encode())
    code, err = run(["env", "--standard", str(f)], capsys)
    assert code == 2 and match in err and name in err, err


def test_a_train_refused_for_its_files_leaves_no_run_behind(tmp_path, capsys):
    """A bad standard or demonstrations folder is refused before the run folder is written:
    run again with the file mended, and it is a new run, not "already holds a run"."""
    (tmp_path / "single.csv").write_text("x,y\n3,4\n")
    (tmp_path / "empty").mkdir()
    for bad, match in (
        (["--standard", str(tmp_path / "single.csv")], "at least 2 points"),
        (["--demos", str(tmp_path / "empty")], "neither demos.npz nor *.csv"),
    ):
        out = tmp_path / "run"
        code, err = run(["train", "--out", str(out), *bad, "--no-progress"], capsys)
        assert code == 2 and match in err, err
        assert not (out / "config.json").exists() and not (out / "provenance.json").exists()


def _npz_bytes(**arrays) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


@pytest.mark.parametrize(
    "name,content,match",
    [
        ("trunc.npz", _npz_bytes(a=np.zeros((300, 2)))[:200], "a damaged or truncated NPZ archive"),
        ("text.npz", b"x,y\n1,2\n3,4\n", "not an NPZ file (no zip archive header)"),
        ("complex.npz", _npz_bytes(a=np.ones((5, 2)) * (1 + 1j)), "complex values"),
    ],
)
def test_bad_standard_npz(tmp_path, capsys, name, content, match):
    f = tmp_path / name
    f.write_bytes(content)
    code, err = run(["env", "--standard", str(f)], capsys)
    assert code == 2 and match in err and name in err, err


@pytest.mark.parametrize(
    "argv,match",
    [
        (["env", "--task-width", "inf"], "--task-width must be > 0 and finite, got inf"),
        (["demos", "--demo-deviation", "inf"], "--demo-deviation must be >= 0 and finite, got inf"),
    ],
)
def test_infinite_values_are_refused(tmp_path, capsys, argv, match):
    code, err = run([*argv, *(["--out", str(tmp_path / "o")] if argv[0] == "demos" else [])], capsys)
    assert code == 2 and match in err, err


@pytest.mark.parametrize("values", [["0.5"], ["0.5", "0", "0"]])
def test_paper_center_needs_two_values(tmp_path, capsys, values):
    pytest.importorskip("mujoco")
    code, err = run(
        [
            "draw",
            "--knowledge",
            "--out",
            str(tmp_path / "d"),
            "--no-video",
            "--no-rerun",
            "--no-progress",
            "--paper-center",
            *values,
        ],
        capsys,
    )
    assert code == 2 and f"--paper-center needs 2 values (x y, m), got {len(values)}" in err, err


def _corrupt(run_dir, tmp_path, name, data: bytes):
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    (copy / name).write_bytes(data)
    return copy


@pytest.mark.parametrize(
    "name,data,match",
    [
        ("bc_fourier.pt", b"not a torch file", "bc_fourier.pt: not readable torch weights"),
        ("bc_fourier.pt", b"", "bc_fourier.pt: not readable torch weights"),
        ("bc_fourier.pt.json", b"{ broken", "bc_fourier.pt.json: not valid JSON"),
        ("bc_fourier.pt.json", b'{"style": "fourier", "width": 3}', "unknown BCConfig field"),
        ("bc_fourier.pt.json", b"[1, 2]", "expected a JSON dict"),
        ("config.json", b"\xff\xfe\x00binary", "config.json: not UTF-8 text"),
        ("config.json", b'{"method": "guided", "rl": {"iterations": NaN}}', "config.json: not valid JSON"),
        ("config.json", b'{"method": "guided", "rl": 5}', "expected an object for RLConfig"),
        ("knowledge/knowledge.npz", b"garbage", "knowledge.npz: not an NPZ file"),
        ("knowledge/knowledge.json", b"{}", "knowledge.json: missing field"),
    ],
)
def test_corrupt_run_folder_file(run_dir, tmp_path, capsys, name, data, match):
    copy = _corrupt(run_dir, tmp_path, name, data)
    code, err = run(
        ["draw", "--policy", str(copy), "--out", str(tmp_path / "d"), "--no-video", "--no-rerun", "--no-progress"],
        capsys,
    )
    assert code == 2 and match in err, err


def test_corrupt_policy_npz(run_dir, tmp_path, capsys):
    copy = _corrupt(run_dir, tmp_path, "policy.npz", b"PK\x03\x04 truncated")
    code, err = run(
        [
            "draw",
            "--policy",
            str(copy),
            "--style",
            "sampled",
            "--out",
            str(tmp_path / "d"),
            "--no-video",
            "--no-rerun",
            "--no-progress",
        ],
        capsys,
    )
    assert code == 2 and "policy.npz: a damaged or truncated NPZ archive" in err


def test_corrupt_resume_state(run_dir, tmp_path, capsys):
    copy = _corrupt(run_dir, tmp_path, "state.npz", b"\x00" * 64)
    code, err = run(["train", "--out", str(copy), "--resume", "--no-progress"], capsys)
    assert code == 2 and "state.npz: not an NPZ file" in err


def test_corrupt_metrics_json(run_dir, tmp_path):
    from kgrl.errors import RunFolderError
    from kgrl.experiments.run import load_metrics

    copy = _corrupt(run_dir, tmp_path, "metrics.json", b'{"final": ')
    with pytest.raises(RunFolderError, match="metrics.json: not valid JSON"):
        load_metrics(copy)


def test_policy_run_without_bc_network(run_dir, tmp_path, capsys):
    code, err = run(
        ["draw", "--policy", str(run_dir), "--style", "mlp", "--out", str(tmp_path / "d"), "--no-progress"], capsys
    )
    assert code == 2 and "no BC network bc_mlp.pt (style 'mlp'); the run has fourier" in err
    code, err = run(["draw", "--policy", str(tmp_path / "nope"), "--out", str(tmp_path / "d")], capsys)
    assert code == 2 and "nope: no such folder" in err
    (tmp_path / "empty").mkdir()
    code, err = run(["draw", "--policy", str(tmp_path / "empty"), "--out", str(tmp_path / "d")], capsys)
    assert code == 2 and "empty: not a run folder (no config.json)" in err


DRAW_OPTIONS = [
    (["--fps", "0"], "--fps: must be >= 1"),
    (["--steps", "0"], "--steps: must be >= 1"),
    (["--motion-draw-speed", "-0.05"], "--motion-draw-speed must be > 0"),
    (["--motion-travel-speed", "0"], "--motion-travel-speed must be > 0"),
    (["--motion-press-depth", "-0.001"], "--motion-press-depth must be >= 0"),
    (["--pen-stiffness", "0"], "--pen-stiffness must be > 0"),
    (["--ik-velocity-scale", "2"], "--ik-velocity-scale must be in (0, 1]"),
    (["--paper-width", "0"], "--paper-width must be > 0"),
]


@pytest.mark.parametrize("extra,match", DRAW_OPTIONS, ids=[" ".join(a) for a, _ in DRAW_OPTIONS])
def test_draw_option_out_of_range(tmp_path, capsys, extra, match):
    f = tmp_path / "line.csv"
    f.write_text("x,y\n280,250\n320,250\n")
    code, err = run(["draw", "--path", str(f), "--out", str(tmp_path / "d"), "--no-progress", *extra], capsys)
    assert code == 2 and match in err, err


def test_broken_menagerie_xml(tmp_path, capsys, monkeypatch, scene):
    from robot.scene.model import find_panda_dir

    copy = tmp_path / "menagerie" / "franka_emika_panda"
    shutil.copytree(find_panda_dir(), copy)
    (copy / "panda_nohand.xml").write_text("<mujoco><worldbody><body name='x'>")
    monkeypatch.setenv("KGRL_MENAGERIE_PATH", str(tmp_path / "menagerie"))
    f = tmp_path / "line.csv"
    f.write_text("x,y\n280,250\n320,250\n")
    code, err = run(["draw", "--path", str(f), "--out", str(tmp_path / "d"), "--no-progress"], capsys)
    assert code == 2 and "panda_nohand.xml: cannot load this MJCF model" in err


def test_demo_checks_the_panda_before_learning(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("KGRL_MENAGERIE_PATH", str(tmp_path / "nowhere"))
    code, err = run(["demo", "--out", str(tmp_path / "demo"), *TINY], capsys)
    assert code == 2 and "KGRL_MENAGERIE_PATH" in err
    assert not (tmp_path / "demo" / "run").exists()  # nothing learned in vain


@pytest.mark.parametrize("start", ["bogus", (1.0, 2.0, 3.0), (np.nan, 1.0), "STANDARD", {"x": 1}])
def test_env_reset_rejects_bad_start(start):
    env = gym.make("kgrl/FlowerDraw-v0")
    with pytest.raises(ValueError, match=r"options\['start'\]"):
        env.reset(seed=0, options={"start": start})


def test_experiments_bad_options(tmp_path, capsys):
    for extra, match in (
        (["--workers", "0"], "--workers: must be >= 1"),
        (["--seeds", "-2"], "--seeds: must be >= 0"),
        (["--methods", "ppo"], "--methods: invalid choice"),
    ):
        code, err = run(["experiments", "--out", str(tmp_path / "s"), "--smoke", *extra], capsys)
        assert code == 2 and match in err, err


def test_metrics_json_stays_strict(run_dir):
    """No NaN or Infinity tokens: strict JSON readers (browsers, jq) accept every file."""
    import json

    for f in run_dir.rglob("*.json"):
        json.loads(f.read_text(), parse_constant=lambda c, f=f: pytest.fail(f"{f}: {c}"))


def test_resume_state_that_does_not_fit_the_knowledge(run_dir, tmp_path, capsys):
    import numpy as np

    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    with np.load(copy / "state.npz", allow_pickle=False) as d:
        arrays = dict(d)
    arrays["a"] = arrays["a"][:-1]  # one action short of the sample points
    np.savez(copy / "state.npz", **arrays)
    code, err = run(["train", "--out", str(copy), "--resume", "--no-progress"], capsys)
    assert code == 2 and "state.npz: saved RL state does not match" in err and "a: (" in err
    assert "Traceback" not in err


def test_a_name_too_long_is_one_line(tmp_path, capsys):
    code, err = run(["shapes", "--out", str(tmp_path / ("x" * 300))], capsys)
    assert code == 2 and "File name too long" in err and "x" * 300 in err, err


def test_a_full_disk_is_one_line_and_leaves_no_partial_file(tmp_path, capsys, no_disk_space):
    no_disk_space.enable()
    out = tmp_path / "demos"
    code, err = run(["demos", "--out", str(out)], capsys)
    assert code == 1 and "No space left on device" in err and "free some space" in err, err
    assert not [p for p in out.rglob("*") if p.is_file()]  # nothing half-written


@pytest.mark.parametrize(
    "argv,match",
    [
        (["experiments", "--smoke", "--quick"], "--smoke and --quick are two settings"),
        (["experiments", "--address", "127.0.0.1:1"], "--address is a Ray cluster's"),
    ],
)
def test_conflicting_suite_options(tmp_path, capsys, argv, match):
    code, err = run([*argv, "--out", str(tmp_path / "s")], capsys)
    assert code == 2 and match in err, err
    assert not (tmp_path / "s" / "report.md").exists()


def test_draw_policy_with_standard_is_refused(run_dir, tmp_path, capsys):
    pytest.importorskip("mujoco")
    code, err = run(
        [
            "draw",
            "--policy",
            str(run_dir),
            "--standard",
            "heart",
            "--out",
            str(tmp_path / "d"),
            "--no-video",
            "--no-rerun",
            "--no-progress",
        ],
        capsys,
    )
    assert code == 2 and "a --policy run draws the stroke it learned" in err, err


def test_demo_full_with_quick_is_refused(tmp_path, capsys, monkeypatch):
    """The command line is checked before the machine: with no Panda model to be found the
    error is still the options' (it was the model's)."""
    pytest.importorskip("mujoco")
    monkeypatch.setenv("KGRL_MENAGERIE_PATH", str(tmp_path / "no-menagerie"))
    code, err = run(["demo", "--full", "--quick", "--out", str(tmp_path / "d")], capsys)
    assert code == 2 and "--full and --quick" in err, err


def test_a_run_whose_config_is_empty_is_refused(run_dir, tmp_path, capsys):
    pytest.importorskip("mujoco")
    copy = _corrupt(run_dir, tmp_path, "config.json", b"{}")
    code, err = run(
        ["draw", "--policy", str(copy), "--out", str(tmp_path / "d"), "--no-video", "--no-rerun", "--no-progress"],
        capsys,
    )
    assert code == 2 and "config.json: missing field(s)" in err, err


@pytest.mark.parametrize(
    "argv,match",
    [
        (["env", "--task-cell", "0.01"], "makes 3,000,000,000 reward cells (~24.0 GB"),
        (["env", "--task-episode-steps", "1000000"], "--task-episode-steps must be <= 20,000"),
        (["demos", "--demo-n-demos", "100000"], "--demo-n-demos must be in 1..1000"),
        (["demos", "--demo-max-points", "100000000"], "--demo-max-points must be <= 100,000"),
    ],
)
def test_work_beyond_the_machine_is_refused_before_it_starts(tmp_path, capsys, argv, match):
    code, err = run([*argv, *(["--out", str(tmp_path / "o")] if argv[0] == "demos" else [])], capsys)
    assert code == 2 and match in err, err
    assert not (tmp_path / "o").exists()


def test_an_unreachable_ray_cluster_fails_fast(tmp_path, capsys):
    import time

    t0 = time.time()
    code, err = run(
        ["experiments", "--smoke", "--backend", "ray", "--address", "127.0.0.1:1", "--out", str(tmp_path / "s")], capsys
    )
    assert code == 2 and "no Ray cluster answers there" in err, err
    assert time.time() - t0 < 10


@pytest.mark.parametrize(
    "content,match",
    [
        ("x,y\n300,250\n300.001,250.001\n", "shorter than 5 reward cells"),
    ],
)
def test_a_degenerate_stroke_is_refused(tmp_path, capsys, content, match):
    f = tmp_path / "dot.csv"
    f.write_text(content)
    code, err = run(["env", "--standard", str(f)], capsys)
    assert code == 2 and match in err and "dot.csv" in err, err


def test_an_empty_standard_is_refused(tmp_path, capsys):
    code, err = run(["env", "--standard", ""], capsys)
    assert code == 2 and "--standard '': name a suite shape" in err, err
    code, err = run(["train", "--standard", "", "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and "--standard '': name a suite shape" in err, err


EMPTY_PATHS = [
    ["train", "--out", ""],
    ["train", "--out", "  "],
    ["train", "--demos", "", "--out", "r"],
    ["knowledge", "--demos", "", "--out", "r"],
    ["demos", "--out", ""],
    ["shapes", "--out", ""],
    ["experiments", "--smoke", "--out", ""],
    ["draw", "--policy", "", "--out", "r"],
    ["draw", "--path", "", "--out", "r"],
    ["draw", "--knowledge", "--out", "r", "--save", ""],
    ["demo", "--out", ""],
    ["demo", "--from", "", "--out", "r"],
    ["robustness", "--policy", "", "--out", "r"],
    ["deploy", "", "--host", "127.0.0.1"],
    ["record", "--out", "", "--no-browser"],
    ["record", "--new-drawing", "--out", "r", "--learn", "", "--no-browser"],
]


@pytest.mark.parametrize("argv", EMPTY_PATHS, ids=[" ".join(a) for a in EMPTY_PATHS])
def test_an_empty_path_is_refused_not_taken_as_the_current_folder(tmp_path, capsys, monkeypatch, argv):
    """``Path('')`` is ``.``: a path option given ``''`` (an unset shell variable) would read or
    write the current folder. Every path option refuses it by name, and nothing is written."""
    monkeypatch.chdir(tmp_path)
    code, err = run(argv, capsys)
    i = next(k for k, a in enumerate(argv) if not a.strip())
    named = argv[i - 1] if argv[i - 1].startswith("--") else "draw_dir"  # deploy's folder is positional
    assert code == 2 and f"argument {named}: an empty path; name a file or folder" in err, err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "shape,match", [("nosuch", "--shapes nosuch: neither a suite shape"), ("bad.npz", "bad.npz: not an NPZ file")]
)
def test_suite_shapes_are_checked_before_it_starts(tmp_path, capsys, shape, match):
    if shape.endswith(".npz"):
        (tmp_path / shape).write_text("x,y\n")
        shape = str(tmp_path / shape)
    code, err = run(["experiments", "--smoke", "--shapes", shape, "--out", str(tmp_path / "s")], capsys)
    assert code == 2 and match in err, err
    assert not (tmp_path / "s" / "report.md").exists()


def test_a_symlink_loop_is_named_as_such(tmp_path, capsys):
    import os

    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    os.symlink(b, a)
    os.symlink(a, b)
    code, err = run(["env", "--standard", str(a)], capsys)
    assert code == 2 and "symbolic link that leads nowhere" in err, err
    os.symlink(tmp_path / "c", tmp_path / "d")  # without a suffix, not taken for a shape's name
    os.symlink(tmp_path / "d", tmp_path / "c")
    code, err = run(["env", "--standard", str(tmp_path / "c")], capsys)
    assert code == 2 and "symbolic link that leads nowhere" in err and "suite shape" not in err, err


def test_connect_to_a_closed_port_is_refused_at_once(tmp_path, capsys):
    pytest.importorskip("mujoco")
    import socket
    import time

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.time()
    code, err = run(
        [
            "draw",
            "--knowledge",
            "--out",
            str(tmp_path / "d"),
            "--no-video",
            "--no-progress",
            "--connect",
            f"rerun+http://127.0.0.1:{port}/proxy",
        ],
        capsys,
    )
    assert code == 2 and "no Rerun viewer listens there" in err, err
    assert time.time() - t0 < 60


def test_a_run_whose_knowledge_does_not_match_its_config_is_refused(run_dir, tmp_path, capsys):
    pytest.importorskip("mujoco")
    import json as _json

    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    cfg = _json.loads((copy / "config.json").read_text())
    cfg["knowledge"]["l_thre"] = 33.0
    (copy / "config.json").write_text(_json.dumps(cfg))
    code, err = run(
        ["draw", "--policy", str(copy), "--out", str(tmp_path / "d"), "--no-video", "--no-rerun", "--no-progress"],
        capsys,
    )
    assert code == 2 and "the saved knowledge does not match config.json" in err and "l_thre" in err, err


@pytest.mark.parametrize("cmd", ["train", "knowledge"])
def test_demo_options_with_given_demonstrations_are_refused(tmp_path, capsys, cmd):
    """--demo-* shape generated demonstrations: with --demos they would be ignored."""
    from kgrl.task import DemoConfig, generate_demos, save_demos
    from kgrl.task.stroke import StandardTrajectory

    demos = tmp_path / "demos"
    save_demos(generate_demos(StandardTrajectory.flower(), DemoConfig(n_demos=3)), demos)
    code, err = run(
        [cmd, "--demos", str(demos), "--demo-n-demos", "4", "--demo-profile", "online", "--out", str(tmp_path / "r")],
        capsys,
    )
    assert code == 2, err
    assert f"--demo-n-demos, --demo-profile shape generated demonstrations only, and these come from {demos}" in err, (
        err
    )
    assert not (tmp_path / "r").exists()


def test_a_phase_option_the_auto_rule_leaves_unread_is_refused_and_nothing_is_written(tmp_path, capsys):
    """With the 'auto' state the phase's options are taken before the stroke is known; the
    flower gets the position state, so they are read by nothing: refused, naming the option,
    before the run folder exists. Red if they are accepted and ignored."""
    out = tmp_path / "r"
    for words, opt in (
        (["--rl-phase-radius", "30"], "--rl-phase-radius"),
        (["--bc-phase-hidden", "16"], "--bc-phase-hidden"),
    ):
        code, err = run(["train", "--out", str(out), *TINY, *words], capsys)
        assert code == 2 and f"{opt} is read only by the phase state, and the 'auto' rule picked the position" in err
        assert not out.exists()
