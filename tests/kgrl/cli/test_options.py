"""No option accepted and ignored: every option of `kgrl train`, `kgrl draw` and `kgrl
experiments`, set to a valid non-default value, changes what the command records or runs
(the run's ``config.json``; the drawing's configs; the suite's arguments)."""

import argparse
import dataclasses

import pytest

from kgrl.cli import make_parser
from kgrl.cli.train import config_for
from kgrl.errors import ConfigError
from kgrl.task.demos import PROFILE_FIELDS

ALTERNATIVES = {  # a valid non-default value of each string option
    "standard": "heart",
    "method": "naive",
    "demo_profile": "online",
    "rl_bootstrap": "paper",
    "rl_q_target": "current",
    "rl_state": "phase",
    "k_stage_rule": "nearest",
    "k_closed": "yes",
    "k_target": "stage",
    "bc_optimizer": "adam",
    "bc_repair_keep": "worse",
    "eval_line_stop": "reward",
    "preset": "paper",
    "loop_read_at": "measured",
    "backend": "ray",
    "connect": "rerun+http://127.0.0.1:9877/proxy",
    "serve": "127.0.0.1",
    "save": "/tmp/other.rrd",
    "motion_slowdown": ["0.6"],
    "disturb_window": ["0.3", "0.7"],
    "task_width": "700",
    "task_height": "600",
}
NOT_IN_CONFIG = {  # options that act on the command, not on what the run computes
    "help": "prints help",
    "out": "the run folder",
    "resume": "continues a run",
    "config": "a base config (test_cli.test_config_file_repeats_a_run...)",
    "no_progress": "the progress bar",
    # a drawing's options: refused without --drawing (tests/kgrl/experiments/test_drawing.py)
    "drawing": "learns a drawing",
    "workers": "strokes at a time",
    "backend": "where strokes run",
    "address": "the Ray cluster",
    "drawing_margin": "SVG fit",
    "drawing_sample_step": "SVG sampling",
    "drawing_min_length": "smallest stroke",
    "drawing_closed_tolerance": "closed CSV stroke",
}


def _parser(command: str, extra=None):
    p = make_parser(extra=[] if extra is None else extra)
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return p, sub.choices[command]


def _train_parser():
    return _parser("train")


def _walk(p, sub, argv, recorded, skip) -> list[str]:
    """Options of ``sub`` whose every tried value leaves ``recorded(args)`` unchanged."""
    base = recorded(p.parse_args(argv))
    ignored = []
    for a in sub._actions:
        if not a.option_strings or a.dest in skip:
            continue
        tries = _candidates(a)
        for words in tries or []:
            try:
                got = recorded(p.parse_args([*argv, *words]))
            except (ConfigError, SystemExit):
                continue
            if got != base:
                break
        else:
            ignored.append(a.option_strings[0])
    return ignored


def _candidates(a: argparse.Action):
    """Command-line words that set ``a`` to a valid non-default value (tried in order)."""
    flag = a.option_strings[0]
    if isinstance(a, argparse.BooleanOptionalAction):
        return [[flag], [f"--no-{flag[2:]}"]]
    if isinstance(a, (argparse._StoreTrueAction,)):
        return [[flag]]
    if a.dest in ALTERNATIVES:
        v = ALTERNATIVES[a.dest]
        return [[flag, *v]] if isinstance(v, list) else [[flag, v]]
    if a.dest == "demos":
        return None  # needs a folder: tested with files in test_demos / test_cli
    if a.dest == "bc_styles":
        return [[flag, "fourier", "mlp"]]
    if a.nargs == "+":
        return [[flag, "2", "3"], [flag, "5"]]
    if a.type in (int,) or getattr(a.type, "__name__", "").startswith("integer"):
        return [[flag, v] for v in ("2", "3", "1", "7", "0", "500")]
    if a.type is float:
        return [[flag, v] for v in ("0.37", "0.8", "1.7", "3.5", "7.0", "0.05", "0.0", "25.0")]
    raise AssertionError(f"{flag}: no value to try — add it to ALTERNATIVES")


STAGE_ONLY = {"k_lookahead", "k_target_spread"}
"""Options only the paper's 'stage' knowledge target reads: tried with ``--k-target stage``,
refused with the default 'ahead' target."""
AHEAD_ONLY = {"k_ahead_min", "k_ahead_max"}
"""Options only the 'ahead' knowledge target (the default) reads: refused with ``--k-target stage``."""
OFFLINE_ONLY = {"demo_" + f for f in PROFILE_FIELDS["offline"]}
"""Options only the off-line demonstration profile reads: tried with ``--demo-profile offline``."""
PAPER_ONLY = {"demo_" + f for f in PROFILE_FIELDS["paper"]}
"""Options only the paper profile (the default) reads: refused with ``--demo-profile online``."""

SUBCONFIGS = {  # a sub-config of the run's tree: (words where it is read, words where it is not)
    "rl.phase": (("--rl-state", "phase"), ("--rl-state", "position")),
    "rl.phase.tip": (("--rl-state", "phase"), ("--rl-state", "phase", "--no-rl-phase-tip")),
    "rl.phase.history": (("--rl-state", "phase", "--rl-phase-history"), ("--rl-state", "phase")),
    "rl.auto": ((), ("--rl-state", "phase")),
    "bc.mlp": (("--bc-styles", "fourier", "mlp"), ()),
    "bc.fourier": ((), ("--bc-styles", "mlp", "--rl-state", "position")),
    "bc.rbf": (("--bc-styles", "fourier", "rbf"), ()),
    "bc.phase": (("--rl-state", "phase"), ("--rl-state", "position")),
    "bc.repair": ((), ("--no-bc-repair",)),
    "register": ((), ("--no-reg",)),
    "eval.line.new_ground": ((), ("--eval-line-stop", "reward")),
    "eval.line.reward": (("--eval-line-stop", "reward"), ()),
    "eval.line.smooth": ((), ("--no-eval-line-smooth",)),
}
"""Every sub-config a run's options reach (:func:`kgrl.config.walk`): checked to be complete."""


def _option_paths() -> dict:
    """``{dest: dotted config path}`` of every section option of ``kgrl train``."""
    from kgrl.cli.run_options import section_classes
    from kgrl.config import PREFIXES, walk

    return {
        dest: f"{name}.{path}"
        for name, cls in section_classes().items()
        for dest, path, _, _ in walk(cls, PREFIXES[name])
    }


def _sub_of(path: str) -> str | None:
    """The innermost sub-config of :data:`SUBCONFIGS` holding ``path`` (or being it)."""
    hits = [k for k in SUBCONFIGS if path == k or path.startswith(k + ".")]
    return max(hits, key=len) if hits else None


def test_every_sub_config_is_tried():
    from kgrl.cli.run_options import section_classes
    from kgrl.config import _subs

    def subs(cls, pre):  # the sub-configs that may be absent (a plain nested one is always there)
        for name, (f, c) in _subs(cls).items():
            if "sub" in f.metadata:
                yield pre + name
            yield from subs(c, pre + name + ".")

    found = {"register"} | {p for name, cls in section_classes().items() for p in subs(cls, name + ".")}
    assert found == set(SUBCONFIGS)


def test_every_train_option_changes_the_recorded_config(tmp_path):
    p, tr = _train_parser()
    out = str(tmp_path / "run")
    paths = _option_paths()
    contexts = {(), ("--k-target", "stage"), ("--demo-profile", "offline")} | {on for on, _ in SUBCONFIGS.values()}
    base = {s: dataclasses.asdict(config_for(p.parse_args(["train", "--out", out, *s]), out, False)) for s in contexts}
    ignored, untested, refused_off, target_only, profile_only = [], [], set(), [], []
    for a in tr._actions:
        if not a.option_strings or a.dest in NOT_IN_CONFIG:
            continue
        tries = _candidates(a)
        if tries is None:
            untested.append(a.option_strings[0])
            continue
        sub = _sub_of(paths.get(a.dest, ""))
        state = (
            SUBCONFIGS[sub][0]
            if sub
            else ("--k-target", "stage")
            if a.dest in STAGE_ONLY
            else ("--demo-profile", "offline")
            if a.dest in OFFLINE_ONLY
            else ()
        )
        for words in tries:
            try:
                args = p.parse_args(["train", "--out", out, *state, *words])
                cfg = dataclasses.asdict(config_for(args, out, False))
            except (ConfigError, SystemExit):
                continue
            if cfg != base[state]:
                if a.dest in OFFLINE_ONLY | PAPER_ONLY:  # and with another profile it is refused
                    reader, other = ("'offline'", "online") if a.dest in OFFLINE_ONLY else ("'paper'", "online")
                    with pytest.raises(ConfigError, match=f"{a.option_strings[0]} is read by the {reader} profile"):
                        config_for(p.parse_args(["train", "--out", out, "--demo-profile", other, *words]), out, False)
                    profile_only.append(a.dest)
                elif a.dest in STAGE_ONLY | AHEAD_ONLY:  # and with the other target it is refused
                    other = [] if a.dest in STAGE_ONLY else ["--k-target", "stage"]
                    rule = "'stage'" if a.dest in STAGE_ONLY else "'ahead'"
                    with pytest.raises(ConfigError, match=f"{a.option_strings[0]} is read by the {rule} target"):
                        config_for(p.parse_args(["train", "--out", out, *other, *words]), out, False)
                    target_only.append(a.dest)
                elif sub and paths[a.dest] != sub:  # and where its sub-config is absent it is refused
                    off = SUBCONFIGS[sub][1]
                    with pytest.raises(ConfigError, match=f"^{a.option_strings[0]} is read only "):
                        config_for(p.parse_args(["train", "--out", out, *off, *words]), out, False)
                    refused_off.add(sub)
                break
        else:
            ignored.append(a.option_strings[0])
    assert not ignored, f"accepted and ignored (or no valid value found): {ignored}"
    assert untested == ["--demos"]
    assert refused_off == set(SUBCONFIGS) - {"register"} | {"register"}
    assert set(target_only) == STAGE_ONLY | AHEAD_ONLY
    assert set(profile_only) == OFFLINE_ONLY | PAPER_ONLY


@pytest.mark.parametrize("opt", ["--bc-styles", "--record-at", "--seed", "--quick"])
def test_help_shows_the_real_defaults(opt):
    from kgrl.experiments.run import RunConfig

    _, tr = _train_parser()
    a = next(x for x in tr._actions if opt in x.option_strings)
    d = RunConfig()
    want = {
        "--bc-styles": " ".join(d.bc_styles),
        "--record-at": " ".join(map(str, d.record_at)),
        "--seed": str(d.seed),
        "--quick": "20 iterations",
    }[opt]
    assert want in " ".join(a.help.split())


DRAW_SKIP = {  # acted on by the command itself, each tested where it acts
    "help": "",
    "policy": "test_robot_cli",
    "knowledge": "",
    "demos_mean": "",
    "path": "",
    "style": "test_robot_cli",
    "demos": "",
    "seed": "the knowledge policy's draws",
    "out": "",
    "no_progress": "",
    "steps": "test_evaluate",
    "full_episode": "test_evaluate",
    "closed_loop": "test_robot_loop",
    "disturb_kind": "test_robot_loop",
    "viewer": "test_robot_cli",
    "standard": "the task",
    "closed": "the task",
}


@pytest.mark.slow
def test_every_draw_option_changes_the_drawings_configs():
    pytest.importorskip("mujoco")
    import socket

    from kgrl.config import dataclass_from_args
    from robot.commands.cli import register
    from robot.commands.options import draw_config_from_args
    from robot.online.disturb import DisturbConfig
    from robot.online.loop import LoopConfig

    p, sub = _parser("draw", extra=[register])
    viewer = socket.socket()  # something listening where --connect points
    viewer.bind(("127.0.0.1", 0))
    viewer.listen()
    ALTERNATIVES["connect"] = f"rerun+http://127.0.0.1:{viewer.getsockname()[1]}/proxy"

    from kgrl.cli.common import build_task

    def recorded(args):
        return (
            dataclasses.asdict(draw_config_from_args(args)),
            build_task(args).config.to_dict(),
            dataclasses.asdict(dataclass_from_args(LoopConfig, args, prefix="loop_")),
            dataclasses.asdict(dataclass_from_args(DisturbConfig, args, prefix="disturb_")),
        )

    try:
        ignored = _walk(p, sub, ["draw", "--knowledge", "--out", "/tmp/x"], recorded, DRAW_SKIP)
    finally:
        viewer.close()
    assert not ignored, f"accepted and ignored: {ignored}"


def test_every_experiments_option_reaches_the_suite(monkeypatch):
    import kgrl.experiments.suite as suite

    p, sub = _parser("experiments")
    seen = {}

    def fake(out, sweep, backend, progress=False):
        from dataclasses import asdict

        seen.clear()
        seen.update(asdict(sweep), **asdict(backend), progress=progress, out=str(out))
        raise SystemExit(0)

    monkeypatch.setattr(suite, "run_suite", fake)

    def recorded(args):
        try:
            args.func(args)
        except SystemExit:
            pass
        return dict(seen)

    ALTERNATIVES.update(backend="ray")
    skip = {"help", "out", "address", "methods", "shapes", "demo_profiles", "backend"}
    ignored = _walk(p, sub, ["experiments", "--out", "/tmp/x"], recorded, skip)
    assert not ignored, f"accepted and ignored: {ignored}"
    for words, key, want in (
        (["--methods", "guided"], "methods", ["guided"]),
        (["--shapes", "heart"], "shapes", ("heart",)),
        (["--demo-profiles", "online"], "profiles", ("online",)),
        (["--backend", "ray", "--address", "h:1"], "address", "h:1"),
    ):
        assert recorded(p.parse_args(["experiments", "--out", "/tmp/x", *words]))[key] == want


def test_draw_policy_refuses_task_options(tmp_path, capsys):
    """A --policy run draws its own task: --task-* would be accepted and ignored."""
    pytest.importorskip("mujoco")
    from kgrl.cli import main

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text("{}")
    assert main(["draw", "--policy", str(run), "--task-cell", "3", "--out", str(tmp_path / "d")]) == 2
    assert "--task-cell: a --policy run draws the task it learned" in capsys.readouterr().err


DEPLOY_SKIP = {  # acted on by the command itself, each tested in test_robot_deploy
    "help": "",
    "draw_dir": "",
    "policy": "",
    "closed_loop": "",
    "style": "",
    "host": "",
    "dry_run": "",
    "yes": "the confirmation",
    "realtime": "libfranka's RealtimeConfig",
    "out": "",
    "no_rerun": "",
    "no_progress": "",
    "ink_height": "the measured ink",
}


def test_every_deploy_option_changes_its_configs():
    """`kgrl deploy --policy RUN --closed-loop --dry-run`: every DeployConfig, paper, pen,
    motion, IK and loop option reaches the configs the deploy runs with."""
    pytest.importorskip("mujoco")
    from kgrl.config import dataclass_from_args
    from robot.arm.execute import DeployConfig
    from robot.commands.cli import register
    from robot.commands.options import draw_config_from_args
    from robot.online.loop import LoopConfig

    p, sub = _parser("deploy", extra=[register])

    def recorded(args):
        return (
            dataclasses.asdict(dataclass_from_args(DeployConfig, args)),
            dataclasses.asdict(draw_config_from_args(args)),
            dataclasses.asdict(dataclass_from_args(LoopConfig, args, prefix="loop_")),
        )

    argv = ["deploy", "--policy", "/tmp/run", "--closed-loop", "--host", "127.0.0.1", "--dry-run"]
    ignored = _walk(p, sub, argv, recorded, DEPLOY_SKIP)
    assert not ignored, f"accepted and ignored: {ignored}"
