"""``kgrl record``: a drawing page in the browser records demonstrations for ``kgrl train``."""

from __future__ import annotations

import sys

from kgrl.cli.common import nonneg_int, out_folder, positive_int


def cmd_record(args) -> int:
    import time

    from kgrl.config import PREFIXES, dataclass_from_args
    from kgrl.errors import ConfigError
    from kgrl.record.server import RecordServer
    from kgrl.record.session import RecordSession
    from kgrl.task import TaskConfig

    cfg = dataclass_from_args(TaskConfig, args, prefix=PREFIXES["task"])
    if args.new_standard and args.standard is not None:
        raise ConfigError("--new-standard records the stroke itself: give it or --standard, not both")
    if args.port > 65535:
        raise ConfigError(f"--port must be in 0..65535, got {args.port}")
    if args.new_standard:
        points, name = None, ""
    else:
        from kgrl.task.shapes import standard

        std = standard(args.standard or "flower", cfg, args.closed)
        points, name = std.points, args.standard or "flower"
    session = RecordSession(args.out, points, name, args.n, args.append, cfg)
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"kgrl record: warning: listening on {args.host}: other machines can reach the page", file=sys.stderr)
    with RecordServer(session, args.host, args.port) as url:
        print(
            f"kgrl record: the drawing page is at {url} — draw {args.n} demonstration(s); "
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
            s = session.state()
            print(
                f"kgrl record: stopped with {s['count']} demonstration(s) in {args.out}"
                + (f"; train on them: {s['train']}" if s["count"] >= 2 else ""),
                flush=True,
            )
    return 0


def register(sub, task_parent) -> None:
    p = sub.add_parser(
        "record",
        parents=[task_parent],
        help="record demonstrations by drawing in a browser page",
        description="Serves a drawing page on this machine and opens it in the browser: "
        "draw the stroke N times over its faint image (mouse, pen or touch); each "
        "demonstration is saved as it is drawn (demo_XXX.csv: x,y,t,pressure) with "
        "record.json, ready for `kgrl train --demos OUT`.",
    )
    p.add_argument("--out", type=out_folder, required=True, help="folder of the demonstrations")
    p.add_argument("--n", type=positive_int, default=10, help="demonstrations to record (default %(default)s)")
    p.add_argument("--port", type=nonneg_int, default=0, help="port of the page (default %(default)s: a free one)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--no-browser", action="store_true", help="print the page's address, open nothing")
    p.add_argument(
        "--new-standard",
        action="store_true",
        help="draw the stroke to learn first (saved as standard.csv), then its demonstrations",
    )
    p.add_argument(
        "--append",
        action="store_true",
        help="add to the demonstrations already in --out (else such a folder is refused)",
    )
    p.set_defaults(func=cmd_record)


__all__ = ["register", "cmd_record"]
