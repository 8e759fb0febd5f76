"""``pdav reproduce``: run every study, cache what is safe to reuse, write the report.

A study's result is cached under ``OUT/.pdav-cache/<key>/`` with ``key`` a hash of the
resolved scenario, pdav's version, a hash of its source code and of the versions of the
numerical libraries, and the study's name; a second run with the same inputs
copies the cached files instead of recomputing them. Everything is first written into a
staging folder and moved into ``OUT`` only when the whole report succeeded.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pdav.io.output import atomic_write_text, dumps_json, staged_output
from pdav.io.scenario import scenario_digest, scenario_to_dict
from pdav.model.params import Scenario
from pdav.report.html import render_report
from pdav.report.model import Section, section_from_dict

__all__ = ["ReproduceResult", "reproduce", "study_key"]

CACHE = ".pdav-cache"


@dataclass(frozen=True)
class ReproduceResult:
    out: Path
    sections: list[Section]
    cached: dict[str, bool]  # study name -> reused from the cache
    seconds: dict[str, float]


def code_digest() -> str:
    """A hash of pdav's own source and the versions of the libraries that compute results.

    The version number alone would let an edited (for example editable-installed) pdav
    serve results its current code would not produce.
    """
    from importlib.metadata import PackageNotFoundError, version

    h = hashlib.sha256()
    root = Path(__file__).resolve().parents[1]
    for p in sorted(root.rglob("*")):
        if p.suffix in (".py", ".toml") and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    for lib in ("numpy", "scipy", "jax", "jaxlib", "diffrax", "numba", "matplotlib", "plotly"):
        try:
            h.update(f"{lib}={version(lib)}".encode())
        except PackageNotFoundError:
            h.update(f"{lib}=missing".encode())
    return h.hexdigest()


def study_key(sc: Scenario, name: str, code: str | None = None) -> str:
    """Cache key of one study: the resolved scenario, pdav's version and code, the study."""
    from pdav import __version__

    code = code_digest() if code is None else code
    blob = f"{scenario_digest(sc)}|{__version__}|{code}|{name}".encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def _files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir() if p.is_file()}


def _load_cached(cache_dir: Path, stage: Path) -> Section | None:
    meta = cache_dir / "section.json"
    if not meta.is_file():
        return None
    try:
        entry = json.loads(meta.read_text())
        sec = section_from_dict(entry["section"])
        names = list(entry["written"])
    except (ValueError, KeyError, TypeError):
        return None
    if not all((cache_dir / n).is_file() for n in names):
        return None
    for n in names:
        shutil.copy2(cache_dir / n, stage / n)
    return sec


def _store_cache(cache_dir: Path, stage: Path, sec: Section, written: set[str]) -> None:
    """Keep every file the study wrote (``written``) and the section beside them."""
    cache_dir.mkdir(parents=True, exist_ok=True)
    for n in written:
        shutil.copy2(stage / n, cache_dir / n)
    entry = {"section": sec.to_dict(), "written": sorted(written)}
    atomic_write_text(cache_dir / "section.json", dumps_json(entry))


def reproduce(
    sc: Scenario,
    out: str | Path,
    studies: dict[str, Callable[[Scenario, Path], Section]] | None = None,
    *,
    on_start: Callable[[str], None] | None = None,
    on_done: Callable[[str, bool, float], None] | None = None,
    use_cache: bool = True,
) -> ReproduceResult:
    """Run ``studies`` (default: all of :data:`pdav.report.studies.STUDIES`) into ``out``."""
    from pdav import __version__
    from pdav.report.studies import STUDIES

    studies = STUDIES if studies is None else studies
    out = Path(out)
    sections: list[Section] = []
    cached: dict[str, bool] = {}
    seconds: dict[str, float] = {}
    code = code_digest()
    keys = {study_key(sc, name, code) for name in studies}
    with staged_output(out) as stage:
        for name, study in studies.items():
            if on_start:
                on_start(name)
            tic = time.perf_counter()
            key = study_key(sc, name, code)
            sec = _load_cached(out / CACHE / key, stage) if use_cache else None
            cached[name] = sec is not None
            if sec is None:
                before = _files(stage)
                sec = study(sc, stage)
                _store_cache(stage / CACHE / key, stage, sec, _files(stage) - before)
            else:  # keep the cache entry with the report
                shutil.copytree(out / CACHE / key, stage / CACHE / key, dirs_exist_ok=True)
            seconds[name] = time.perf_counter() - tic
            sections.append(sec)
            if on_done:
                on_done(name, cached[name], seconds[name])
        summary = {s.key: s.summary for s in sections}
        summary["pdav_version"] = __version__
        summary["scenario"] = scenario_to_dict(sc)
        summary["cached"] = cached
        atomic_write_text(stage / "summary.json", dumps_json(summary) + "\n")
        meta = {
            "title": "pdav reproduction of Ramp & Papadopoulos, "
            "Global analysis of a geometric PDAV controller",
            "subtitle": "Every figure of the paper beside pdav's, every printed number in a "
            "'paper | pdav | difference' table, and a plain statement wherever pdav finds otherwise.",
            "facts": {
                "pdav version": __version__,
                "scenario digest": scenario_digest(sc)[:16],
                "studies reused from cache": ", ".join(k for k, v in cached.items() if v) or "none",
            },
        }
        atomic_write_text(stage / "report.html", render_report(stage, sections, meta))
    for entry in (out / CACHE).iterdir():  # entries of other inputs or code are stale
        if entry.name not in keys:
            shutil.rmtree(entry, ignore_errors=True)
    return ReproduceResult(out=out, sections=sections, cached=cached, seconds=seconds)
