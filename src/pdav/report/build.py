"""``pdav reproduce``: run every study, cache what is safe to reuse, write the report.

A study's result is cached under ``OUT/.pdav-cache/<key>/`` with ``key`` a hash of the
resolved scenario, pdav's version, a hash of its source code and of the versions of the
numerical libraries, and the study's name; a second run with the same inputs
copies the cached files instead of recomputing them. Everything is first written into a
staging folder and moved into ``OUT`` only when the whole report succeeded; pdav's files
in the report folder are then replaced (:func:`pdav.io.output.staged_output`: the user's
own entries there are kept), so cache entries of other inputs or code vanish with them.

A cache entry is data pdav reads back, so it is checked before use: ``manifest.json``
lists every file of the entry with its SHA-256; names must be plain file names inside
the entry, files must be regular files (no links) whose hash matches, and the
``section.json`` the report is rebuilt from is one of them. An entry that fails any check
is recomputed, with one warning line saying why. A cache folder that is a symbolic link
is refused (pdav never prunes or writes through a link).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pdav._version import code_digest
from pdav.errors import PdavError
from pdav.io.output import (
    atomic_write_text,
    check_plain_name,
    dumps_json,
    staged_output,
)
from pdav.io.scenario import ScenarioSource, scenario_digest, scenario_to_dict
from pdav.model.params import Scenario
from pdav.report.html import render_report
from pdav.report.model import Section, section_from_dict
from pdav.report.run_study import Study, run_study

__all__ = ["ReproduceResult", "reproduce", "study_key"]

CACHE = ".pdav-cache"
MANIFEST = "manifest.json"


@dataclass(frozen=True)
class ReproduceResult:
    out: Path
    sections: list[Section]
    cached: dict[str, bool]  # study name -> reused from the cache
    seconds: dict[str, float]


def study_key(sc: Scenario, name: str, code: str | None = None) -> str:
    """Cache key of one study: the resolved scenario, pdav's version and code, the study."""
    from pdav._version import __version__

    code = code_digest() if code is None else code
    blob = f"{scenario_digest(sc)}|{__version__}|{code}|{name}".encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def _files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir() if p.is_file() and not p.is_symlink()}


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class CacheEntryError(Exception):
    """A cache entry failed a check (the reason is the message); it is recomputed."""


def _regular_file(path: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def _verified_entry(cache_dir: Path) -> tuple[Section, list[str]]:
    """The section and file names of a cache entry that passes every check, or raise
    :class:`CacheEntryError`."""
    if cache_dir.is_symlink() or not cache_dir.is_dir():
        raise CacheEntryError("not a plain folder")
    if not _regular_file(cache_dir / MANIFEST):
        raise CacheEntryError(f"no {MANIFEST}")
    try:
        manifest = json.loads((cache_dir / MANIFEST).read_text())
        hashes = dict(manifest["sha256"])
        for n in hashes:
            check_plain_name(n, "cache manifest")
    except PdavError as e:
        raise CacheEntryError(str(e)) from None
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise CacheEntryError(f"unreadable {MANIFEST} ({str(e)[:60]})") from None
    if "section.json" not in hashes:
        raise CacheEntryError("section.json is not in the manifest")
    for n, digest in hashes.items():
        if not _regular_file(cache_dir / n):
            raise CacheEntryError(f"{n} is missing or not a regular file")
        if _sha256(cache_dir / n) != digest:
            raise CacheEntryError(f"{n} does not match its checksum")
    try:
        entry = json.loads((cache_dir / "section.json").read_text())
        sec = section_from_dict(entry["section"])
        names = [check_plain_name(n, "cached section") for n in entry["written"]]
        for f in sec.figures:
            check_plain_name(f.path, "cached figure")
    except PdavError as e:
        raise CacheEntryError(str(e)) from None
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise CacheEntryError(f"unreadable section.json ({str(e)[:60]})") from None
    if set(names) != set(hashes) - {"section.json"}:
        raise CacheEntryError("section.json and the manifest list different files")
    if not {f.path for f in sec.figures} <= set(names):
        raise CacheEntryError("a figure is not among the entry's files")
    return sec, names


def _load_cached(cache_dir: Path, stage: Path, name: str) -> Section | None:
    """Copy a verified entry's files (and the entry itself) into ``stage``; ``None`` if
    there is no entry or it fails a check (then a warning says so)."""
    if not (cache_dir.exists() or cache_dir.is_symlink()):
        return None
    try:
        sec, names = _verified_entry(cache_dir)
    except CacheEntryError as e:
        warnings.warn(f"{name}: cache entry failed verification ({e}); recomputing", stacklevel=2)
        return None
    keep = stage / CACHE / cache_dir.name
    keep.mkdir(parents=True, exist_ok=True)
    for n in names:
        shutil.copy2(cache_dir / n, stage / n, follow_symlinks=False)
    for n in (*names, "section.json", MANIFEST):
        shutil.copy2(cache_dir / n, keep / n, follow_symlinks=False)
    return sec


def _store_cache(cache_dir: Path, stage: Path, sec: Section, written: set[str]) -> None:
    """Keep every file the study wrote (``written``), the section and their checksums."""
    cache_dir.mkdir(parents=True, exist_ok=True)
    for n in written:
        shutil.copy2(stage / n, cache_dir / n, follow_symlinks=False)
    entry = {"section": sec.to_dict(), "written": sorted(written)}
    atomic_write_text(cache_dir / "section.json", dumps_json(entry))
    hashes = {n: _sha256(cache_dir / n) for n in (*sorted(written), "section.json")}
    atomic_write_text(cache_dir / MANIFEST, dumps_json({"sha256": hashes}) + "\n")


def _check_cache_folder(out: Path) -> None:
    cache = out / CACHE
    if cache.is_symlink() or (cache.exists() and not cache.is_dir()):
        raise PdavError(
            f"{str(cache)[:100]} is a symbolic link or not a folder: pdav keeps its cache there "
            "and will not follow it; remove it"
        )


def _prune(out: Path, keys: set[str]) -> None:
    """Remove entries of other inputs or code (left where the folder was written into
    rather than replaced whole); never through a link."""
    cache = out / CACHE
    if cache.is_symlink() or not cache.is_dir():
        return
    with os.scandir(cache) as it:
        stale = [e for e in it if e.name not in keys]
    for e in stale:
        if e.is_dir(follow_symlinks=False):
            shutil.rmtree(e.path, ignore_errors=True)  # rmtree does not follow inner links
        else:
            os.unlink(e.path)


def _show_every_png(sec: Section, stage: Path, written: set[str]) -> Section:
    """``sec`` with every PNG the study wrote among its figures (caption from the PNG)."""
    import dataclasses

    shown = {f.path for f in sec.figures}
    extra = sorted(n for n in written if n.endswith(".png") and n not in shown)
    if not extra:
        return sec
    from pdav.report.model import Figure
    from pdav.report.study_files import png_caption

    figs = [Figure(n, "(no counterpart)", png_caption(stage / n) or n) for n in extra]
    return dataclasses.replace(sec, figures=[*sec.figures, *figs])


def _move_up(folder: Path, stage: Path, name: str) -> set[str]:
    """Move what study ``name`` wrote into its private ``folder`` up into ``stage``; the
    names of the plain files moved. Two studies writing the same name is an error."""
    written: set[str] = set()
    for entry in sorted(folder.iterdir()):
        dst = stage / entry.name
        if dst.exists() or dst.is_symlink():
            raise PdavError(f"study {name} wrote {entry.name[:80]}, which another study wrote too")
        plain = entry.is_file() and not entry.is_symlink()
        os.replace(entry, dst)
        if plain:
            written.add(entry.name)
    folder.rmdir()
    return written


def _reproduce_parallel(
    sc, out, stage, studies, key_of, workers, weights, use_cache, cached, seconds, on_start, on_done, on_step
) -> dict[str, Section]:
    """The studies of :func:`reproduce` in worker processes: the cached ones are restored
    first (here, verified as always), the rest computed in the workers, largest first."""
    from concurrent.futures import ThreadPoolExecutor

    # the page's PNGs of each finished study are made here meanwhile (render_report then
    # only looks them up): the page is otherwise 1.5 s of work after the last study
    ahead = ThreadPoolExecutor(1, thread_name_prefix="pdav-page-png")
    from pdav.report.html import plotlyjs_payload

    ahead.submit(plotlyjs_payload)
    try:
        by_name = _run_parallel(
            sc, out, stage, studies, key_of, workers, weights, use_cache, cached, seconds,
            on_start, on_done, on_step, lambda sec: ahead.submit(_prepare_pngs, stage, sec),
        )  # fmt: skip
    except BaseException:
        ahead.shutdown(wait=True, cancel_futures=True)
        raise
    ahead.shutdown(wait=True)
    return by_name


def _computed_here(study, name: str, sc: Scenario, stage: Path, key: str, on_step) -> Section:
    """Run one study in this process: its section, with every PNG it wrote shown, stored in
    the cache under ``key`` with the files it wrote."""
    before = _files(stage)
    sec = run_study(study, name, sc, stage, on_step)
    return _kept(sec, stage, key, _files(stage) - before)


def _kept(sec: Section, stage: Path, key: str, written: set[str]) -> Section:
    """``sec`` with every PNG of ``written`` shown, stored in the cache under ``key``."""
    sec = _show_every_png(sec, stage, written)
    _store_cache(stage / CACHE / key, stage, sec, written)
    return sec


def _prepare_pngs(stage: Path, sec: Section) -> None:
    from pdav.report.html import prepare_page_pngs

    paths = []
    for f in sec.figures:
        try:
            if f.path.endswith(".png"):
                paths.append(stage / check_plain_name(f.path, "report figure"))
        except PdavError:  # render_report says so
            pass
    prepare_page_pngs(paths)


def _run_parallel(
    sc, out, stage, studies, key_of, workers, weights, use_cache, cached, seconds, on_start, on_done, on_step,
    ahead,
) -> dict[str, Section]:  # fmt: skip
    import threading

    from pdav.report.workers import picklable, run_in_workers

    by_name: dict[str, Section] = {}
    todo: list[str] = []
    for name in studies:
        tic = time.perf_counter()
        sec = _load_cached(out / CACHE / key_of[name], stage, name) if use_cache else None
        cached[name] = sec is not None
        if sec is None:
            todo.append(name)
            continue
        seconds[name] = time.perf_counter() - tic
        by_name[name] = sec
        ahead(sec)
        if on_start:  # once per study, as in-process: computed ones when they begin
            on_start(name)
        if on_done:
            on_done(name, True, seconds[name])
    if weights is None:
        from pdav.report.studies import study_weights

        weights = study_weights(sc, studies)
    todo.sort(key=lambda n: -weights.get(n, 1.0))  # largest first: the workers end together
    here = [n for n in todo if not picklable(studies[n])]
    away = [n for n in todo if n not in here]
    started: set[str] = set()
    lock = threading.Lock()
    begun: dict[str, float] = {}

    def start(name: str) -> None:
        with lock:
            if name in started:
                return
            started.add(name)
            begun[name] = time.perf_counter()
            if on_start:
                on_start(name)

    def finish(name: str, sec: Section) -> None:
        by_name[name] = sec
        ahead(sec)
        seconds[name] = time.perf_counter() - begun[name]
        if on_done:
            on_done(name, False, seconds[name])

    def run_here() -> None:
        for name in here:
            start(name)
            finish(name, _computed_here(studies[name], name, sc, stage, key_of[name], on_step))

    def pooled(name: str, sec: Section) -> None:
        start(name)  # where its first message was still on its way
        finish(name, _kept(sec, stage, key_of[name], _move_up(stage / f".study-{name}", stage, name)))

    if len(away) < 2:  # nothing to share out
        here, away = todo, []
    if not away:
        run_here()
        return by_name
    folders = []
    for name in away:
        check_plain_name(name, "study name")
        (stage / f".study-{name}").mkdir()
        folders.append((name, studies[name], stage / f".study-{name}"))
    n = max(1, workers - 1) if here else workers
    run_in_workers(folders, sc, n, on_step, pooled, on_begin=start, meanwhile=run_here)
    return by_name


def reproduce(
    sc: Scenario,
    out: str | Path,
    studies: Mapping[str, Study] | None = None,
    *,
    on_start: Callable[[str], None] | None = None,
    on_done: Callable[[str, bool, float], None] | None = None,
    on_step: Callable[[str, int, int], None] | None = None,
    use_cache: bool = True,
    workers: int = 1,
    weights: dict[str, float] | None = None,
    source: ScenarioSource | None = None,
) -> ReproduceResult:
    """Run ``studies`` (default: :func:`pdav.report.studies.studies_for` the scenario) into ``out``.

    ``on_step(name, done, total)``: a study's sub-steps, for studies that report them
    (those taking a ``progress`` argument). The resolved scenario is written beside the
    report as ``scenario.toml`` (the "Shown by" commands read it); every PNG a study
    writes is shown in the report, with the caption it carries.

    ``workers`` > 1: the studies not reused from the cache run in that many spawned
    processes (:mod:`pdav.report.workers`), the largest first by ``weights`` (expected
    seconds; default :func:`pdav.report.studies.study_weights`); a study that cannot be
    sent to a process (a closure) runs here meanwhile. ``on_start`` then comes when a
    study begins in its worker, ``on_step`` at most every 0.2 s. The cache is read,
    verified and written here, as with ``workers=1``.

    ``source`` (:func:`pdav.io.scenario.scenario_source`): the scenario's file, named in the
    header, and the values it leaves to defaults, marked in the parameter table.
    """
    from pdav._version import __version__
    from pdav.report.studies import studies_for

    studies = studies_for(sc) if studies is None else studies
    out = Path(out)
    sections: list[Section] = []
    cached: dict[str, bool] = {}
    seconds: dict[str, float] = {}
    code = code_digest()
    # a study may carry a cache_salt: what else its numbers depend on (a campaign's digest)
    key_of = {n: study_key(sc, n + getattr(study, "cache_salt", ""), code) for n, study in studies.items()}
    keys = set(key_of.values())
    _check_cache_folder(out)
    with staged_output(out) as stage:
        if workers > 1 and len(studies) > 1:
            by_name = _reproduce_parallel(
                sc, out, stage, studies, key_of, workers, weights, use_cache, cached, seconds,
                on_start, on_done, on_step,
            )  # fmt: skip
            sections = [by_name[name] for name in studies]
            cached = {name: cached[name] for name in studies}
            seconds = {name: seconds[name] for name in studies}
        else:
            for name, study in studies.items():
                if on_start:
                    on_start(name)
                tic = time.perf_counter()
                key = key_of[name]
                sec = _load_cached(out / CACHE / key, stage, name) if use_cache else None
                cached[name] = sec is not None
                if sec is None:
                    sec = _computed_here(study, name, sc, stage, key, on_step)
                seconds[name] = time.perf_counter() - tic
                sections.append(sec)
                if on_done:
                    on_done(name, cached[name], seconds[name])
        summary: dict[str, Any] = {s.key: s.summary for s in sections}
        summary["pdav_version"] = __version__
        summary["scenario"] = scenario_to_dict(sc)
        summary["cached"] = cached
        atomic_write_text(stage / "summary.json", dumps_json(summary) + "\n")
        from pdav.report.scenario_text import differences, parameter_rows, scenario_toml
        from pdav.report.study_files import SCENARIO_FILE

        atomic_write_text(stage / SCENARIO_FILE, scenario_toml(sc))
        diff = differences(sc)
        meta = {
            "title": "pdav reproduction of Ramp & Papadopoulos, "
            "Global analysis of a geometric PDAV controller",
            "subtitle": (
                "Every figure of the paper beside pdav's, the paper's printed numbers beside pdav's "
                "where they apply to this scenario, and a plain statement wherever pdav finds otherwise."
                if not diff
                else "This report's scenario differs from the paper's in its "
                + ", ".join(diff)
                + ": the paper's printed numbers are shown only where they do not depend on that; "
                "each section says which comparisons it leaves out."
            ),
            "parameters": parameter_rows(sc, source),
            "commands": (
                "The 'Shown by' commands print the numbers shown; run them in this report's folder, "
                f"whose {SCENARIO_FILE} holds this report's scenario"
                + (" (the paper's, embedded in pdav, so they need no --scenario)." if not diff else ".")
            ),
            "facts": {
                "scenario": "the paper's (Sec. IV)" if not diff else "differs in: " + ", ".join(diff),
                "scenario file": "given through the API (no file)" if source is None else source.name,
                "pdav version": __version__,
                "scenario digest": scenario_digest(sc)[:16],
                "studies reused from cache": ", ".join(k for k, v in cached.items() if v) or "none",
            },
        }
        atomic_write_text(stage / "report.html", render_report(stage, sections, meta))
        _prune(out, keys)  # under the folder's lock; a no-op where it is replaced whole
    return ReproduceResult(out=out, sections=sections, cached=cached, seconds=seconds)
