"""Throughput of the sampled loop's engines: the Numba kernel against the JAX ``lax.scan``.

Run from the repository root::

    python benchmarks/bench_sampled.py [--duration 0.5] [--runs 16] [--json bench_sampled.json]

Measured in this one process, one after the other, on the paper scenario sampled at 2 kHz
with a delay of 0.2 periods, an actuator lag and gyro noise (the path every hardware
analysis takes), compilation excluded (each engine runs once first):

1. ``simulate_sampled(engine="jax")``: the ``lax.scan`` form (:mod:`pdav.integrate.sampled`);
2. ``simulate_sampled(engine="numba")``: one compiled loop (:mod:`pdav.integrate.sampled_kernels`);
3. ``simulate_sampled_batch`` of ``--runs`` runs that differ in their noise seed, on one
   thread per CPU (Monte Carlo campaigns and torque-limited basin maps).

Reported: RKMK4 steps per second (steps per sample x samples / wall time) and ratios
against the JAX engine; the records of the two single-run engines are compared.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform

import numpy as np
from bench_batch import best_of  # the best-of-N timer of the batch benchmark

from pdav.integrate.sampled_batch import simulate_sampled_batch
from pdav.integrate.sampled_loop import simulate_sampled
from pdav.io.scenario import paper_scenario
from pdav.model.implementation import Actuator, Implementation, Sensors


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=0.5, help="simulated time per run (s)")
    ap.add_argument("--runs", type=int, default=16, help="runs of the batch")
    ap.add_argument("--json", default=None, help="write the numbers to this file")
    a = ap.parse_args()

    sc = dataclasses.replace(
        paper_scenario(),
        implementation=Implementation(2000.0, delay=1e-4),
        actuator=Actuator(bandwidth_hz=400.0),
        sensors=Sensors(gyro_noise_density=1e-3, seed=1),
    )
    jax_run = lambda: simulate_sampled(sc, duration=a.duration, engine="jax")  # noqa: E731
    nb_run = lambda: simulate_sampled(sc, duration=a.duration)  # noqa: E731
    r_jax, r_nb = jax_run(), nb_run()  # compile both
    steps = r_nb.steps_per_sample * (r_nb.t.size - 1)
    t_jax, t_nb = best_of(jax_run), best_of(nb_run)
    scs = [dataclasses.replace(sc, sensors=dataclasses.replace(sc.sensors, seed=s)) for s in range(a.runs)]
    simulate_sampled_batch(scs[:1], duration=a.duration)
    t_batch = best_of(lambda: simulate_sampled_batch(scs, duration=a.duration), repeat=2)
    diff = float(np.max(np.abs(r_jax.omega - r_nb.omega)) / np.max(np.abs(r_jax.omega)))
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    out = {
        "machine": f"{platform.processor() or platform.machine()}, {cpus} CPUs",
        "steps_per_run": steps,
        "jax_steps_per_s": steps / t_jax,
        "numba_steps_per_s": steps / t_nb,
        "batch_steps_per_s": a.runs * steps / t_batch,
        "numba_over_jax": t_jax / t_nb,
        "batch_over_jax": (a.runs * t_jax) / t_batch,
        "max_rel_diff_omega": diff,
    }
    print(f"sampled loop, {steps} RKMK4 steps a run ({a.duration} s at 2 kHz), {out['machine']}")
    print(f"  JAX lax.scan        {out['jax_steps_per_s']:10.3g} steps/s   1.0x")
    print(f"  Numba, one run      {out['numba_steps_per_s']:10.3g} steps/s   {out['numba_over_jax']:.1f}x")
    print(f"  Numba, {a.runs} runs   {out['batch_steps_per_s']:10.3g} steps/s   {out['batch_over_jax']:.1f}x")
    print(f"  engines agree: max |d omega| / max |omega| = {diff:.2g}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
