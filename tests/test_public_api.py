import importlib
import pathlib

import pytest


def _modules() -> list[str]:
    """Every module of kgrl/ and robot/, found on disk (not a hand-kept list)."""
    import pathlib

    root = pathlib.Path(__file__).resolve().parent.parent
    out = []
    for top in ("kgrl", "robot"):
        for f in sorted((root / top).rglob("*.py")):
            parts = list(f.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__main__":
                continue  # running it is the command, not an import
            out.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


MODULES = _modules()


def test_the_module_list_is_complete():
    assert {"kgrl.knowledge.phase", "kgrl.learn.kernels", "robot.commands.deploy"} <= set(MODULES)
    assert len(MODULES) > 60


@pytest.mark.parametrize("name", MODULES)
def test_all_names_resolve(name):
    mod = importlib.import_module(name)
    for n in getattr(mod, "__all__", []):
        assert hasattr(mod, n), f"{name}.__all__ names missing {n}"


def test_kgrl_never_imports_robot():
    import pathlib
    import re

    root = pathlib.Path(__file__).resolve().parent.parent / "kgrl"
    for f in root.rglob("*.py"):
        assert not re.search(r"^\s*(from|import) robot", f.read_text(), re.M), f


def _imports(path, module):
    """Modules of kgrl/robot that ``path`` imports (top level and inside functions)."""
    import ast

    pkg = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(pkg.split(".")[: len(pkg.split(".")) - node.level + 1] + ([base] if base else []))
            out.add(base)
            out |= {f"{base}.{a.name}" for a in node.names}
    return {m for m in out if m.split(".")[0] in ("kgrl", "robot")}


def test_no_import_cycles():
    """The module graph (package ``__init__`` → submodule edges included) is acyclic."""
    import pathlib

    root = pathlib.Path(__file__).resolve().parent.parent
    files = {}
    for top in ("kgrl", "robot"):
        for f in (root / top).rglob("*.py"):
            rel = f.relative_to(root).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            files[".".join(parts)] = f
    graph = {
        m: {
            i for i in _imports(f, m) if i in files and i != m and not m.startswith(i + ".")
        }  # a submodule needs its package: no edge
        for m, f in files.items()
    }
    state: dict = {}

    def visit(m, stack):
        state[m] = 1
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(n) :] + [n]))
            if n not in state:
                visit(n, stack + [n])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])


def test_pyproject_lists_every_package():
    """pyproject.toml lists its packages and data folders (robot.assets is the top-level assets/
    folder): a new subpackage left out of the list would be missing from the wheel, a data
    folder left out draws setuptools' "absent from packages" warning."""
    import pathlib
    import tomllib

    root = pathlib.Path(__file__).resolve().parent.parent
    listed = set(tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    on_disk = {
        ".".join(f.parent.relative_to(root).parts)
        for top in ("kgrl", "robot")
        for f in (root / top).rglob("*")
        if f.is_file() and "__pycache__" not in f.parts and (f.name == "__init__.py" or f.suffix != ".py")
    }
    assert listed == on_disk | {"robot.assets"}
    assert (root / "assets" / "scene.xml").exists()


def test_tests_mirror_the_packages():
    """tests/kgrl/... and tests/robot/... follow the packages: every test folder is a package."""
    root = pathlib.Path(__file__).resolve().parent.parent
    fixtures = root / "tests" / "fixtures"  # stored files the tests read (old configs), no code
    dirs = [
        d
        for d in (root / "tests").rglob("*")
        if d.is_dir() and d.name != "__pycache__" and d != fixtures and fixtures not in d.parents
    ]
    assert dirs, "no test folders"
    stray = [
        str(d.relative_to(root / "tests"))
        for d in dirs
        if not (root / d.relative_to(root / "tests") / "__init__.py").is_file()
    ]
    assert not stray, f"test folders with no package of the same path: {stray}"
    loose = [f.name for f in (root / "tests").glob("test_*.py")]
    # the whole-repo tests: the API, the README, scripts/ (no package), the tests' own child helper
    assert sorted(loose) == ["test_child.py", "test_public_api.py", "test_readme.py", "test_scripts.py"], loose
