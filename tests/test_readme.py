"""The README names only paths and modules that exist."""

import importlib
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parent.parent
TEXT = (ROOT / "README.md").read_text()
TOKENS = re.findall(r"`([^`\s]+)`", TEXT)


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


def test_every_path_the_readme_names_exists():
    paths = [t.split(":")[0] for t in TOKENS
             if re.match(r"^(kgrl|robot|scripts|tests|assets)/[\w./-]*$", t)
             and not re.search(r"-v\d+$", t)]  # an env id, kgrl/FlowerDraw-v0
    assert len(paths) > 20
    missing = [p for p in paths if not (ROOT / p).exists()]
    assert not missing, missing


def test_every_module_the_readme_names_imports():
    names = [t.rstrip("()") for t in TOKENS if re.match(r"^(kgrl|robot)\.[\w.]+(\(\))?$", t)
             and t != "kgrl.commands"]  # the entry-point group, not a module
    assert len(names) >= 3
    missing = [n for n in names if not _resolves(n)]
    assert not missing, missing
