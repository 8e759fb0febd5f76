"""Benchmark: pdav's paper-scenario simulation against scipy solve_ivp (DOP853).

Both integrate the same closed loop (true plant under eq:u, paper reference) from the
paper's start over the same window. The scipy baseline uses pdav's NumPy right-hand side
(:func:`pdav.integrate.scipy_rhs.closed_loop_ode`: the one model source over NumPy; state:
the 9 entries of R and omega), so both time the same equations. Each result's
error is measured against a tight adaptive reference (diffrax Dopri8, rtol = atol = 1e-12)
at the output samples.

    python benchmarks/bench_simulate.py            # window 0.5 s (scipy needs ~10 s)
    python benchmarks/bench_simulate.py --window 4.5

Speeds are reported per simulated second and as a ratio measured in this one process.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy.integrate import solve_ivp

from pdav.integrate import adaptive_flow
from pdav.integrate.scipy_rhs import closed_loop_ode
from pdav.integrate.simulate import initial_state, simulate
from pdav.io.scenario import paper_scenario
from pdav.model.closed_loop import closed_loop_rhs, loop_arrays


def errors(R, w, R_ref, w_ref):
    return {
        "max_rel_omega_error": float(np.abs(w - w_ref).max() / np.abs(w_ref).max()),
        "max_R_error": float(np.abs(R - R_ref).max()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window", type=float, default=0.5, help="simulated seconds (s)")
    ap.add_argument("--rtol", type=float, default=1e-9, help="scipy DOP853 rtol")
    args = ap.parse_args()
    sc = paper_scenario()
    T = args.window
    R0, w0 = initial_state(sc)
    fs = sc.integrator.sample_rate
    ts = np.arange(1, int(round(T * fs)) + 1) / fs

    # tight reference
    def field(la, t, R, w):
        return closed_loop_rhs(la, t, R, w), None

    tic = time.perf_counter()
    R_ref, w_ref, n_ref = adaptive_flow(field, loop_arrays(sc), 0.0, R0, w0, ts, rtol=1e-12, atol=1e-12)
    t_ref = time.perf_counter() - tic
    R_ref, w_ref = np.asarray(R_ref), np.asarray(w_ref)

    # pdav (Numba RKMK4, h = 5e-6 s); one warm-up run loads/compiles the kernel
    simulate(sc, duration=min(T, 0.01))
    tic = time.perf_counter()
    res = simulate(sc, duration=T)
    t_pdav_total = time.perf_counter() - tic
    t_pdav = res.wall_time
    e_pdav = errors(res.R[1:], res.omega[1:], R_ref, w_ref)

    # scipy DOP853 with the NumPy right-hand side
    rhs = closed_loop_ode(sc)
    y0 = np.concatenate([R0.reshape(9), w0])
    tic = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, T), y0, method="DOP853", rtol=args.rtol, atol=args.rtol * 1e-3, t_eval=ts)
    t_scipy = time.perf_counter() - tic
    e_scipy = errors(sol.y[:9].T.reshape(-1, 3, 3), sol.y[9:].T, R_ref, w_ref)

    # one call of each right-hand side (the per-call cost the DESIGN notes quote)
    n_calls = 2000
    tic = time.perf_counter()
    for _ in range(n_calls):
        rhs(0.3, y0)
    us_numpy = (time.perf_counter() - tic) / n_calls * 1e6

    out = {
        "window_s": T,
        "pdav": {
            "integration_s": t_pdav,
            "total_s": t_pdav_total,
            "s_per_simulated_s": t_pdav / T,
            "steps": res.steps,
            "step": res.step,
            **e_pdav,
            "orthogonality_error": res.orthogonality_error,
        },  # fmt: skip
        "scipy_dop853": {
            "s": t_scipy,
            "s_per_simulated_s": t_scipy / T,
            "nfev": int(sol.nfev),
            "rtol": args.rtol,
            **e_scipy,
        },  # fmt: skip
        "speedup_integration": t_scipy / t_pdav,
        "speedup_total": t_scipy / t_pdav_total,
        "numpy_rhs_us_per_call": us_numpy,
        "reference": {"method": "diffrax Dopri8 rtol=atol=1e-12", "steps": n_ref, "s": t_ref},
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
