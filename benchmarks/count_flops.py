"""Count the floating-point operations of one RKMK4 step of the batched kernel, exactly.

The kernels are built from source modules over rebindable primitives
(:mod:`pdav._rebind`), so the same text can run over a number type that counts what it
does: every ``+ - * /`` and comparison of two floats is one operation, ``sqrt``/``sin``/
``cos`` are counted apart (each is tens of instructions; they are not in the peak figure).
Both sides of every ``select`` are evaluated, as in the compiled kernel; ``branch`` takes
one side, as Numba does (Rodrigues' polynomial below pi/4, so no sine is counted).

    python benchmarks/count_flops.py                  # the held-reference flow field (basin)
    python benchmarks/count_flops.py --rate 2.6e6     # also the fraction of FP64 peak
    python benchmarks/count_flops.py --sampled        # the sampled loop's held-command step

The sampled loop's step (``--sampled``: RKMK4 over ``held_omega_dot``, the actuator's lag
on all three axes, as in the shipped Monte Carlo campaign) calls ``exp``; the SIMD lanes
compute it in ``VECTOR_EXP_FLOPS`` operations (:mod:`pdav.model.vector_exp`: four
comparisons, the reduction's seven, Horner's 26, the scaling's two), counted in.

The peak assumed for ``--rate`` (steps/s on one core) is the machine's: GHz x FLOPs/cycle
(``--ghz``, ``--flops-per-cycle``; 2.6 GHz and 32 = two 512-bit FMA units for the Xeon
this project's figures were measured on).
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from pdav._rebind import build_backend
from pdav.integrate import kernel_source
from pdav.io.scenario import paper_scenario
from pdav.model import equations
from pdav.model.arrays import pack_loop
from pdav.model.closed_loop import loop_arrays
from pdav.model.params import Reference
from pdav.model.vector_exp import VECTOR_EXP_FLOPS

COUNT = {"flops": 0, "sqrt": 0, "sin": 0, "cos": 0, "exp": 0}


class F(float):
    """A float that counts the arithmetic done with it."""

    def _op(self, other, fn):
        COUNT["flops"] += 1
        return F(fn(float(self), float(other)))

    def __add__(self, o):
        return self._op(o, float.__add__)

    def __radd__(self, o):
        return F(o)._op(self, float.__add__)

    def __sub__(self, o):
        return self._op(o, float.__sub__)

    def __rsub__(self, o):
        return F(o)._op(self, float.__sub__)

    def __mul__(self, o):
        return self._op(o, float.__mul__)

    def __rmul__(self, o):
        return F(o)._op(self, float.__mul__)

    def __truediv__(self, o):
        return self._op(o, float.__truediv__)

    def __rtruediv__(self, o):
        return F(o)._op(self, float.__truediv__)

    def __neg__(self):
        return F(-float(self))  # a sign flip, folded into the next operation

    def __pow__(self, n):
        COUNT["flops"] += int(n) - 1
        return F(float(self) ** n)

    def __lt__(self, o):
        COUNT["flops"] += 1
        return float(self) < float(o)

    def __gt__(self, o):
        COUNT["flops"] += 1
        return float(self) > float(o)

    def __ge__(self, o):
        COUNT["flops"] += 1
        return float(self) >= float(o)


def _fn(name, f):
    def g(x):
        COUNT[name] += 1
        return F(f(float(x)))

    return g


def counting_primitives() -> dict:
    return {
        "sqrt": _fn("sqrt", math.sqrt),
        "sin": _fn("sin", math.sin),
        "cos": _fn("cos", math.cos),
        "exp": _fn("exp", math.exp),
        "select": lambda c, a, b: a if c else b,
        "fmin": lambda a, b: a if a < b else b,
        "fmax": lambda a, b: a if a > b else b,
    }


def sampled_step_flops() -> int:
    """Flops of one RKMK4 step of the sampled loop's held-command plant (a lag on each
    axis, no rate limit), its ``exp`` as the lanes compute it."""
    eq = build_backend(equations, counting_primitives())
    plant = np.array([F(x) for x in pack_loop(loop_arrays(paper_scenario()))[0]])
    act = (F(2 * math.pi * 1000.0), F(math.inf), F(0.3), F(0.3), F(0.3))
    z0, c = (F(0.01), F(-0.02), F(0.0)), (F(0.1), F(0.05), F(-0.1))

    def field(s, R, w, a):
        return eq.held_omega_dot(plant, R, w, z0, c, s, act, True, False), 0.0

    prims = {n: getattr(eq, n) for n in equations.__all__ if n in vars(kernel_source)}
    prims.update(field=field, diag_zero=None, diag_max=None, N_DIAG=6, prange=range)
    k = build_backend(kernel_source, prims)
    R = tuple(F(x) for x in np.eye(3).ravel())
    for key in COUNT:
        COUNT[key] = 0
    k.rkmk4_step(F(1e-5), R, (F(1.0), F(-2.0), F(1000.0)), F(1e-5), None)
    return COUNT["flops"] + VECTOR_EXP_FLOPS * COUNT["exp"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=None, help="measured steps/s on one core")
    ap.add_argument("--ghz", type=float, default=2.6)
    ap.add_argument("--flops-per-cycle", type=float, default=32.0)
    ap.add_argument("--sampled", action="store_true", help="the sampled loop's step instead")
    args = ap.parse_args()
    if args.sampled:
        flops = sampled_step_flops()
        print(json.dumps({"per_step": {**COUNT, "flops_with_lane_exp": flops}}, indent=2))
        return
    eq = build_backend(equations, counting_primitives())

    sc = paper_scenario()
    held = loop_arrays(type(sc)(reference=Reference(segments=(), hold=1.0)))
    plant, model, gains, ref, r_start = (
        np.array([F(x) for x in a.ravel()]).reshape(a.shape) for a in pack_loop(held)
    )
    rs = eq.reference(F(0.0), ref, r_start)

    def field(t, R, w, a):
        wdot, psi, _, _ = eq.closed_loop_at(R, w, plant, model, gains, *rs)
        return wdot, eq.flow_distances(R, w, rs[1], rs[3], psi)

    prims = {n: getattr(eq, n) for n in equations.__all__ if n in vars(kernel_source)}
    prims.update(field=field, diag_zero=None, diag_max=None, N_DIAG=6, prange=range)
    k = build_backend(kernel_source, prims)
    R = tuple(F(x) for x in np.eye(3).ravel())
    w = (F(1.0), F(-2.0), F(1000.0))
    red = (-1, -1, F(math.inf), -1, F(-math.inf))
    for key in COUNT:
        COUNT[key] = 0
    R1, w1, aux = k.rkmk4_step(F(0.0), R, w, F(5e-6), None)
    k.flow_reduce(red, 0, None, aux, 0.0, F(1e-3))
    out = {"per_step": dict(COUNT), "kernel": "held-reference flow field + RKMK4 + reductions"}
    if args.rate:
        peak = args.ghz * 1e9 * args.flops_per_cycle
        out["rate_steps_per_s_one_core"] = args.rate
        out["gflops_per_s_one_core"] = COUNT["flops"] * args.rate / 1e9
        out["fraction_of_fp64_peak"] = COUNT["flops"] * args.rate / peak
        out["peak_gflops_one_core"] = peak / 1e9
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
