"""The batched RKMK4 in SIMD lanes against the loop that runs one trajectory after another.

    python benchmarks/bench_lanes.py [--points P] [--steps N] [--repeat K] [--threads T] [--json F]

What it does, in one process:

1. Names the CPU (model, vector extensions, cores this process may use, clock) and its FP64
   peak: cores x GHz x FLOPs per cycle, the last 32 with AVX-512 and FMA, 16 with AVX2
   and FMA (two 256-bit FMA units: 2 x 4 doubles x 2), 8 with AVX, 4 with SSE2. The
   clock is the one ``/proc/cpuinfo`` reports (a turbo clock would make the peak higher).
2. Checks that the lanes' loop is vectorized: it compiles the kernel in a child process
   with an empty Numba cache (Numba does not show the assembly of cached code) and counts
   the packed double-precision arithmetic instructions on ``ymm``/``zmm`` registers of
   ``lanes_chunk``. Fewer than 500 (one step over 4 lanes is about 800): exit status 1.
3. Times the basin map's flows (``P`` points of the Fibonacci sphere, the paper's vehicle
   with its reference held at ``R_d = I``, ``N`` steps of 5 us) on ``T`` threads, the lanes
   and the one-after-another loop interleaved, best of ``K``: steps/s, the ratio, and the
   fraction of the FP64 peak at 1295 flops per step (``benchmarks/count_flops.py``).

End to end, ``pdav basin --points 2000 --json`` reports its own steps/s
(``benchmarks/bench_basin.py`` times it against another source tree).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

FLOPS_PER_STEP = 1295  # benchmarks/count_flops.py, the held-reference flow field (1299 before 25 Dec 2026)
MIN_PACKED = 500

_ASM = """
import re, numpy as np, pdav
from pdav.analysis.flows.basin import basin_scenario, basin_states, fibonacci_sphere
from pdav.integrate import compiled
from pdav.model.arrays import pack_scenario
sc = basin_scenario(pdav.paper_scenario(), 0.1)
packed = pack_scenario(sc)
R0, w0 = basin_states(fibonacci_sphere(64), [sc.reference.spin])
compiled.flow_run(R0, w0, 0.0, 5e-6, 1e-3, 2, packed)
build, _ = compiled._args(packed, 0.0)
asm = "".join(compiled.lane_kernels(reduction="flow", **build).lanes_chunk.inspect_asm().values())
ops = re.findall(r"^\\s+(v(?:fn?m(?:add|sub)\\d+|add|sub|mul|div|sqrt|max|min)pd)\\s+.*%([yz])mm", asm, re.M)
print(len(ops), sum(r == "z" for _, r in ops))
"""


def cpu() -> dict:
    """The CPU this runs on: model, vector flags, usable cores, MHz, FP64 peak (GFLOP/s)."""
    text = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""

    def field(name: str) -> str:
        m = re.search(rf"^{name}\s*:\s*(.*)$", text, re.M)
        return m.group(1).strip() if m else ""

    flags = set(field("flags").split())
    mhz = float(field("cpu MHz") or "nan")
    per_cycle = (
        32 if {"avx512f", "fma"} <= flags else 16 if {"avx2", "fma"} <= flags else 8 if "avx" in flags else 4
    )
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return {
        "model": field("model name") or "unknown",
        "vector_flags": sorted(flags & {"sse4_2", "avx", "avx2", "fma", "avx512f", "avx512vl"}),
        "cores": cores,
        "mhz": mhz,
        "flops_per_cycle": per_cycle,
        "peak_gflops": cores * mhz / 1e3 * per_cycle,
    }


def vectorized(script: str = _ASM) -> tuple[int, int]:
    """Packed FP64 arithmetic instructions (all, on zmm) that ``script`` prints for a
    kernel compiled afresh (default: ``lanes_chunk``), in a child process with an empty cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run(
            [sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True
        )
    packed, zmm = out.stdout.split()[-2:]
    return int(packed), int(zmm)


def check_vectorized(name: str, script: str = _ASM, least: int = 500) -> int:
    """Print the count of :func:`vectorized`; exit 1 below ``least``."""
    packed_ops, zmm = vectorized(script)
    print(f"{name}: {packed_ops} packed FP64 arithmetic instructions ({zmm} on zmm)")
    if packed_ops < least:
        print(f"NOT VECTORIZED: fewer than {least} packed instructions", file=sys.stderr)
        sys.exit(1)
    return packed_ops


def best_interleaved(run, repeat: int) -> dict[bool, float]:
    """The best wall time of ``run(lanes)`` for ``lanes`` True and False, the two alternated
    ``repeat`` times (a machine's load then weighs on both alike)."""
    best = {True: np.inf, False: np.inf}
    for _ in range(repeat):
        for lanes in (True, False):
            t = time.perf_counter()
            run(lanes)
            best[lanes] = min(best[lanes], time.perf_counter() - t)
    return best


def fraction_of_peak(rate: float, flops: int, info: dict, threads: int) -> float:
    """``rate`` steps/s of ``flops`` each as a fraction of the FP64 peak of ``threads`` cores."""
    return rate * flops / (info["peak_gflops"] * 1e9 * threads / info["cores"])


def print_cpu(info: dict) -> None:
    flags = " ".join(info["vector_flags"])
    print(f"CPU: {info['model']}, {info['cores']} cores at {info['mhz']:.0f} MHz, {flags}")
    print(f"FP64 peak: {info['peak_gflops']:.1f} GFLOP/s ({info['flops_per_cycle']} flops/cycle/core)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--skip-asm", action="store_true", help="do not compile afresh to check the assembly")
    a = ap.parse_args()

    import pdav
    from pdav.analysis.flows.basin import basin_scenario, basin_states, fibonacci_sphere
    from pdav.integrate import compiled
    from pdav.model.arrays import pack_scenario

    info = cpu()
    print_cpu(info)
    out: dict = {"cpu": info}
    if not a.skip_asm:
        out["packed_fp64_instructions"] = check_vectorized("lanes_chunk", least=MIN_PACKED)

    sc = basin_scenario(pdav.paper_scenario(), 1.0)
    packed = pack_scenario(sc)
    R0, w0 = basin_states(fibonacci_sphere(a.points), [sc.reference.spin])
    threads = a.threads or info["cores"]
    for lanes in (True, False):  # compile or load, and a first touch of everything
        compiled.threaded_flow_run(R0, w0, 0.0, 5e-6, 1e-3, 10, packed, threads=threads, lanes=lanes)
    best = best_interleaved(
        lambda lanes: compiled.threaded_flow_run(
            R0, w0, 0.0, 5e-6, 1e-3, a.steps, packed, threads=threads, lanes=lanes
        ),
        a.repeat,
    )
    steps = a.points * a.steps
    for lanes, name in ((True, "lanes"), (False, "one after another")):
        rate = steps / best[lanes]
        frac = fraction_of_peak(rate, FLOPS_PER_STEP, info, threads)
        out[name] = {"steps_per_second": rate, "fraction_of_fp64_peak": frac, "threads": threads}
        print(f"{name:>18}: {rate:.3g} steps/s on {threads} threads, {100 * frac:.1f} % of FP64 peak")
    out["ratio"] = best[False] / best[True]
    print(f"ratio: {out['ratio']:.2f}x")
    if a.json:
        a.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
