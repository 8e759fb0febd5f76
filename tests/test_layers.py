"""The layers of pdav, read from the source: imports only go downward, only cli/ imports cli/,
and no modules import each other in a loop (inside a layer, where the ranks allow it).

Ranks (docs/design.md item 8): the ground modules at ``src/pdav/*.py`` (``so3``, ``errors``,
``_version``, ``_jax``, ...) < ``model`` < ``integrate`` < ``io`` < ``analysis`` < ``interop`` <
``plots`` < ``report`` < ``cli``. Every import statement counts, also those inside functions (a lazy
import is still a dependency). ``pdav/__init__.py`` is the package front: it names modules
as strings (PEP 562) and is exempt; no other module may import from it (``from pdav import
so3`` names a ground module and is fine, ``from pdav import __version__`` is not).
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "pdav"
RANKS = {"model": 1, "integrate": 2, "io": 3, "analysis": 4, "interop": 5, "plots": 6, "report": 7, "cli": 8}
GROUND = 0

#: Known violations still being fixed, (file relative to src/pdav, imported module prefix).
#: Empty: report/studies.py importing pdav.cli, the last one, is fixed.
KNOWN: set[tuple[str, str]] = set()


def _rank_of_module(dotted: str) -> int | None:
    """Rank of a module ``pdav.x[.y...]``; ``None`` for the package front ``pdav`` itself."""
    parts = dotted.split(".")
    if parts[0] != "pdav":
        raise ValueError(dotted)
    if len(parts) == 1:
        return None
    if parts[1] in RANKS:
        return RANKS[parts[1]]
    if (SRC / f"{parts[1]}.py").is_file():
        return GROUND
    raise AssertionError(f"unknown pdav module {dotted}: give its folder a rank in this test")


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` for every pdav module the file imports (``from pdav import x``
    resolves to ``pdav.x`` where ``x`` is a module, else to ``pdav``, the front)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = _module_name(path).split(".")
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "pdav"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                base = here if is_pkg else here[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "pdav":
                continue
            for a in node.names:
                sub = f"{mod}.{a.name}"
                folder = SRC.parent.joinpath(*sub.split("."))
                is_module = folder.with_suffix(".py").is_file() or (folder / "__init__.py").is_file()
                out.append((node.lineno, sub if is_module else mod))
    return out


def _violations() -> list[tuple[str, int, str, str]]:
    found = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).as_posix()
        if rel == "__init__.py":
            continue  # the lazy package front
        src_rank = _rank_of_module(_module_name(path))
        for line, target in _imports(path):
            rank = _rank_of_module(target)
            if rank is None:
                found.append((rel, line, target, "imports the package front (import the module itself)"))
            elif target.split(".")[:2] == ["pdav", "cli"] and not rel.startswith("cli/"):
                found.append((rel, line, target, "imports cli/ from outside cli/"))
            elif rank > src_rank:
                found.append((rel, line, target, f"upward import (rank {src_rank} -> {rank})"))
    return found


def _is_known(v: tuple[str, int, str, str]) -> bool:
    return any(v[0] == f and v[2].startswith(prefix) for f, prefix in KNOWN)


def test_the_walker_sees_imports():
    """The walker is not vacuous: it finds a module's known downward imports."""
    found = dict((t, line) for line, t in _imports(SRC / "model" / "equilibria.py"))
    assert "pdav.so3" in found and "pdav.errors" in found and "pdav.model.params" in found
    assert _rank_of_module("pdav.cli.linearize") == 8 and _rank_of_module("pdav.so3") == GROUND


def test_imports_only_go_downward():
    bad = [v for v in _violations() if not _is_known(v)]
    assert not bad, "\n".join(f"src/pdav/{f}:{line}: {t}: {why}" for f, line, t, why in bad)


def test_report_studies_does_not_import_cli():
    """Once a known violation (kept as a strict xfail while it was being fixed): the report
    took result assembly from cli/."""
    assert not [v for v in _violations() if v[0] == "report/studies.py" and v[2].startswith("pdav.cli")]


def _type_checking_lines(path: Path) -> set[int]:
    """Lines of the imports under ``if TYPE_CHECKING:`` (for the type checker only: never run)."""
    lines: set[int] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for inner in node.body:
                for sub in ast.walk(inner):
                    if isinstance(sub, ast.Import | ast.ImportFrom):
                        lines.add(sub.lineno)
    return lines


def _import_graph() -> dict[str, set[str]]:
    """``module -> modules it imports`` (lazy imports count; type-only ones do not)."""
    modules = {_module_name(p) for p in SRC.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for path in sorted(SRC.rglob("*.py")):
        name = _module_name(path)
        if name == "pdav":
            continue
        skip = _type_checking_lines(path)
        graph[name] = {
            t for line, t in _imports(path) if line not in skip and t in modules and t not in (name, "pdav")
        }
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_the_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_inside_a_layer():
    """No two modules import each other, directly or around a loop (a lazy import inside a
    function counts: it is a dependency; an import under ``if TYPE_CHECKING:`` does not)."""
    cycles = _cycles(_import_graph())
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)
