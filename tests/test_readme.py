"""The README, the design notes and the lab notebook name only paths, modules, pictures and
sections that exist; the README stays short enough to read."""

import importlib
import pathlib
import re
import unicodedata

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
DOCS = ("README.md", "docs/design.md", "docs/experiments.md")
README_MAX_LINES = 350


def _tokens(doc: str) -> list[str]:
    return re.findall(r"`([^`\s]+)`", (ROOT / doc).read_text())


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for name in parts[i:]:
            if not hasattr(obj, name):
                return False
            obj = getattr(obj, name)
        return True
    return False


@pytest.mark.parametrize("doc", DOCS)
def test_every_path_named_exists(doc):
    paths = [
        t.split(":")[0]
        for t in _tokens(doc)
        if re.match(r"^(kgrl|robot|scripts|tests|assets|docs)/[\w./-]*$", t) and not re.search(r"-v\d+$", t)
    ]  # an env id, kgrl/FlowerDraw-v0
    assert len(paths) > 5
    missing = [p for p in paths if not (ROOT / p).exists()]
    assert not missing, missing


@pytest.mark.parametrize("doc", DOCS)
def test_every_module_named_imports(doc):
    names = [
        t.rstrip("()") for t in _tokens(doc) if re.match(r"^(kgrl|robot)\.[\w.]+(\(\))?$", t) and t != "kgrl.commands"
    ]  # the entry-point group, not a module
    assert len(names) >= 3
    missing = [n for n in names if not _resolves(n)]
    assert not missing, missing


@pytest.mark.parametrize("doc", DOCS)
def test_every_picture_shown_exists(doc):
    base = (ROOT / doc).parent
    pictures = re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", (ROOT / doc).read_text())
    missing = [p for p in pictures if not (base / p).exists()]
    assert not missing, missing


def _anchors(doc: str) -> set[str]:
    """The anchors of ``doc``'s headings, slugged as GitHub does: lower case, letters, digits,
    spaces, hyphens and underscores kept, spaces turned into hyphens, a repeat suffixed -1, -2."""
    seen: dict[str, int] = {}
    out = set()
    for title in re.findall(r"^#{1,6} (.+)$", (ROOT / doc).read_text(), re.M):
        slug = "".join(c for c in title.strip().lower() if c in " -_" or unicodedata.category(c)[0] in "LN")
        slug = slug.replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


@pytest.mark.parametrize("doc", DOCS)
def test_every_link_to_a_section_finds_its_heading(doc):
    """A link ``[text](#anchor)`` or ``[text](other.md#anchor)`` names a heading that exists:
    renaming a section without its links (the notebook's contents, the README's pointers) fails."""
    base = (ROOT / doc).parent
    links = re.findall(r"\]\(([^)\s]*)#([^)\s]+)\)", (ROOT / doc).read_text())
    assert links or doc == "docs/design.md"
    missing = []
    for target, anchor in links:
        file = (base / target).resolve().relative_to(ROOT).as_posix() if target else doc
        if anchor not in _anchors(file):
            missing.append(f"{target}#{anchor}")
    assert not missing, missing


def test_the_readme_is_short():
    """The README is what a user reads in ten minutes; measurements go to docs/experiments.md."""
    n = len((ROOT / "README.md").read_text().splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines (at most {README_MAX_LINES})"
