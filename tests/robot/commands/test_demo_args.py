"""What ``kgrl demo`` learns with: quick as a demo, at the default setting for a recording."""

from kgrl.cli import make_parser
from robot.commands.options import demo_run_args


def _args(*words):
    return make_parser().parse_args(["demo", "--out", "o", *words])


def test_a_demo_is_quick_and_a_recording_is_learned_at_the_default_setting():
    """``kgrl demo``: quick unless --full; ``--from RECORDING`` (a drawing going to paper): the
    default setting unless --quick. The given namespace is left as it was. Red if --from is
    learned at the quick setting (20 iterations) or --quick is lost."""
    plain = _args()
    assert demo_run_args(plain).quick and not demo_run_args(_args("--full")).quick
    rec = _args("--from", "my_sig")
    assert not demo_run_args(rec).quick and demo_run_args(_args("--from", "my_sig", "--quick")).quick
    assert demo_run_args(rec).method == "guided"
    assert vars(rec) == vars(_args("--from", "my_sig"))  # unchanged
