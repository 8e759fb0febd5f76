"""Benchmark: the first ``pdav reproduce`` after an install, against another commit's.

What a newcomer meets (README, issue 26: at most 30 s): a new venv, ``pip install .``, an
empty home folder, then ``pdav reproduce``. Every Numba kernel and XLA program is compiled
in that run, so this is the figure that compilation time decides.

Each source tree (this checkout's ``HEAD``, and ``--baseline REV`` if given) is exported
with ``git archive`` into a temporary folder and installed into its own venv (``pip
install .``, from the package index pip is configured with). Then, ``--repeat`` times,
the trees alternated: Numba's on-disk cache of the installed pdav is deleted (``*.nbi``,
``*.nbc`` under its package folder, where Numba keeps it for an installed package), a new
empty ``HOME`` is made (JAX's compilation cache and pdav's traced programs live there),
and ``pdav reproduce --out DIR`` is timed from outside (wall clock, start-up included).
The studies' own lines ("manifold: computed in 20.8 s") are kept for each run.

    python benchmarks/bench_first_run.py                       # HEAD, 3 cold runs
    python benchmarks/bench_first_run.py --baseline 1ce216b    # and that commit, alternated

Only committed work is measured (``git archive``): commit first. The installs take a
minute or two each; a cold run half a minute.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 30.0


def install(rev: str, where: Path) -> Path:
    """``rev``'s source exported to ``where/src`` and installed into ``where/venv``; the venv's python."""
    src = where / "src"
    src.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    subprocess.run([sys.executable, "-m", "venv", str(where / "venv")], check=True)
    python = where / "venv" / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", str(src)], check=True)
    return python


def package_folder(python: Path) -> Path:
    out = subprocess.run(
        [str(python), "-c", "import pdav, pathlib; print(pathlib.Path(pdav.__file__).parent)"],
        check=True, capture_output=True, text=True, cwd=tempfile.gettempdir(),
    )  # fmt: skip
    return Path(out.stdout.strip())


def cold_run(python: Path, pkg: Path, scratch: Path) -> tuple[float, list[str]]:
    """One ``pdav reproduce`` with empty caches: ``(seconds, the studies' lines)``."""
    for pattern in ("*.nbi", "*.nbc"):
        for f in pkg.rglob(pattern):
            f.unlink()
    home = Path(tempfile.mkdtemp(dir=scratch))
    env = {**os.environ, "HOME": str(home)}
    # every variable that would point a cache outside the new HOME, or change the workers
    for name in (
        "NUMBA_CACHE_DIR",
        "XDG_CACHE_HOME",
        "PDAV_JAX_CACHE",
        "JAX_COMPILATION_CACHE_DIR",
        "PDAV_REPORT_WORKERS",
    ):
        env.pop(name, None)
    pdav = python.parent / "pdav"
    tic = time.perf_counter()
    res = subprocess.run(
        [str(pdav), "reproduce", "--out", str(home / "report")],
        env=env, cwd=home, capture_output=True, text=True,
    )  # fmt: skip
    wall = time.perf_counter() - tic
    if res.returncode != 0:
        raise SystemExit(f"pdav reproduce failed ({res.returncode}): {res.stderr[-2000:]}")
    shutil.rmtree(home, ignore_errors=True)
    return wall, [ln.strip() for ln in res.stderr.splitlines() if "computed in" in ln]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=None, help="a git revision to time against (alternated)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    head = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], check=True, capture_output=True, text=True
    ).stdout.strip()
    revs = [head] + ([args.baseline] if args.baseline else [])
    with tempfile.TemporaryDirectory(prefix="pdav-first-run-") as tmp:
        scratch = Path(tmp)
        trees = {}
        for rev in revs:
            print(f"installing {rev} ...", flush=True)
            python = install(rev, scratch / rev)
            trees[rev] = (python, package_folder(python))
        times: dict[str, list[float]] = {rev: [] for rev in revs}
        for k in range(args.repeat):
            for rev in revs:
                wall, lines = cold_run(*trees[rev], scratch)
                times[rev].append(wall)
                print(f"run {k + 1} {rev}: {wall:.1f} s   ({'; '.join(lines)})", flush=True)
    print(f"CPU: {os.cpu_count()} logical, {len(os.sched_getaffinity(0))} usable")
    for rev in revs:
        med, lo, hi = statistics.median(times[rev]), min(times[rev]), max(times[rev])
        print(f"{rev}: median {med:.1f} s (min {lo:.1f}, max {hi:.1f}); target {TARGET_S:g} s")
    if args.baseline:
        ratio = statistics.median(times[head]) / statistics.median(times[args.baseline])
        print(f"ratio {head} / {args.baseline}: {ratio:.3f}")


if __name__ == "__main__":
    main()
