"""The library's messages (kgrl.messages): standard logging, silent until a handler listens;
the ``kgrl`` command prints them as plain lines on standard output."""

import logging

from kgrl.messages import printed, quiet

log = logging.getLogger("kgrl.experiments.some_module")


def test_messages_are_silent_without_a_handler(capsys):
    log.info("nobody hears this")
    assert capsys.readouterr() == ("", "")


def test_printed_shows_each_message_as_a_plain_line_and_is_removed_after(capsys):
    with printed():
        log.info("state 'position' (γ1 0.97): 100% of it")
        log.debug("not at INFO")
    log.info("after the block")
    assert capsys.readouterr().out == "state 'position' (γ1 0.97): 100% of it\n"
    assert logging.getLogger("kgrl").handlers == []


def test_quiet_drops_a_loggers_messages_within_its_block(capsys):
    with printed():
        with quiet("kgrl"):
            log.info("a suite job's own line")
            log.warning("a warning still comes through")
        log.info("the suite's line")
    out, err = capsys.readouterr()
    assert out == "the suite's line\n"
    assert err == "kgrl: warning: a warning still comes through\n"


def test_the_command_prints_the_librarys_messages(capsys, monkeypatch):
    from kgrl.cli import main

    def register(sub, parent):
        p = sub.add_parser("say")
        p.set_defaults(func=lambda args: log.info("from the library") or 0)

    assert main(["say"], extra=[register]) == 0
    assert capsys.readouterr().out == "from the library\n"
