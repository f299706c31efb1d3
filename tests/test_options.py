"""No option accepted and ignored: every option of `kgrl train`, set to a valid non-default
value, changes the run's recorded config (``config.json``)."""

import argparse
import dataclasses

import pytest

from kgrl.cli import make_parser
from kgrl.cli.train import config_for
from kgrl.errors import ConfigError

ALTERNATIVES = {  # a valid non-default value of each string option
    "standard": "heart", "method": "naive", "demo_profile": "online", "rl_bootstrap": "paper",
    "rl_q_target": "current", "rl_state": "phase", "k_stage_rule": "nearest", "k_closed": "yes",
    "bc_optimizer": "adam",
}
NOT_IN_CONFIG = {  # options that act on the command, not on what the run computes
    "help": "prints help", "out": "the run folder", "resume": "continues a run",
    "no_progress": "the progress bar",
}


def _train_parser():
    p = make_parser(extra=[])
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return p, sub.choices["train"]


def _candidates(a: argparse.Action):
    """Command-line words that set ``a`` to a valid non-default value (tried in order)."""
    flag = a.option_strings[0]
    if isinstance(a, argparse.BooleanOptionalAction):
        return [[flag], [f"--no-{flag[2:]}"]]
    if isinstance(a, (argparse._StoreTrueAction,)):
        return [[flag]]
    if a.dest in ALTERNATIVES:
        return [[flag, ALTERNATIVES[a.dest]]]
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


def test_every_train_option_changes_the_recorded_config(tmp_path):
    p, tr = _train_parser()
    out = str(tmp_path / "run")
    base = dataclasses.asdict(config_for(p.parse_args(["train", "--out", out]), out, False))
    ignored, untested = [], []
    for a in tr._actions:
        if not a.option_strings or a.dest in NOT_IN_CONFIG:
            continue
        tries = _candidates(a)
        if tries is None:
            untested.append(a.option_strings[0])
            continue
        for words in tries:
            try:
                args = p.parse_args(["train", "--out", out, *words])
                cfg = dataclasses.asdict(config_for(args, out, False))
            except (ConfigError, SystemExit):
                continue
            if cfg != base:
                break
        else:
            ignored.append(a.option_strings[0])
    assert not ignored, f"accepted and ignored (or no valid value found): {ignored}"
    assert untested == ["--demos"]


@pytest.mark.parametrize("opt", ["--bc-styles", "--record-at", "--seed", "--quick"])
def test_help_shows_the_real_defaults(opt):
    from kgrl.experiments.run import RunConfig

    _, tr = _train_parser()
    a = next(x for x in tr._actions if opt in x.option_strings)
    d = RunConfig()
    want = {"--bc-styles": " ".join(d.bc_styles), "--record-at": " ".join(map(str, d.record_at)),
            "--seed": str(d.seed), "--quick": "20 iterations"}[opt]
    assert want in " ".join(a.help.split())
