"""``kgrl record``: a drawing page in the browser records demonstrations for ``kgrl train``:
of one stroke (``--standard``, ``--new-standard``) or of a whole drawing (``--drawing``,
``--new-drawing``)."""

from __future__ import annotations

import sys

from kgrl.cli.common import nonneg_int, out_folder, positive_int


def _session(args):
    """The session the options ask for: one stroke's or a drawing's."""
    from kgrl.config import PREFIXES, dataclass_from_args
    from kgrl.errors import ConfigError
    from kgrl.task import TaskConfig

    cfg = dataclass_from_args(TaskConfig, args, prefix=PREFIXES["task"])
    drawing = args.drawing is not None or args.new_drawing
    if drawing and (args.standard is not None or args.new_standard or args.closed is not None):
        raise ConfigError("--drawing/--new-drawing record a drawing: give no --standard, --new-standard or --closed")
    if args.drawing is not None and args.new_drawing:
        raise ConfigError("--new-drawing draws the drawing itself: give it or --drawing, not both")
    if args.new_standard and args.standard is not None:
        raise ConfigError("--new-standard records the stroke itself: give it or --standard, not both")
    if drawing:
        from kgrl.record.assign import AssignConfig
        from kgrl.record.drawing import DrawingSession
        from kgrl.task.drawing import DrawingConfig, drawing_path, read_drawing

        dcfg = dataclass_from_args(DrawingConfig, args, prefix="drawing_")
        acfg = dataclass_from_args(AssignConfig, args, prefix="assign_")
        if not args.new_drawing and not str(args.drawing).strip():
            raise ConfigError("--drawing '': name an SVG file, a shipped drawing or a folder of stroke CSVs")
        template = None if args.new_drawing else read_drawing(args.drawing, cfg, dcfg)
        source = "" if args.new_drawing else str(drawing_path(args.drawing))
        session = DrawingSession(args.out, template, source, args.n or 5, args.append, cfg, dcfg, acfg)
        if args.learn is not None:
            from kgrl.record.learn import Learner

            session.learner = Learner(args.out, args.learn)
        return session
    if args.learn is not None:
        raise ConfigError("--learn learns a drawing from its page: record one with --drawing or --new-drawing")
    from kgrl.record.session import RecordSession

    if args.new_standard:
        points, name = None, ""
    else:
        from kgrl.task.shapes import standard

        std = standard(args.standard or "flower", cfg, args.closed)
        points, name = std.points, args.standard or "flower"
    return RecordSession(args.out, points, name, args.n or 10, args.append, cfg)


def cmd_record(args) -> int:
    import time

    from kgrl.errors import ConfigError
    from kgrl.record.server import RecordServer

    if args.port > 65535:
        raise ConfigError(f"--port must be in 0..65535, got {args.port}")
    session = _session(args)
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"kgrl record: warning: listening on {args.host}: other machines can reach the page", file=sys.stderr)
    what = "drawing" if getattr(session, "page", "") == "drawing.html" else "stroke"
    with RecordServer(session, args.host, args.port) as url:
        print(
            f"kgrl record: the drawing page is at {url} — draw {session.n} demonstration(s) of the {what}; "
            f"they are saved in {args.out} as you draw. Ctrl-C stops the server.",
            flush=True,
        )
        if not args.no_browser:
            import webbrowser

            if not webbrowser.open(url):
                print("kgrl record: no browser found here: open the address above", flush=True)
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            print(f"kgrl record: {session.summary()}", flush=True)
        finally:
            if getattr(session, "learner", None) is not None:
                session.learner.stop()  # a learn still running goes with the server
    return 0


def register(sub, task_parent) -> None:
    from kgrl.config import add_dataclass_args
    from kgrl.record.assign import AssignConfig
    from kgrl.task.drawing import DrawingConfig, examples

    p = sub.add_parser(
        "record",
        parents=[task_parent],
        help="record demonstrations by drawing in a browser page",
        description="Serves a drawing page on this machine and opens it in the browser: "
        "draw the stroke N times over its faint image (mouse, pen or touch); each "
        "demonstration is saved as it is drawn (demo_XXX.csv: x,y,t,pressure) with "
        "record.json, ready for `kgrl train --demos OUT`. With --drawing or --new-drawing, "
        "each demonstration is the whole drawing (one stroke per pen lift, in any order), "
        "ready for `kgrl demo --from OUT` (learn, draw, deploy) or `kgrl train --drawing OUT`.",
    )
    p.add_argument("--out", type=out_folder, required=True, help="folder of the demonstrations")
    p.add_argument("--n", type=positive_int, default=None, help="demonstrations to record (default 10; of a drawing 5)")
    p.add_argument("--port", type=nonneg_int, default=0, help="port of the page (default %(default)s: a free one)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--no-browser", action="store_true", help="print the page's address, open nothing")
    p.add_argument(
        "--new-standard",
        action="store_true",
        help="draw the stroke to learn first (saved as standard/standard.csv), then its demonstrations",
    )
    p.add_argument(
        "--drawing",
        default=None,
        metavar="TEMPLATE",
        help="record a whole drawing: an SVG file, a shipped drawing "
        f"({', '.join(examples())}) or a folder of stroke CSVs; each demonstration is drawn "
        "whole, its strokes shown faintly",
    )
    p.add_argument(
        "--new-drawing",
        action="store_true",
        help="record a whole drawing, drawn first on the page (its strokes, then Done)",
    )
    p.add_argument(
        "--append",
        action="store_true",
        help="add to the demonstrations already in --out (else such a folder is refused)",
    )
    p.add_argument(
        "--learn",
        type=out_folder,
        default=None,
        metavar="RUN",
        help="with --drawing/--new-drawing: the page offers to learn and draw the drawing once it is "
        "recorded (`kgrl demo --from OUT --out RUN --no-video`), showing its progress and the "
        "simulated arm's drawing; a second learn goes to RUN-2, ...",
    )
    add_dataclass_args(p, DrawingConfig, prefix="drawing_")
    add_dataclass_args(p, AssignConfig, prefix="assign_")
    p.set_defaults(func=cmd_record)


__all__ = ["register", "cmd_record"]
