"""GPU path: the JAX batched engine on the default JAX device against the Numba CPU engine.

Both integrate the same closed loop (the one model source, held reference R_d = I,
RKMK4 at h = 5e-6 s) for the same initial states; the JAX engine is
:func:`pdav.integrate.batch.batch_flow_chunk` (vmapped ``lax.scan``, what runs on a GPU
when JAX sees one), the CPU engine :func:`pdav.integrate.compiled.batch_run` on one
thread per core. Measured in this one process, one after the other:

- steps/s of each engine over batch sizes 2^8 .. 2^20 (``--max-log2``);
- the JAX engine in float64 and in float32 (inputs cast; the output dtype is reported,
  so a silent promotion back to float64 would show), with the float32 error against
  float64 at the horizon;
- the batch size where the GPU overtakes the CPU engine.

    python benchmarks/bench_gpu.py                      # on a machine with a CUDA jaxlib
    python benchmarks/bench_gpu.py --max-log2 14        # quick look on a CPU-only machine

Prints one JSON object. On a CPU-only machine the "GPU" rows are XLA-CPU and say so.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from concurrent.futures import ThreadPoolExecutor

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import jax
import jax.numpy as jnp
import numpy as np

import pdav
from pdav.analysis.flows.basin import fibonacci_sphere
from pdav.integrate import batch, compiled
from pdav.model.closed_loop import loop_arrays
from pdav.model.params import Reference

H = 5e-6


def states(n: int):
    R0 = batch.rotation_from_e3(fibonacci_sphere(n))
    w0 = np.zeros((n, 3))
    w0[:, 2] = 1000.0
    return R0, w0


def jax_run(la, R0, w0, n_steps: int, dtype) -> tuple[float, np.ndarray]:
    cast = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), la)
    args = (cast, jnp.asarray(R0, dtype), jnp.asarray(w0, dtype), jnp.asarray(0.0, dtype))
    rest = (jnp.asarray(H, dtype), jnp.asarray(1e-3, dtype))
    out = batch.batch_flow_chunk(*args, *rest, n_steps=n_steps)  # compile
    jax.block_until_ready(out)
    t = time.perf_counter()
    out = batch.batch_flow_chunk(*args, *rest, n_steps=n_steps)
    jax.block_until_ready(out)
    return time.perf_counter() - t, np.asarray(out[0])


def numba_run(packed, R0, w0, n_steps: int, threads: int) -> float:
    parts = np.array_split(np.arange(len(R0)), threads)
    compiled.batch_run(R0[:2], w0[:2], 0.0, H, 1e-3, 2, packed)  # load the kernel
    t = time.perf_counter()
    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(lambda ix: compiled.batch_run(R0[ix], w0[ix], 0.0, H, 1e-3, n_steps, packed), parts))
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200, help="steps per trajectory")
    ap.add_argument("--max-log2", type=int, default=20, help="largest batch 2^k")
    args = ap.parse_args()
    sc = dataclasses.replace(pdav.Scenario(), reference=Reference(segments=(), hold=1.0))
    la = loop_arrays(sc)
    packed = compiled.pack(la)
    threads = os.cpu_count() or 1
    dev = jax.devices()[0]
    out: dict = {"jax_device": str(dev), "platform": dev.platform, "cpu_threads": threads, "rows": []}
    overtake = None
    for k in range(8, args.max_log2 + 1, 2):
        n = 2**k
        R0, w0 = states(n)
        t64, R64 = jax_run(la, R0, w0, args.steps, jnp.float64)
        t32, R32 = jax_run(la, R0, w0, args.steps, jnp.float32)
        tcpu = numba_run(packed, R0, w0, args.steps, threads)
        row = {
            "batch": n,
            "jax_f64_steps_per_s": n * args.steps / t64,
            "jax_f32_steps_per_s": n * args.steps / t32,
            "jax_f32_output_dtype": str(R32.dtype),
            "f32_max_abs_R_error": float(np.max(np.abs(R32.astype(float) - R64))),
            "numba_cpu_steps_per_s": n * args.steps / tcpu,
        }
        out["rows"].append(row)
        print(json.dumps(row), flush=True)
        if overtake is None and row["jax_f64_steps_per_s"] > row["numba_cpu_steps_per_s"]:
            overtake = n
    out["batch_where_jax_f64_overtakes_cpu"] = overtake
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
