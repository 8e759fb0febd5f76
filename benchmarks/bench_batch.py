"""Throughput of the batched flow engine (pdav.integrate.batch) against the single-trajectory paths.

Run from the repository root::

    python benchmarks/bench_batch.py [--steps 1000] [--json bench_batch.json]

Everything is measured in this one process, on the same machine, one after the other:

1. a loop of ``scipy.integrate.solve_ivp`` calls (DOP853, rtol 1e-9, atol 1e-12, 2 x 0.01 s) on the same
   closed loop (pdav's NumPy right-hand side from the one model source,
   :func:`pdav.integrate.scipy_rhs.closed_loop_ode`), reported as
   equivalent fixed steps per second: simulated time / h / wall time;
2. pdav's single-trajectory paths: ``pdav.integrate.sample_flow`` (JAX, one state) and the
   Numba kernel ``pdav.integrate.compiled.run_chunk`` that ``pdav simulate`` uses;
3. the batched engines: the Numba kernel (the default; one compiled loop per trajectory,
   state in registers, chunks on one thread per core), then the JAX engine (vmapped
   ``lax.scan``) at several chunk sizes, threads, unroll factors and batch sizes;
4. memory per trajectory (XLA's memory analysis of one compiled chunk);
5. floating-point work per RKMK4 step, counted exactly for the Numba kernel
   (``benchmarks/count_flops.py``) and from the jaxpr for JAX, and the fraction of the
   machine's double-precision peak that is reached.

"Steps" are RKMK4 steps of single trajectories (one step of a batch of B is B steps).
The reference is held at R_d = I (the convergence-map setting), h = 5e-6 s.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from functools import partial
from pathlib import Path

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import jax
import jax.numpy as jnp
import numpy as np

import pdav
from pdav.integrate import batch, rkmk4_step, sample_flow
from pdav.model.params import Reference

H = 5e-6
SPIN = 1000.0


def states(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    q = pdav.fibonacci_sphere(n)
    R0 = batch.rotation_from_e3(q)
    w0 = np.zeros((n, 3))
    w0[:, 2] = SPIN
    w0[:, :2] = np.random.default_rng(seed).normal(scale=5.0, size=(n, 2))
    return R0, w0


def best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def bench_scipy(sc, n_traj: int, horizon: float) -> dict:
    from scipy.integrate import solve_ivp

    from pdav.integrate.scipy_rhs import closed_loop_ode

    f = closed_loop_ode(sc)  # pdav's NumPy right-hand side, from the one model source

    R0, w0 = states(n_traj, seed=1)
    t = time.perf_counter()
    nfev = 0
    for k in range(n_traj):
        sol = solve_ivp(f, (0.0, horizon), np.concatenate([R0[k].ravel(), w0[k]]),
                        method="DOP853", rtol=1e-9, atol=1e-12)  # fmt: skip
        nfev += sol.nfev
    wall = time.perf_counter() - t
    return {
        "trajectories": n_traj,
        "horizon_s": horizon,
        "wall_s": wall,
        "rhs_calls": nfev,
        "us_per_rhs_call": 1e6 * wall / nfev,
        "equivalent_steps_per_second": n_traj * horizon / H / wall,
    }


def bench_jax_single(sc, n_steps: int) -> dict:
    la = pdav.loop_arrays(sc)
    R0, w0 = states(1)

    def run():
        out = sample_flow(batch.flow_field, la, jnp.asarray(0.0), jnp.asarray(R0[0]),
                          jnp.asarray(w0[0]), jnp.asarray(H), 1, n_steps)  # fmt: skip
        jax.block_until_ready(out)

    run()
    wall = best_of(run)
    return {"steps": n_steps, "wall_s": wall, "steps_per_second": n_steps / wall}


def bench_numba_single(sc, n_steps: int) -> dict | None:
    try:
        from pdav.integrate import compiled
    except ImportError:
        return None
    packed = compiled.pack(pdav.loop_arrays(sc))
    R0, w0 = states(1)

    def run(n):
        return compiled.run_chunk(0.0, 0, R0[0].ravel().copy(), w0[0].copy(), H, 1, n, *packed)

    run(10)
    wall = best_of(lambda: run(n_steps))
    return {"steps": n_steps, "wall_s": wall, "steps_per_second": n_steps / wall}


def bench_batched(
    sc, chunk: int, n: int, n_steps: int, threads: int, unroll: int = 1, engine: str = "jax"
) -> dict:
    R0, w0 = states(n)
    s = batch.FlowSettings(horizon=n_steps * H, step=H, chunk_size=chunk, unroll=unroll, engine=engine)
    batch.batch_flow(sc, R0[:chunk], w0[:chunk], s, threads=1)  # compile
    wall = best_of(lambda: batch.batch_flow(sc, R0, w0, s, threads=threads))
    return {
        "engine": engine,
        "chunk": chunk,
        "trajectories": n,
        "threads": threads,
        "unroll": unroll,
        "steps": n * n_steps,
        "wall_s": wall,
        "steps_per_second": n * n_steps / wall,
    }


def bench_manifold_flows(cores: int, points: int = 10) -> list[dict]:
    """The manifold's flows on the one batched loop (``pdav.analysis.flows.manifold.flow``: saddle
    reduction, samples stored): the paper's saddle points, forward over 0.095 s (the CLI's
    ``t_forward``), LGVI at h = 1.25e-6 s and RKMK4 at 5e-6 s, on one thread and on one per
    core. Steps/s count every point's steps over the call's wall time (best of 3)."""
    from pdav.analysis.flows import manifold as mf

    sc = pdav.Scenario()
    pts = mf.saddle_points(sc, points)
    rows = []
    for integ, h in (("lgvi", 1.25e-6), ("rkmk4", 5e-6)):
        mf.flow(sc, pts.R, pts.w, 1e-4, h=h, integrator=integ)  # load the kernels
        n = points * round(0.095 / h)
        for threads in sorted({1, cores}):
            wall = best_of(partial(mf.flow, sc, pts.R, pts.w, 0.095, h=h, integrator=integ, threads=threads))
            rows.append({"integrator": integ, "points": points, "threads": threads, "steps": n,
                         "wall_s": wall, "steps_per_second": n / wall})  # fmt: skip
    return rows


_FLOP_PRIMS = {
    "add", "sub", "mul", "div", "neg", "max", "min", "abs", "sqrt", "rsqrt", "sin", "cos",
    "atan2", "exp", "log", "pow", "integer_pow", "square", "tan",
}  # fmt: skip
_TRANSCENDENTAL = {"sqrt", "rsqrt", "sin", "cos", "atan2", "exp", "log", "pow", "tan", "div"}
_OTHER = {"select_n", "lt", "gt", "le", "ge", "eq", "ne", "sign", "clamp"}


def count_jaxpr(jaxpr) -> tuple[int, int, int]:
    """Element-ops of a jaxpr: float arithmetic, of which divides/transcendentals, and
    compares/selects (not flops, but instructions all the same)."""
    flops = trans = other = 0
    for eqn in jaxpr.eqns:
        sub = eqn.params.get("jaxpr")
        if sub is not None:
            f, t, o = count_jaxpr(sub.jaxpr if hasattr(sub, "jaxpr") else sub)
            flops, trans, other = flops + f, trans + t, other + o
        name = eqn.primitive.name
        shape = eqn.outvars[0].aval.shape if eqn.outvars else ()
        size = int(np.prod(shape)) if shape else 1
        if name in _FLOP_PRIMS:
            flops += size
            trans += size if name in _TRANSCENDENTAL else 0
        elif name in _OTHER:
            other += size
    return flops, trans, other


def flops_per_step(sc, chunk: int) -> dict:
    la = pdav.loop_arrays(sc)
    f = partial(batch.flow_field, la)
    R0, w0 = states(chunk)

    def one(t, R, w):
        return rkmk4_step(f, t, R, w, jnp.asarray(H))

    jaxpr = jax.make_jaxpr(one)(jnp.asarray(0.0), jnp.asarray(R0[0]), jnp.asarray(w0[0]))
    fl, tr, other = count_jaxpr(jaxpr.jaxpr)
    # the reference state alone (shared by a whole chunk in the batched engine)
    ref_fl, _, _ = count_jaxpr(jax.make_jaxpr(partial(pdav.reference_state, la.ref))(jnp.asarray(0.0)).jaxpr)
    step_all = jax.jit(jax.vmap(one, in_axes=(None, 0, 0)))
    cost = step_all.lower(jnp.asarray(0.0), jnp.asarray(R0), jnp.asarray(w0)).compile().cost_analysis()
    if isinstance(cost, list):
        cost = cost[0]
    return {
        "jaxpr_flops_single": fl,
        "jaxpr_div_and_transcendentals_single": tr,
        "jaxpr_compares_selects_single": other,
        "jaxpr_flops_reference_per_stage": ref_fl,
        # each of the 4 stages evaluates the reference twice in the jaxpr (closed_loop_rhs
        # and flow_field's eq:dmet aux; XLA merges them); in a batch it is shared by the
        # chunk, so all 8 are subtracted. The dead aux of stages 2-4 (~100 flops) remains.
        "flops_per_batched_trajectory_step": fl - 8 * ref_fl,
        "xla_flops_per_trajectory_step": float(cost.get("flops", np.nan)) / chunk,
        "xla_transcendentals_per_trajectory_step": float(cost.get("transcendentals", np.nan)) / chunk,
        "xla_bytes_per_trajectory_step": float(cost.get("bytes accessed", np.nan)) / chunk,
        "note": "jaxpr count is one unbatched step incl. the reference evaluations; in a batch "
        "the reference is shared by the chunk, so it is subtracted; XLA's count also counts "
        "compares, selects and broadcasts",
    }


def cpu_peak() -> dict:
    ghz = np.nan
    try:
        with open("/proc/cpuinfo") as fh:
            mhz = [float(line.split(":")[1]) for line in fh if line.startswith("cpu MHz")]
        ghz = max(mhz) / 1000.0
    except (OSError, ValueError):
        pass
    try:
        with open("/proc/cpuinfo") as fh:
            flags = next(line for line in fh if line.startswith("flags"))
    except (OSError, StopIteration):
        flags = ""
    width = 8 if "avx512f" in flags else (4 if "avx2" in flags else 2)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    # 2 FMA pipes x `width` doubles x 2 flops (multiply + add) per cycle per core
    per_core = 2 * width * 2 * ghz
    return {"cores": cores, "ghz": ghz, "doubles_per_vector": width,
            "peak_gflops": per_core * cores, "assumption": "2 FMA units per core"}  # fmt: skip


def bench_identity_build(sc, n_traj: int = 64, n_steps: int = 2000, rounds: int = 5) -> dict:
    """The batched RKMK4 kernel's builds for the reference held at R_d = I, A/B in
    interleaved rounds, timed in CPU seconds of this thread (``time.thread_time``: other
    processes' load does not enter): the strict held build (the reference's state passed
    as numbers) against the identity build the engine runs (its state as constants,
    ``compiled.IDENTITY_FASTMATH``, one array for the plant and its perfect model). Also
    their largest difference in the final states."""
    from pdav.integrate import compiled
    from pdav.model.arrays import pack_scenario

    R0, w0 = states(n_traj)
    packed = pack_scenario(sc)
    build, iargs = compiled._args(packed, 0.0)
    assert build.get("identity"), "the benchmark scenario must hold R_d = I"
    rs = compiled._reference(0.0, packed[3], packed[4])
    runs = {
        "held_strict": (compiled.batch_kernels("rkmk4", True, "flow"), (*packed[:3], rs)),
        "identity": (compiled.batch_kernels("rkmk4", reduction="flow", **build), iargs),
    }

    def once(k, args, n):
        R, w = np.ascontiguousarray(R0.reshape(-1, 9)).copy(), w0.copy()
        ired = np.full((n_traj, 3), -1, dtype=np.int64)
        fred = np.tile([np.inf, -np.inf], (n_traj, 1))
        t = time.thread_time()
        k.batch_chunk(R, w, 0.0, 0, n, H, args, 1e-3, ired, fred, np.empty((0, 0, 0)), 0)
        return n_traj * n / (time.thread_time() - t), R, w

    for k, a in runs.values():
        once(k, a, 2)  # compile or load from the cache
    rates: dict = {name: [] for name in runs}
    final = {}
    for _ in range(rounds):
        for name, (k, a) in runs.items():
            r, R, w = once(k, a, n_steps)
            rates[name].append(r)
            final[name] = (R, w)
    med = {name: float(np.median(r)) for name, r in rates.items()}
    (Ra, wa), (Rb, wb) = final["held_strict"], final["identity"]
    return {
        "steps_per_cpu_second": med,
        "speedup": med["identity"] / med["held_strict"],
        "max_abs_diff_R": float(np.abs(Ra - Rb).max()),
        "max_abs_diff_omega": float(np.abs(wa - wb).max()),
        "trajectories": n_traj,
        "steps": n_steps,
    }


def _numba_flops() -> int:
    """Floating-point operations of one step of the Numba batch kernel (count_flops.py)."""
    import subprocess
    import sys

    res = subprocess.run(
        [sys.executable, str(Path(__file__).with_name("count_flops.py"))],
        capture_output=True,
        text=True,
        check=True,
    )
    return int(json.loads(res.stdout)["per_step"]["flops"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=1000, help="steps per trajectory (batched runs)")
    ap.add_argument("--json", default=None, help="also write the results to this JSON file")
    ap.add_argument("--manifold", action="store_true", help="only the manifold flows (bench_manifold_flows)")
    args = ap.parse_args()
    if args.manifold:
        for row in bench_manifold_flows(os.cpu_count() or 1):
            print(json.dumps(row), flush=True)
        return
    sc = dataclasses.replace(pdav.Scenario(), reference=Reference(segments=(), hold=1.0))
    out: dict = {"machine": platform.processor() or platform.machine(), "jax": jax.__version__,
                 "devices": [str(d) for d in jax.devices()], "h_s": H}  # fmt: skip
    out["peak"] = cpu_peak()
    print("peak", out["peak"], flush=True)
    out["scipy_solve_ivp"] = bench_scipy(sc, n_traj=2, horizon=1e-2)
    print("scipy", out["scipy_solve_ivp"], flush=True)
    out["jax_single"] = bench_jax_single(sc, 2000)
    print("jax single", out["jax_single"], flush=True)
    out["numba_single"] = bench_numba_single(sc, 20000)
    print("numba single", out["numba_single"], flush=True)
    n = args.steps
    # the Numba engine (the default for rkmk4): one loop per trajectory, state in registers
    cores = out["peak"]["cores"] or 1
    nrows = []
    for threads in sorted({1, cores}):
        nrows.append(bench_batched(sc, 256, 256 * cores * 4, 4 * n, threads=threads, engine="numba"))
        print("numba batched", nrows[-1], flush=True)
    out["numba_engine"] = nrows
    out["identity_build"] = bench_identity_build(sc)
    print("identity build", out["identity_build"], flush=True)
    rows = []
    for chunk in (8, 64, 256, 512, 1024, 2048):
        rows.append(bench_batched(sc, chunk, chunk, n, threads=1))
        print("batched", rows[-1], flush=True)
    out["chunk_scan_1thread"] = rows
    best = max(rows, key=lambda r: r["steps_per_second"])["chunk"]
    cores = out["peak"]["cores"] or 1
    # threads x unroll at the best chunk, measured in interleaved rounds (best of 3) so
    # that load from other processes hits every configuration alike
    configs = [(t, u) for t in sorted({1, cores}) for u in (1, 2)]
    n_traj = best * cores * 4
    R0, w0 = states(n_traj)
    walls: dict = {c: [] for c in configs}
    for c in configs:  # compile each unroll once
        s = batch.FlowSettings(horizon=n * H, step=H, chunk_size=best, unroll=c[1], engine="jax")
        batch.batch_flow(sc, R0[:best], w0[:best], s, threads=1)
    for _ in range(3):
        for t, u in configs:
            s = batch.FlowSettings(horizon=n * H, step=H, chunk_size=best, unroll=u, engine="jax")
            t0 = time.perf_counter()
            batch.batch_flow(sc, R0, w0, s, threads=t)
            walls[(t, u)].append(time.perf_counter() - t0)
    out["threads_unroll"] = [
        {"chunk": best, "trajectories": n_traj, "threads": t, "unroll": u,
         "wall_s": min(walls[(t, u)]), "steps_per_second": n_traj * n / min(walls[(t, u)])}
        for t, u in configs
    ]  # fmt: skip
    for r in out["threads_unroll"]:
        print("threads/unroll", r, flush=True)
    t_best, u_best = max(configs, key=lambda c: -min(walls[c]))
    rows = []
    for mult in (1, 4, 16):
        rows.append(
            bench_batched(sc, best, best * cores * mult, n, threads=t_best, unroll=u_best, engine="jax")
        )
        print("scaling", rows[-1], flush=True)
    out["batch_scaling"] = rows
    mem = []
    for chunk in (64, best, 2048):
        s = batch.FlowSettings(horizon=n * H, step=H, chunk_size=chunk, engine="jax")
        mem.append(batch.memory_per_trajectory(sc, s))
    out["memory"] = mem
    print("memory", mem, flush=True)
    out["flops"] = flops_per_step(sc, best)
    print("flops", out["flops"], flush=True)
    top_jax = max(r["steps_per_second"] for r in out["batch_scaling"] + out["threads_unroll"])
    top = max(r["steps_per_second"] for r in out["numba_engine"])
    numba_flops = _numba_flops()
    gflops = top * numba_flops / 1e9
    out["summary"] = {
        "best_steps_per_second": top,
        "best_jax_engine_steps_per_second": top_jax,
        "numba_flops_per_step": numba_flops,
        "goal_steps_per_second": 1e7,
        "fraction_of_goal": top / 1e7,
        "achieved_gflops": gflops,
        "fraction_of_peak": gflops / out["peak"]["peak_gflops"],
        "speedup_vs_scipy": top / out["scipy_solve_ivp"]["equivalent_steps_per_second"],
        "speedup_vs_jax_single": top / out["jax_single"]["steps_per_second"],
        "speedup_vs_numba_single": (top / out["numba_single"]["steps_per_second"])
        if out["numba_single"]
        else None,
    }
    print(json.dumps(out["summary"], indent=2))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2, default=float)


if __name__ == "__main__":
    main()
