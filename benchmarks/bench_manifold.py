"""Benchmark: 1,000 backward flows of 0.05 s near the saddle, batched, against baselines.

The points are eq:elocs' with epsilon = varsigma = 1e-9 (not the paper's 1e-6): from 1e-6
the backward flows leave the saddle at ~13 ms and then escape (|omega| ~ 3e4 rad/s at
0.045 s, ~4e5 rad/s at 0.05 s, beyond any fixed step of 5e-6 s; pdav refuses such a flow).
From 1e-9 they leave ~14 ms later and stay resolved over the whole 0.05 s.

pdav integrates all points together (``pdav.analysis.flows.manifold.flow``: pdav's one batched
Numba loop, a thread per core, eq:dmet reduced on the fly) with the LGVI and
with RKMK4 at the scenario step h = 5e-6 s (10,000 steps per flow). Baselines measured in
this same process on a few of the same points and scaled to 1,000:

- scipy ``solve_ivp`` (DOP853, rtol 1e-9, atol 1e-12) on pdav's NumPy right-hand side
  (:func:`pdav.integrate.scipy_rhs.closed_loop_ode`, the one model source; state: R, omega);
- pdav's own LGVI one trajectory at a time (the same kernel with N = 1).

    python benchmarks/bench_manifold.py                 # 1000 points, 0.05 s
    python benchmarks/bench_manifold.py --points 200 --scipy 2

Prints one JSON object; the machine's load (``os.getloadavg``) is reported beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import numpy as np
from scipy.integrate import solve_ivp

import pdav  # noqa: F401  (float64)
from pdav.analysis.flows import manifold as mf
from pdav.integrate.scipy_rhs import closed_loop_ode
from pdav.model.params import Scenario


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=0.05)
    ap.add_argument("--epsilon", type=float, default=1e-9)
    ap.add_argument("--scipy", type=int, default=3, help="trajectories for the scipy baseline")
    args = ap.parse_args()

    sc = Scenario()
    pts = mf.saddle_points(sc, n=args.points, epsilon=args.epsilon, varsigma=args.epsilon)
    out: dict = {
        "points": args.points,
        "duration": args.duration,
        "epsilon": args.epsilon,
        "step": sc.integrator.step,
        "steps": round(args.duration / sc.integrator.step),
        "cores": os.cpu_count(),
    }
    flows = {}
    for integ in ("lgvi", "rk4"):
        t0 = time.perf_counter()
        mf.flow(sc, pts.R, pts.w, -args.duration, integrator=integ, max_samples=50)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        fl = mf.flow(sc, pts.R, pts.w, -args.duration, integrator=integ, max_samples=50)
        wall = time.perf_counter() - t0
        flows[integ] = fl
        out[integ] = {
            "wall_s": wall,
            "compile_and_first_run_s": first,
            "steps_per_s": args.points * out["steps"] / wall,
            "max_newton_residual": fl.newton_residual,
            "max_orthogonality": fl.orthogonality,
            "max_angle_per_step": fl.max_angle_per_step,
        }
    # the same kernel one point at a time (N = 1), a few points, scaled to all
    k1 = min(5, args.points)
    mf.flow(sc, pts.R[:1], pts.w[:1], -args.duration, integrator="lgvi", max_samples=50)
    t0 = time.perf_counter()
    for k in range(k1):
        mf.flow(sc, pts.R[k : k + 1], pts.w[k : k + 1], -args.duration, integrator="lgvi", max_samples=50)
    single = (time.perf_counter() - t0) / k1 * args.points
    out["lgvi_one_at_a_time_s"] = single
    # scipy DOP853 baseline (independent NumPy right-hand side)
    rhs = closed_loop_ode(mf.manifold_scenario(sc))
    ks = max(1, min(args.scipy, args.points))
    t0 = time.perf_counter()
    diffs = []
    for k in range(ks):
        y0 = np.concatenate([pts.R[k].ravel(), pts.w[k]])
        sol = solve_ivp(rhs, (0.0, -args.duration), y0, method="DOP853", rtol=1e-9, atol=1e-12)
        diffs.append(float(np.max(np.abs(sol.y[9:, -1] - flows["rk4"].w[k, -1]))))
    scipy_total = (time.perf_counter() - t0) / ks * args.points
    out["scipy_dop853_s"] = scipy_total
    out["scipy_vs_rk4_max_abs_omega_diff"] = max(diffs)
    dw = flows["lgvi"].w[:, -1] - flows["rk4"].w[:, -1]
    out["lgvi_vs_rk4_max_abs_omega_diff"] = float(np.max(np.abs(dw)))
    out["speedup_lgvi_vs_scipy"] = scipy_total / out["lgvi"]["wall_s"]
    out["speedup_lgvi_vs_one_at_a_time"] = single / out["lgvi"]["wall_s"]
    out["loadavg"] = os.getloadavg()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
