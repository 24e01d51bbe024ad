"""The package layout: imports run one way (cli -> pipelines -> library) with no circle anywhere.

Every import statement counts, at the top of a module or inside a function, under ``TYPE_CHECKING`` or not, and so
does the package ``__init__`` that importing a submodule runs first. A circle tied by a late import still means two
modules that cannot be read, or loaded, one without the other.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# where each installed package's source lives in the repository (cli/ and pipelines/ sit at the top)
SOURCES = {
    "sgmos_tools": ROOT / "sgmos_tools",
    "sgmos_tools.cli": ROOT / "cli",
    "sgmos_tools.pipelines": ROOT / "pipelines",
}


def project_modules() -> dict[str, tuple[Path, bool]]:
    """Dotted name -> (file, is a package) for every module of the three source folders."""
    out: dict[str, tuple[Path, bool]] = {}
    for pkg, folder in SOURCES.items():
        for path in sorted(folder.rglob("*.py")):
            rel = path.relative_to(folder)
            if pkg == "sgmos_tools" and rel.parts[0] in ("cli", "pipelines"):
                continue  # the links to the top-level folders, read from there
            parts = [pkg, *rel.with_suffix("").parts]
            is_pkg = parts[-1] == "__init__"
            out[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return out


def _ancestors(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def import_graph(modules: Mapping[str, tuple[Path, bool]]) -> dict[str, set[str]]:
    """Module -> the project modules its import statements load (and the packages above them that run first)."""
    graph: dict[str, set[str]] = {}
    for name, (path, is_pkg) in modules.items():
        package = name.split(".") if is_pkg else name.split(".")[:-1]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = package[: len(package) - node.level + 1] if node.level else []
                target = ".".join([*base, *([node.module] if node.module else [])])
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    found.add(sub if sub in modules else target)
        mine = {name, *_ancestors(name)}
        edges = set()
        for target in found:
            if target not in modules:
                continue
            edges.update(m for m in (target, *_ancestors(target)) if m in modules and m not in mine)
        graph[name] = edges
    return graph


def find_cycle(graph: Mapping[str, Iterable[str]]) -> list[str] | None:
    """One circle of ``graph`` as [a, b, ..., a], or None (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    for start in sorted(graph):
        if state.get(start):
            continue
        path, stack = [start], [iter(sorted(graph[start]))]
        state[start] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(sorted(graph.get(nxt, ()))))
    return None


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph(project_modules())


def test_the_walk_sees_every_kind_of_import(tmp_path: Path) -> None:
    """Late, TYPE_CHECKING, relative and package imports all make edges, and a circle through them is found."""
    pkg = tmp_path / "sgmos_tools"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from .b import B\n")
    (pkg / "a.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .sub import c\n")
    (pkg / "sub" / "b.py").write_text("B = 1\n")
    (pkg / "sub" / "c.py").write_text("def f():\n    from .. import a\n")
    mods = {
        "sgmos_tools": (pkg / "__init__.py", True),
        "sgmos_tools.a": (pkg / "a.py", False),
        "sgmos_tools.sub": (pkg / "sub" / "__init__.py", True),
        "sgmos_tools.sub.b": (pkg / "sub" / "b.py", False),
        "sgmos_tools.sub.c": (pkg / "sub" / "c.py", False),
    }
    g = import_graph(mods)
    assert g["sgmos_tools.a"] == {"sgmos_tools.sub", "sgmos_tools.sub.c"}
    assert g["sgmos_tools.sub"] == {"sgmos_tools.sub.b"}
    assert g["sgmos_tools.sub.c"] == {"sgmos_tools.a"}
    assert find_cycle(g) == ["sgmos_tools.a", "sgmos_tools.sub.c", "sgmos_tools.a"]
    del g["sgmos_tools.sub.c"]
    assert find_cycle(g) is None


def test_the_walk_covers_the_three_folders(graph: dict[str, set[str]]) -> None:
    assert {"sgmos_tools.cli.main", "sgmos_tools.pipelines.segment", "sgmos_tools.store.reader"} <= set(graph)
    assert "sgmos_tools.pipelines.segment" in graph["sgmos_tools.cli.segment"]
    assert len(graph) > 150


def test_no_import_circle(graph: dict[str, set[str]]) -> None:
    cycle = find_cycle(graph)
    assert cycle is None, "import circle: " + " -> ".join(cycle or [])


def floor(name: str) -> int:
    """2 for the command line, 1 for the pipelines, 0 for the library: imports may only go down."""
    for level, front in ((2, "sgmos_tools.cli"), (1, "sgmos_tools.pipelines")):
        if name == front or name.startswith(front + "."):
            return level
    return 0


def test_imports_run_one_way(graph: dict[str, set[str]]) -> None:
    """The library never imports the command line or the pipelines; pipelines never import the command line."""
    wrong = sorted(f"{a} -> {b}" for a, edges in graph.items() for b in edges if floor(b) > floor(a))
    assert not wrong, "imports against the floors: " + ", ".join(wrong)
    assert floor("sgmos_tools.cli.main") == 2 and floor("sgmos_tools.pipelines") == 1
    assert floor("sgmos_tools.client") == 0  # a prefix of the name is not the package


def test_every_package_says_what_lives_there() -> None:
    """Each package's ``__init__`` opens with a docstring (what lives there, in a line or two)."""
    missing = [
        str(path.relative_to(ROOT))
        for name, (path, is_pkg) in project_modules().items()
        if is_pkg and not ast.get_docstring(ast.parse(path.read_text()))
    ]
    assert not missing, f"packages without a docstring: {missing}"


def test_the_tests_import_this_checkout() -> None:
    """The library, the command line and the pipelines all come from this repository, whatever else is installed:
    sgmos_tools/cli and sgmos_tools/pipelines are links to the top-level folders, found before any installed copy."""
    import sgmos_tools
    import sgmos_tools.cli.main
    import sgmos_tools.pipelines.segment

    assert Path(sgmos_tools.__file__).resolve() == ROOT / "sgmos_tools" / "__init__.py"
    assert Path(sgmos_tools.cli.main.__file__).resolve() == ROOT / "cli" / "main.py"
    assert Path(sgmos_tools.pipelines.segment.__file__).resolve() == ROOT / "pipelines" / "segment.py"
    for name in ("cli", "pipelines"):
        link = ROOT / "sgmos_tools" / name
        assert link.is_symlink() and link.resolve() == ROOT / name


def test_subprocesses_import_this_checkout(tmp_path: Path) -> None:
    """A CLI run in a fresh interpreter started elsewhere still loads this checkout (conftest sets PYTHONPATH)."""
    import subprocess
    import sys

    code = "import sgmos_tools.cli.main as m, sgmos_tools.store as s; print(m.__file__); print(s.__file__)"
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True)
    cli_file, store_file = (Path(line).resolve() for line in out.stdout.split())
    assert cli_file == ROOT / "cli" / "main.py"
    assert store_file == ROOT / "sgmos_tools" / "store" / "__init__.py"
