"""``pdav basin --points 2000 --json`` end to end: its reported steps/s, best of N, against
another source tree in the same run (interleaved, so the machine's load hits both alike).

    python benchmarks/bench_basin.py [--baseline SRC] [--repeat N] [--points P]

``SRC`` is a folder holding a ``pdav`` package (a ``git worktree`` or ``git archive`` of an
older commit, its ``src``). Each run is a fresh interpreter, as the console script is; one
warm-up run per tree first fills the on-disk Numba caches. The issue-13 target is
``steps_per_second >= 1e7`` on two cores.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from bench_cli import run_pdav  # the fresh-interpreter runner of the CLI benchmark

HERE = Path(__file__).resolve().parents[1] / "src"


def run(src: Path, points: int) -> dict:
    """One ``pdav basin --points P --json`` with ``src`` first on the path: what it reports."""
    out = json.loads(run_pdav(["basin", "--points", str(points), "--json"], str(src), os.getcwd())[1])
    return {"steps_per_second": out["steps_per_second"], "wall_time": out["wall_time"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", type=Path, default=None, help="another tree's src folder")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--points", type=int, default=2000)
    a = ap.parse_args()
    trees = {"current": HERE} | ({"baseline": a.baseline.resolve()} if a.baseline else {})
    for src in trees.values():
        run(src, a.points)  # warm the on-disk caches
    best: dict[str, dict] = {}
    for _ in range(a.repeat):
        for name, src in trees.items():
            r = run(src, a.points)
            print(name, r, flush=True)
            if name not in best or r["steps_per_second"] > best[name]["steps_per_second"]:
                best[name] = r
    print(json.dumps({"best": best, "load_average": os.getloadavg()}, indent=1))
    if "baseline" in best:
        ratio = best["current"]["steps_per_second"] / best["baseline"]["steps_per_second"]
        print(f"ratio current/baseline: {ratio:.3f}")


if __name__ == "__main__":
    main()
