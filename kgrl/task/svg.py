"""What of an SVG file is drawn, read with bounded work.

:func:`drawn_shapes` reads an SVG in two steps:

1. One streaming pass (ElementTree's pull parser) refuses, before anything else is parsed,
   a file larger than :data:`MAX_BYTES`, one that is not SVG (its root element is not ``<svg>``) or that asks for unbounded
   work: more than :data:`MAX_ELEMENTS` elements or :data:`MAX_PATH_DATA` characters of path
   data (``d``, ``points``) — each ``<use>`` counted as the copy it makes, so nested
   ``<use>`` cannot multiply them unseen — nesting deeper than :data:`MAX_DEPTH`, or a
   ``<use>`` that copies itself. The pass stops at the first element over a bound, so a
   50 MB file of 880,000 paths is refused after reading its first elements.
2. Containers that are never drawn where they stand (``<symbol>``, ``<marker>``, ``<mask>``,
   ``<clipPath>``, ``<pattern>``, ``<metadata>``: :data:`NEVER_DRAWN`) move into one
   ``<defs>``, and svgelements parses the document: it draws a symbol's shapes only where a
   ``<use>`` places them, applies every ``transform`` and the ``viewBox``, and leaves out what
   ``display: none`` hides (as an attribute, in ``style``, from a CSS class, inherited from
   a group). Shapes whose ``visibility`` is ``hidden`` or ``collapse`` (inherited too, and
   overridden by a child's ``visible``, as a viewer does) are left out here.
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
from pathlib import Path

from kgrl.errors import DemoFileError

MAX_BYTES = 20_000_000
"""Largest SVG drawing file, bytes."""
MAX_ELEMENTS = 10_000
"""Most elements an SVG drawing may have, each ``<use>`` counted as what it copies (a
drawing has at most 50 strokes; parsing is about 10 µs an element)."""
MAX_PATH_DATA = 1_000_000
"""Most characters of path data (``d``, ``points``) an SVG drawing may have, counted through
``<use>`` (svgelements parses about 2 MB of it a second, and samples every segment)."""
MAX_DEPTH = 100
"""Deepest nesting of elements (through ``<use>``) an SVG drawing may have."""
SVG_NS = "http://www.w3.org/2000/svg"
XLINK_HREF = "{http://www.w3.org/1999/xlink}href"
NEVER_DRAWN = ("symbol", "marker", "mask", "clipPath", "pattern", "metadata")
"""Containers whose content is drawn only where it is referenced (``<use>`` for a symbol),
never where it stands."""
HIDDEN = ("hidden", "collapse")
"""``visibility`` values that hide a shape."""


def _local(tag) -> str:
    """``{ns}name`` → ``name`` (a comment or processing instruction has no name)."""
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def _events(path: Path):
    """``(event, element)`` pairs of the file, read in 1 MB chunks (expat rescans a token
    that spans chunks: at iterparse's 16 KB, one 14 MB attribute takes 5 s)."""
    parser = ET.XMLPullParser(events=("start", "end"))
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            parser.feed(chunk)
            yield from parser.read_events()
    parser.close()
    yield from parser.read_events()


def _stream(path: Path) -> ET.Element:
    """The file's element tree, streamed; refused at the first element over a bound."""
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise DemoFileError(
            f"{path}: {size / 1e6:,.1f} MB, more than the {MAX_BYTES / 1e6:g} MB an SVG drawing may "
            "have (a drawing has at most 50 strokes)"
        )
    n = chars = depth = 0
    root = None
    try:
        for event, el in _events(path):
            if event == "end":
                depth -= 1
                continue
            if root is None:
                root = el
                if el.tag not in ("svg", f"{{{SVG_NS}}}svg"):
                    shown = el.tag if _local(el.tag) == "svg" else _local(el.tag)  # an svg of another namespace
                    raise DemoFileError(f"{path}: not an SVG file (its root element is <{shown}>, not <svg>)")
            n, depth = n + 1, depth + 1
            chars += len(el.get("d", "")) + len(el.get("points", ""))
            _bound(path, n, chars, depth, "")
    except ET.ParseError as exc:
        raise DemoFileError(f"{path}: not a valid SVG file (malformed XML: {exc})") from None
    if root is None:
        raise DemoFileError(f"{path}: not an SVG file (no elements)")
    return root


def _bound(path: Path, n: int, chars: int, depth: int, how: str) -> None:
    """Refuse a file whose elements, path data or nesting exceed the bounds."""
    if n > MAX_ELEMENTS:
        raise DemoFileError(
            f"{path}: more than {MAX_ELEMENTS:,} elements{how} (a drawing has at most 50 "
            "strokes); simplify it or keep only the strokes to draw"
        )
    if chars > MAX_PATH_DATA:
        raise DemoFileError(
            f"{path}: more than {MAX_PATH_DATA:,} characters of path data{how} (a drawing has "
            "at most 50 strokes); simplify its paths (e.g. Inkscape: Path > Simplify)"
        )
    if depth > MAX_DEPTH:
        raise DemoFileError(f"{path}: elements nested more than {MAX_DEPTH} deep{how}")


def _href(el: ET.Element) -> str | None:
    ref = el.get("href") or el.get(XLINK_HREF)
    return ref[1:] if ref and ref.startswith("#") else None


def _expanded(path: Path, root: ET.Element) -> None:
    """Refuse a document whose ``<use>`` copies exceed the bounds, or copy themselves.

    Each element's size (elements, path characters, depth) counts its children and, for a
    ``<use>``, the element it copies: one post-order walk with memos, so a chain of ``<use>``
    that doubles at each step is counted in time linear in the file."""
    ids = {el.get("id"): el for el in root.iter() if el.get("id")}

    def edges(el):
        ref = _href(el) if _local(el.tag) == "use" else None
        return [*el, *([ids[ref]] if ref in ids else [])]

    size: dict[int, tuple[int, int, int]] = {}
    open_: set[int] = set()
    stack = [(root, False)]
    while stack:
        el, done = stack.pop()
        if done:
            kids = [size[id(k)] for k in edges(el)]
            own = len(el.get("d", "")) + len(el.get("points", ""))
            size[id(el)] = (
                1 + sum(k[0] for k in kids),
                own + sum(k[1] for k in kids),
                1 + max((k[2] for k in kids), default=0),
            )
            open_.discard(id(el))
            continue
        if id(el) in size:
            continue
        if id(el) in open_:  # reached again from inside itself
            raise DemoFileError(f"{path}: a <use> copies an element that contains it ({el.get('id') or el.tag})")
        open_.add(id(el))
        stack.append((el, True))
        stack.extend((k, False) for k in edges(el) if id(k) not in size)
    _bound(path, *size[id(root)], " once its <use> copies are made")


def _defs_for_never_drawn(root: ET.Element) -> None:
    """Move every :data:`NEVER_DRAWN` container (outside ``<defs>``) into one ``<defs>``:
    svgelements then draws its shapes only where a ``<use>`` copies them."""
    moves, stack = [], [(root, False)]
    while stack:
        el, inside = stack.pop()
        for child in el:
            name = _local(child.tag)
            if not inside and name in NEVER_DRAWN:
                moves.append((el, child))
            stack.append((child, inside or name in NEVER_DRAWN or name == "defs"))
    if moves:
        ns = root.tag[: -len("svg")]
        defs = ET.Element(f"{ns}defs")
        root.insert(0, defs)
        for parent, child in moves:
            parent.remove(child)
            defs.append(child)


def drawn_shapes(path: str | Path) -> list[tuple[int, object]]:
    """``[(k, shape)]``: the svgelements shapes a viewer would draw from the SVG file ``path``
    (see the module docstring), in document order, with their index among the parsed
    elements; ``<text>`` and ``<image>`` elements among them too (the caller refuses those:
    they have no strokes)."""
    import svgelements as se

    path = Path(path)
    root = _stream(path)
    _expanded(path, root)
    _defs_for_never_drawn(root)
    try:
        svg = se.SVG.parse(io.BytesIO(ET.tostring(root)), reify=True)
        elements = list(svg.elements())
    except Exception as exc:  # svgelements raises assorted errors on odd input
        raise DemoFileError(f"{path}: cannot read the SVG ({type(exc).__name__}: {exc})") from None
    return [
        (k, e)
        for k, e in enumerate(elements)
        if isinstance(e, se.Shape | se.Text | se.Image)
        and str(e.values.get("visibility", "visible")).strip().lower() not in HIDDEN
    ]


__all__ = ["drawn_shapes", "MAX_ELEMENTS", "MAX_PATH_DATA", "MAX_DEPTH", "NEVER_DRAWN"]
