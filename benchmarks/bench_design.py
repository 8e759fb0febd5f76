"""The robust-gain search of ``pdav design`` against a plain per-point NumPy search.

Run from the repository root::

    python benchmarks/bench_design.py [--points 48]

Both search the same ``(Lambda/eta, gamma)`` log grid of the paper's vehicle at 5 kHz
(6 dB, +50 us, +-20 %), in this one process, after one warm-up of each:

1. the reference: at each grid point and each uncertainty point, the autodiff gain ``K`` of
   those gains, the one-sample map ``M`` from the ZOH (``pdav.analysis.sampled.zoh``), and
   its spectral radius, one at a time;
2. pdav's: the affine map ``M = C0 + k L(K(a, gamma))`` with ``K`` bilinear
   (``pdav.analysis.robustness.gain_design``), the plane as one batch of eigenvalue problems.

Reported: seconds for the grid, the ratio, and the largest difference of the two ``sigma``
grids (they must agree to rounding). Then the whole ``pdav.design`` (search, minimum rate,
rate curve, confirmation by simulation) once compiled, and the confirmation's manoeuvres
as one batch against one run after another.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from pdav.analysis.robustness.design import design
from pdav.analysis.robustness.design_confirm import STEPS, manoeuvre_runs
from pdav.analysis.robustness.gain_design import design_problem, scaled_inertia_plant
from pdav.analysis.sampled.sampled_map import LoopPoint, controller_gain
from pdav.analysis.sampled.zoh import _loop_matrix, body_plant_model, spectral_radius
from pdav.integrate.sampled_batch import simulate_sampled_batch
from pdav.integrate.sampled_loop import simulate_sampled
from pdav.io.scenario import parse_scenario
from pdav.model.params import Gains


def reference_sigma(sc, prob, a_grid, g_grid) -> np.ndarray:
    """sigma at every grid point, the plain way."""
    pt0 = LoopPoint(sc, sc.reference.spin, prob.sample_rate, sc.sampled_implementation.delay)
    A0, B0 = body_plant_model(sc.plant, pt0.spin)
    out = np.empty((len(g_grid), len(a_grid)))
    for i, g in enumerate(g_grid):
        for j, a in enumerate(a_grid):
            gains = Gains(Lambda=a * sc.gains.eta, eta=sc.gains.eta, gamma=g)
            K = controller_gain(LoopPoint(dataclasses.replace(sc, gains=gains), pt0.spin, 1.0))
            worst = 0.0
            for p in prob.points:
                A, B, pt = A0, B0, pt0
                if p.kind == "delay":
                    pt = dataclasses.replace(pt0, delay=p.value)
                if p.kind == "inertia":
                    A, B = body_plant_model(scaled_inertia_plant(sc.plant, p.value), pt0.spin)
                worst = max(worst, spectral_radius(_loop_matrix(A, B, p.scale * K, pt, "expm")))
            out[i, j] = -np.log(worst) * prob.sample_rate
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=48, help="grid points per axis")
    args = ap.parse_args()
    spec = {"gain_margin_db": 6.0, "delay_margin_s": 5e-5, "inertia_uncertainty": 0.2}
    sc = parse_scenario({"implementation": {"sample_rate": 5000.0}, "design": spec})
    prob = design_problem(sc)
    T = prob.period
    a = np.geomspace(1e-4 / T, 2 / T, args.points)
    g = np.geomspace(1e-4 / T, 2 / T, args.points)
    reference_sigma(sc, prob, a[:2], g[:2])  # warm-up: the JAX gain and the plant compile
    t = time.perf_counter()
    ref = reference_sigma(sc, prob, a, g)
    t_ref = time.perf_counter() - t
    A, G = np.meshgrid(a, g)
    prob.decay(A, G)
    t = time.perf_counter()
    ours = prob.decay(A, G)[0]
    t_ours = time.perf_counter() - t
    diff = float(np.max(np.abs(ours - ref)) / np.max(np.abs(ref)))
    print(f"grid {args.points} x {args.points}, {len(prob.points)} uncertainty points")
    print(f"  reference (per point): {t_ref:.2f} s")
    print(f"  pdav (affine, batched): {t_ours:.3f} s   ratio {t_ref / t_ours:.0f}x")
    print(f"  max |d sigma| / max |sigma| {diff:.1e}")
    design(sc)
    t = time.perf_counter()
    d = design(sc)
    print(f"pdav.design (compiled): {time.perf_counter() - t:.2f} s; sigma {d.decay_rate:.4g} 1/s")
    confirmation_runs(prob, d.gains)


def confirmation_runs(prob, gains: Gains, repeat: int = 3) -> None:
    """The confirmation's manoeuvres (each family's worst point and the nominal one, 48 steps
    a period) as ``confirm_design`` runs them, one batch of the sampled engine, against the
    same runs one after another (``simulate_sampled``), best of ``repeat``; the same numbers."""
    runs = manoeuvre_runs(prob, gains).scenarios
    simulate_sampled_batch(runs, steps_per_sample=STEPS)  # compiled, or loaded
    t_batch, t_one = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        batch = simulate_sampled_batch(runs, steps_per_sample=STEPS)
        t_batch.append(time.perf_counter() - t)
        t = time.perf_counter()
        one = [simulate_sampled(r, steps_per_sample=STEPS) for r in runs]
        t_one.append(time.perf_counter() - t)
    same = all(np.array_equal(batch.Psi[k], r.Psi) for k, r in enumerate(one))
    print(
        f"confirmation's {len(runs)} manoeuvres: one batch {min(t_batch):.3f} s, one after another "
        f"{min(t_one):.3f} s, ratio {min(t_one) / min(t_batch):.2f}x; the same Psi: {same}"
    )


if __name__ == "__main__":
    main()
