import json
from pathlib import Path

import pytest

from kgrl.cli import main


def test_help_lists_commands(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("env", "demos"):
        assert cmd in out


def test_env_prints_reference_score(capsys):
    assert main(["env", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["reference_score"] > 30000
    assert info["default_demos"]["mean_return"] < info["reference_score"] / 3


def test_demos_writes_files(tmp_path, capsys):
    assert main(["demos", "--out", str(tmp_path), "--demo-n-demos", "3", "--demo-seed", "5"]) == 0
    for f in ("demos.npz", "demo_000.csv", "demo_002.csv", "demos.png", "demos.json"):
        assert (tmp_path / f).exists(), f
    meta = json.loads((tmp_path / "demos.json").read_text())
    assert meta["demo_config"]["seed"] == 5 and len(meta["stats"]["returns"]) == 3


def test_bad_standard_file_is_a_clean_error(tmp_path, capsys):
    f = tmp_path / "s.csv"
    f.write_text("x,y\n1,2\n")
    assert main(["env", "--standard", str(f)]) == 2
    assert "s.csv" in capsys.readouterr().err


@pytest.mark.slow
def test_knowledge_writes_npz_json_and_figures(tmp_path):
    assert main(["knowledge", "--out", str(tmp_path), "--demo-n-demos", "4"]) == 0
    for f in (
        "knowledge.npz",
        "knowledge.json",
        "fig4_density.png",
        "fig5_knowledge_policy.png",
        "fig6_time_stages.png",
    ):
        assert (tmp_path / f).exists(), f


@pytest.mark.slow
def test_train_smoke(tmp_path, capsys):
    out = tmp_path / "run"
    args = [
        "train",
        "--method",
        "guided",
        "--out",
        str(out),
        "--no-progress",
        "--rl-iterations",
        "2",
        "--rl-n-cone",
        "2",
        "--rl-n-local",
        "1",
        "--bc-epochs",
        "10",
        "--eval-n-starts",
        "20",
        "--bc-styles",
        "fourier",
    ]
    assert main(args) == 0
    assert "sampled policy: mean return" in capsys.readouterr().out
    assert (out / "metrics.json").exists()
    assert main(args) == 2  # exists: needs --resume
    assert "--resume" in capsys.readouterr().err
    assert main(args + ["--resume"]) == 0


@pytest.mark.slow
def test_experiments_quick(tmp_path, capsys):
    """The `--quick` suite end to end for one seed (all six methods, two processes)."""
    out = tmp_path / "suite"
    assert main(["experiments", "--out", str(out), "--quick", "--seeds", "0"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert not m["failed"] and set(m["summary"]["flower"]) == {
        "guided",
        "naive",
        "ddpg_guided",
        "ddpg_naive",
        "knowledge",
        "cmaes",
    }
    s = m["summary"]["flower"]
    assert s["guided"]["mean_return"]["mean"] > s["naive"]["mean_return"]["mean"]
    assert s["guided"]["mean_return"]["mean"] > s["knowledge"]["mean_return"]["mean"]
    report = (out / "report.md").read_text()
    assert "The paper's claims" in report and "flower_reward_curves.png" in report
    assert (out / "flower_reward_curves.png").exists()


def test_version(capsys):
    import kgrl

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"kgrl {kgrl.__version__}"


def test_robot_subcommands_plug_in_through_the_entry_point():
    from importlib.metadata import entry_points

    from kgrl.cli import ENTRY_POINT_GROUP, plugins

    assert "robot" in {e.name for e in entry_points(group=ENTRY_POINT_GROUP)}
    import robot.commands.cli

    assert robot.commands.cli.register in plugins()


def test_closed_is_recorded_and_learned(tmp_path):
    """`--closed` on an open suite shape: the run's config, its task and its knowledge all
    take it closed (it was accepted and ignored)."""
    import argparse

    from kgrl.cli import make_parser
    from kgrl.cli.train import config_for
    from kgrl.experiments.run import task_of

    p = make_parser(extra=[])
    args = p.parse_args(["train", "--standard", "s_curve", "--closed", "--out", str(tmp_path / "r")])
    cfg = config_for(args, tmp_path / "r", False)
    assert cfg.standard_closed == "yes" and cfg.knowledge.closed == "yes"
    assert task_of(cfg).standard.closed
    args = p.parse_args(["train", "--standard", "s_curve", "--out", str(tmp_path / "r")])
    cfg = config_for(args, tmp_path / "r", False)
    assert cfg.standard_closed == "auto" and not task_of(cfg).standard.closed
    assert isinstance(args, argparse.Namespace)


def _procs_naming(text: str) -> list[int]:
    import os

    out = []
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if text in cmd:
                out.append(int(pid))
    return out


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
@pytest.mark.slow
def test_train_stopped_during_its_figures_leaves_no_process(tmp_path, sig, spawn):
    """Stopped while the figure child draws: exit 143/130, the resume point said, and no child
    of the command left alive."""
    import os
    import signal
    import sys
    import time

    out = tmp_path / f"run_{sig}"
    # a long fit (5,000 L-BFGS iterations, ~30 s) keeps the run, and its figure child, alive
    # when the signal arrives; with the default fit a loaded machine could miss the ~3 s window
    p = spawn(
        [
            sys.executable,
            "-m",
            "kgrl.cli",
            "train",
            "--out",
            str(out),
            "--no-progress",
            "--rl-iterations",
            "6",
            "--record-at",
            "3",
            "6",
            "--bc-epochs",
            "5000",
        ],
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    t0 = time.time()
    while not (out / "policy.npz").exists() and time.time() - t0 < 120 and p.poll() is None:
        time.sleep(0.02)
    assert p.poll() is None, "the run ended before it wrote policy.npz"
    p.send_signal(getattr(signal, sig))
    _, err = p.communicate(timeout=60)
    assert p.returncode == (143 if sig == "SIGTERM" else 130), err
    assert "Traceback" not in err and "resumes after iteration 6" in err, err
    time.sleep(0.5)
    assert _procs_naming(str(out)) == [], "a child of kgrl train outlived it"
    assert os.path.exists(out / "state.npz")


def test_config_file_repeats_a_run_and_options_apply_on_top(tmp_path):
    import dataclasses

    from kgrl.cli import make_parser
    from kgrl.cli.train import config_for
    from kgrl.experiments.run import RunConfig

    p = make_parser(extra=[])
    first = config_for(
        p.parse_args(
            ["train", "--standard", "heart", "--rl-iterations", "7", "--seed", "3", "--out", str(tmp_path / "a")]
        ),
        tmp_path / "a",
        False,
    )
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "config.json").write_text(json.dumps(first.to_dict()))
    again = config_for(
        p.parse_args(["train", "--config", str(tmp_path / "a"), "--out", str(tmp_path / "b")]), tmp_path / "b", False
    )
    assert dataclasses.asdict(again) == dataclasses.asdict(first)  # the run, repeated
    (tmp_path / "c.toml").write_text('standard_path = "star"\n[rl]\niterations = 9\n')
    c = config_for(
        p.parse_args(
            ["train", "--config", str(tmp_path / "c.toml"), "--rl-alpha-a", "0.3", "--out", str(tmp_path / "c")]
        ),
        tmp_path / "c",
        False,
    )
    assert c.standard_path == "star" and c.rl.iterations == 9 and c.rl.alpha_a == 0.3
    assert c.bc == RunConfig().bc  # left out: the defaults
    (tmp_path / "bad.toml").write_text("[rl\n")
    code = main(["train", "--config", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "d")])
    assert code == 2
    (tmp_path / "unknown.toml").write_text("[rl]\nwings = 2\n")
    assert main(["train", "--config", str(tmp_path / "unknown.toml"), "--out", str(tmp_path / "e")]) == 2


@pytest.mark.parametrize(
    "table,line,message",
    [
        ("rl.phase", 'rescue = "no"', "rl:phase: rescue must be true or false, got 'no'"),
        ("register", 'shift = "far"', "register: shift must be a number, got 'far'"),
        ("bc.repair", "rounds = 1.5", "bc:repair: rounds must be a whole number, got 1.5"),
        ("rl", "iterations = 7.5", "rl: iterations must be a whole number, got 7.5"),
        ("rl", 'gamma1 = "0.9"', "rl: gamma1 must be a number, got '0.9'"),
        ("rl", "method = 1", "rl: method must be a string, got 1"),
        (None, 'record_at = "3"', "record_at must be a list, got '3'"),
        (None, "record_at = [3.5]", "record_at must be a list of whole numbers, got [3.5]"),
        (None, 'bc_styles = "fourier"', "bc_styles must be a list, got 'fourier'"),
    ],
)
def test_a_config_file_value_of_the_wrong_type_is_refused_by_name(tmp_path, capsys, table, line, message):
    """A file is not parsed by type as the command line is: a string for a bool field would
    otherwise switch it on (``history = "no"``), a fraction of an iteration crash the run."""
    (tmp_path / "c.toml").write_text((f"[{table}]\n" if table else "") + f"{line}\n")
    assert main(["train", "--config", str(tmp_path / "c.toml"), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert message in err and "c.toml" in err and "Traceback" not in err, err
    assert not (tmp_path / "d").exists()


def test_a_whole_float_for_a_whole_number_field_is_read_as_the_number(tmp_path):
    from kgrl.cli import make_parser
    from kgrl.cli.train import config_for

    (tmp_path / "c.toml").write_text("[rl]\niterations = 9.0\n")
    c = config_for(
        make_parser(extra=[]).parse_args(["train", "--config", str(tmp_path / "c.toml"), "--out", str(tmp_path / "c")]),
        tmp_path / "c",
        False,
    )
    assert c.rl.iterations == 9 and type(c.rl.iterations) is int
    assert c.record_at == (3, 9)  # capped at the run's iterations, as for "iterations = 9"


def test_help_lists_the_common_options_and_help_all_every_one(capsys):
    import pytest as _pytest

    with _pytest.raises(SystemExit):
        main(["train", "--help"])
    short = capsys.readouterr().out
    with _pytest.raises(SystemExit):
        main(["train", "--help-all"])
    full = capsys.readouterr().out
    assert "--rl-iterations" in short and "--rl-gamma1" not in short and "--help-all" in short
    assert "--rl-gamma1" in full and full.count("\n  --") > 2 * short.count("\n  --")
    with _pytest.raises(SystemExit):
        main(["train", "--help"])
    assert "--rl-gamma1" not in capsys.readouterr().out  # --help-all did not stick
