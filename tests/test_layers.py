"""The layers of pdav, read from the source: imports only go downward, and only cli/ imports cli/.

Ranks (docs/design.md item 8): the ground modules at ``src/pdav/*.py`` (``so3``, ``errors``,
``_version``, ``_jax``, ...) < ``model`` < ``integrate`` < ``io`` < ``analysis`` < ``plots`` <
``report`` < ``cli``. Every import statement counts, also those inside functions (a lazy
import is still a dependency). ``pdav/__init__.py`` is the package front: it names modules
as strings (PEP 562) and is exempt; no other module may import from it (``from pdav import
so3`` names a ground module and is fine, ``from pdav import __version__`` is not).
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "pdav"
RANKS = {"model": 1, "integrate": 2, "io": 3, "analysis": 4, "plots": 5, "report": 6, "cli": 7}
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
    assert _rank_of_module("pdav.cli.linearize") == 7 and _rank_of_module("pdav.so3") == GROUND


def test_imports_only_go_downward():
    bad = [v for v in _violations() if not _is_known(v)]
    assert not bad, "\n".join(f"src/pdav/{f}:{line}: {t}: {why}" for f, line, t, why in bad)


def test_report_studies_does_not_import_cli():
    """Once a known violation (kept as a strict xfail while it was being fixed): the report
    took result assembly from cli/."""
    assert not [v for v in _violations() if v[0] == "report/studies.py" and v[2].startswith("pdav.cli")]
