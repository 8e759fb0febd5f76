"""The sampled loop in SIMD lanes against the one-run loop, interleaved in one process.

    python benchmarks/bench_sampled_lanes.py                 # 256 runs of the shipped campaign
    python benchmarks/bench_sampled_lanes.py --runs 64 --periods 400 --repeat 5

It names the CPU and its FP64 peak (as ``bench_lanes.py`` does), checks that the lanes'
step loop (``lane_hold_steps``) is vectorized (packed FP64 arithmetic on ``ymm``/``zmm``,
from a build compiled afresh in a child process: Numba shows no assembly of cached code;
exit 1 below :data:`MIN_PACKED`), then runs the same packed runs (draws of the shipped Monte
Carlo campaign: dispersed plant, gains, delay, noise) through
:func:`pdav.integrate.sampled_kernels.run_packed` with and without the lanes, best of
``--repeat``, on one thread and on all. Speeds are RKMK4 steps per second, and as a fraction
of FP64 peak at the step's 1228 flops (``python benchmarks/count_flops.py --sampled``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_lanes import best_interleaved, check_vectorized, cpu, fraction_of_peak, print_cpu  # noqa: E402
from count_flops import sampled_step_flops  # noqa: E402

MIN_PACKED = 500

_ASM = """
import re
import numpy as np
from pdav.analysis.robustness.campaign import draw_sample, load_campaign
from pdav.integrate import sampled_kernels as sk
camp = load_campaign(None)
rows = [sk.pack_run(draw_sample(camp, i).scenario, 2, 4) for i in range(4)]
ins = [np.ascontiguousarray(np.stack([getattr(r, k) for r in rows])) for k in sk._FIELDS]
sk.sampled_lane_kernels().sampled_lanes_rows(*ins, *sk._outputs(4, 2), True, False)
asm = "".join(sk.sampled_lane_kernels().lane_hold_steps.inspect_asm().values())
ops = re.findall(r"^\\s+(v(?:fn?m(?:add|sub)\\d+|add|sub|mul|div|sqrt|max|min)pd)\\s+.*%([yz])mm", asm, re.M)
print(len(ops), sum(r == "z" for _, r in ops))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=256)
    ap.add_argument("--periods", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--skip-asm", action="store_true", help="do not compile afresh to check the assembly")
    a = ap.parse_args()

    from pdav.analysis.robustness.campaign import draw_sample, load_campaign
    from pdav.integrate import sampled_kernels as sk
    from pdav.integrate.sampled_loop import default_steps_per_sample

    info = cpu()
    print_cpu(info)
    out: dict = {"cpu": info}
    if not a.skip_asm:
        out["packed_fp64_instructions"] = check_vectorized("lane_hold_steps", _ASM, MIN_PACKED)
    camp = load_campaign(None)
    scs = [draw_sample(camp, i).scenario for i in range(a.runs)]
    m = default_steps_per_sample(scs[0])
    rows = [sk.pack_run(sc, a.periods, m) for sc in scs]
    flops = sampled_step_flops()
    steps = a.runs * a.periods * m
    print(f"{a.runs} runs x {a.periods} periods x {m} steps = {steps:.3g} RKMK4 steps, {flops} flops each")
    warm = [sk.pack_run(sc, 2, m) for sc in scs[:64]]  # n is the rows' noise length: pack for 2
    for lanes in (True, False):  # compile or load, and a first touch of everything
        sk.run_packed(warm, 2, lanes=lanes)
    for threads in sorted({1, info["cores"]}):
        best = best_interleaved(
            lambda lanes, w=threads: sk.run_packed(rows, a.periods, workers=w, lanes=lanes), a.repeat
        )
        for lanes, name in ((True, "lanes"), (False, "one run after another")):
            rate = steps / best[lanes]
            frac = fraction_of_peak(rate, flops, info, threads)
            out[f"{name}, {threads} threads"] = {"steps_per_second": rate, "fraction_of_fp64_peak": frac}
            print(f"{name:>22} on {threads} threads: {rate:.3g} steps/s, {100 * frac:.1f} % of FP64 peak")
        out[f"ratio, {threads} threads"] = best[False] / best[True]
        print(f"{'ratio':>22} on {threads} threads: {best[False] / best[True]:.2f}x")
    if a.json:
        a.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
