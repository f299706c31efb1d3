"""The README and the lab notebook (docs/experiments.md) name only paths and modules that exist."""

import importlib
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
DOCS = ("README.md", "docs/experiments.md")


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
