"""Benchmark: how long the ``pdav`` command line takes to answer, end to end.

Each command runs in a fresh subprocess (``python -c "from pdav.cli import main; main()"``,
what the ``pdav`` console script does), once to warm the on-disk caches (Numba's kernels,
JAX's compilations, the OS file cache), then ``--repeat`` times; the best time is reported
(best of three by default: the machine is shared, and the minimum is the least disturbed).

``--baseline SRC`` times a second source tree (a ``src`` folder, e.g. from ``git archive
OLD src | tar -x``) in the same run, interleaved with the current one, and prints the
ratio; the two trees share the interpreter and its packages (only ``PYTHONPATH`` differs).
``--current SRC`` times a copy instead of the installed pdav: the traced-program cache
(:func:`pdav._jax.jit_traced_cache`) is keyed by every pdav source file, so a tree that
others edit during the run would be traced anew after each edit.

    python benchmarks/bench_cli.py                          # help, simulate, linearize
    python benchmarks/bench_cli.py --baseline /tmp/orig/src
    python benchmarks/bench_cli.py --reproduce              # also one cold reproduce --no-cache

Targets (issue 13): every ``--help`` <= 0.5 s, ``simulate --json`` <= 2 s, ``linearize
--json`` <= 2.5 s, a cold ``reproduce --no-cache`` <= 30 s.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: ``(label, argv, target seconds)``; the subcommand ``--help`` rows are added at run time
COMMANDS: list[tuple[str, list[str], float]] = [
    ("pdav --help", ["--help"], 0.5),
    ("pdav simulate --json", ["simulate", "--json"], 2.0),
    ("pdav linearize --json", ["linearize", "--json"], 2.5),
]
REPRODUCE_TARGET_S = 30.0
RUNNER = "import sys; from pdav.cli import main; main(sys.argv[1:])"


def subcommands() -> list[str]:
    """The names of the registered ``pdav`` commands (from the app itself)."""
    import typer.main

    from pdav.cli import app

    return sorted(typer.main.get_command(app).commands)


def run_once(argv: list[str], src: str | None, cwd: str) -> float:
    """Wall seconds of one ``pdav ARGV`` in a fresh interpreter; raises if it fails."""
    return run_pdav(argv, src, cwd)[0]


def run_pdav(argv: list[str], src: str | None, cwd: str) -> tuple[float, str]:
    """``(wall seconds, stdout)`` of one ``pdav ARGV`` in a fresh interpreter, with ``src``
    (a folder holding a ``pdav`` package) first on its path; raises if it fails."""
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    tic = time.perf_counter()
    res = subprocess.run(
        [sys.executable, "-c", RUNNER, *argv], cwd=cwd, env=env, capture_output=True, text=True
    )
    wall = time.perf_counter() - tic
    if res.returncode != 0:
        raise RuntimeError(f"pdav {' '.join(argv)} failed ({res.returncode}): {res.stderr[-500:]}")
    return wall, res.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per command (best is kept)")
    ap.add_argument("--baseline", default=None, help="a second pdav src folder to time alongside")
    ap.add_argument(
        "--current", default=None, help="time this src folder as 'current' (default: the installed pdav)"
    )
    ap.add_argument("--no-subcommand-help", action="store_true", help="skip 'pdav CMD --help'")
    ap.add_argument("--only", default=None, help="time only commands whose label contains this")
    ap.add_argument("--reproduce", action="store_true", help="also time one cold reproduce --no-cache")
    ap.add_argument("--json", default=None, help="write the figures to this JSON file")
    args = ap.parse_args()

    cmds = list(COMMANDS)
    if not args.no_subcommand_help:
        cmds[1:1] = [(f"pdav {c} --help", [c, "--help"], 0.5) for c in subcommands()]
    if args.only:
        cmds = [c for c in cmds if args.only in c[0]]
    trees = (
        {"current": args.current}
        if args.baseline is None
        else {"baseline": args.baseline, "current": args.current}
    )
    rows = []
    with tempfile.TemporaryDirectory() as cwd:
        for label, argv, target in cmds:
            here = dict(trees)
            for name, src in trees.items():  # warm-up: caches filled, not timed
                try:
                    run_once(argv, src, cwd)
                except RuntimeError:
                    if name == "current":
                        raise
                    del here[name]  # a command the baseline does not have
            times: dict[str, list[float]] = {name: [] for name in trees}
            for _ in range(args.repeat):  # interleaved, so load changes hit both alike
                for name, src in here.items():
                    times[name].append(run_once(argv, src, cwd))
            best = {name: min(t) if t else math.nan for name, t in times.items()}
            rows.append({"command": label, "target_s": target, **{f"{k}_s": v for k, v in best.items()}})
            print(f"  {label}: " + ", ".join(f"{k} {v:.2f} s" for k, v in best.items()), file=sys.stderr)
        if args.reproduce:  # one run each: it takes tens of seconds
            row = {"command": "pdav reproduce --no-cache (once)", "target_s": REPRODUCE_TARGET_S}
            for name, src in trees.items():
                out = Path(cwd) / f"report-{name}"
                row[f"{name}_s"] = run_once(["reproduce", "--no-cache", "--out", str(out)], src, cwd)
                print(f"  reproduce: {name} {row[f'{name}_s']:.1f} s", file=sys.stderr)
            rows.append(row)
    head = f"{'command':<34} {'target':>7}"
    head += f" {'baseline':>9}" if args.baseline else ""
    head += f" {'current':>9}" + (f" {'ratio':>6}" if args.baseline else "") + "  met"
    print(f"pdav CLI latency, best of {args.repeat} ({platform.node()}, {os.cpu_count()} CPUs)")
    print(head)
    for r in rows:
        line = f"{r['command']:<34} {r['target_s']:>6.1f}s"
        if args.baseline:
            line += f" {r['baseline_s']:>8.2f}s" if math.isfinite(r["baseline_s"]) else f" {'n/a':>9}"
        line += f" {r['current_s']:>8.2f}s"
        if args.baseline:
            line += (
                f" {r['baseline_s'] / r['current_s']:>5.1f}x" if math.isfinite(r["baseline_s"]) else " " * 7
            )
        print(line + ("  yes" if r["current_s"] <= r["target_s"] else "  NO"))
    if args.json:
        Path(args.json).write_text(json.dumps({"repeat": args.repeat, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
