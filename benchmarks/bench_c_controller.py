"""Cost of one call of the exported C controller (``pdav export c``), double and float.

Run from the repository root::

    python benchmarks/bench_c_controller.py [--calls 1000000] [--repeat 5] [--json out.json]

Exports the paper scenario's controller, compiles it with a small C driver
(``cc -std=c99 -O2 -ffp-contract=off``, the porting guide's flags) and times, in that one
program, ``--calls`` calls of ``pdav_control`` and of ``pdav_control_f32`` on 1024 distinct
states near the tracking regime (so nothing is hoisted out of the loop; the three torques
summed, so none is dropped as dead code), best of
``--repeat``. The baseline, in this same script: the Numba build of the model source's
``control_torque`` (what pdav's kernels call) timed the same way in a compiled loop.
Reported: ns per call and the ratios. Prints the CPU model and its vector flags.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import numba as nb
import numpy as np
from scipy.spatial.transform import Rotation

from pdav.integrate.c_controller import find_compiler
from pdav.io.scenario import paper_scenario, scenario_digest
from pdav.model.arrays import pack_scenario
from pdav.model.backends import numba_backend
from pdav.model.c_controller import controller_c

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "pdav_controller.h"
#define N 1024
static double now(void) {
    struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec;
}
int main(int argc, char **argv) {
    long calls = atol(argv[1]); int repeat = atoi(argv[2]);
    static double in[N][33]; static float inf_[N][33];
    FILE *f = fopen(argv[3], "rb");
    if (!f || fread(in, sizeof(double), N * 33, f) != (size_t)(N * 33)) return 2;
    fclose(f);
    for (int i = 0; i < N; i++) for (int j = 0; j < 33; j++) inf_[i][j] = (float)in[i][j];
    double best_d = 1e30, best_f = 1e30, acc = 0.0; float accf = 0.0f;
    for (int r = 0; r < repeat; r++) {
        double u[3]; float uf[3];
        double t0 = now();
        for (long k = 0; k < calls; k++) { double *x = in[k & (N - 1)];
            pdav_control(x, x + 9, x + 12, x + 21, x + 24, x + 27, x + 30, u); acc += u[0] + u[1] + u[2]; }
        double t1 = now();
        for (long k = 0; k < calls; k++) { float *x = inf_[k & (N - 1)];
            pdav_control_f32(x, x + 9, x + 12, x + 21, x + 24, x + 27, x + 30, uf);
            accf += uf[0] + uf[1] + uf[2]; }
        double t2 = now();
        if (t1 - t0 < best_d) best_d = t1 - t0;
        if (t2 - t1 < best_f) best_f = t2 - t1;
    }
    printf("%.6g %.6g %g\n", 1e9 * best_d / calls, 1e9 * best_f / calls, acc + (double)accf);
    return 0;
}
"""


def _inputs(n: int = 1024) -> np.ndarray:
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(n):
        R_d = Rotation.random(random_state=rng).as_matrix()
        R = R_d @ Rotation.from_rotvec(rng.normal(scale=1e-4, size=3)).as_matrix()
        w = np.array([0.0, 0.0, 1000.0]) + rng.normal(scale=1e-2, size=3)
        rows.append(np.concatenate([R.ravel(), w, R_d.ravel(), R_d[:, 2], rng.normal(size=3) * 1e-2,
                                    [0.0, 0.0, 1000.0], [0.0, 0.0, 0.0]]))  # fmt: skip
    return np.ascontiguousarray(rows)


def _numba_ns(x: np.ndarray, calls: int, repeat: int) -> float:
    nbk = numba_backend()
    _, model, gains, _, _ = pack_scenario(paper_scenario())
    control = nbk.control_torque

    @nb.njit
    def loop(x, calls, model, gains):
        acc = 0.0
        n = x.shape[0]
        for k in range(calls):
            r = x[k % n]
            u = control(model, gains, (r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8]),
                        (r[9], r[10], r[11]),
                        (r[12], r[13], r[14], r[15], r[16], r[17], r[18], r[19], r[20]),
                        (r[21], r[22], r[23]), (r[24], r[25], r[26]), (r[27], r[28], r[29]),
                        (r[30], r[31], r[32]))[0]  # fmt: skip
            acc += u[0] + u[1] + u[2]  # all three: none is dropped as dead code
        return acc

    loop(x, 10, model, gains)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        loop(x, calls, model, gains)
        best = min(best, time.perf_counter() - t0)
    return 1e9 * best / calls


def _cpu() -> str:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or platform.machine()
    lines = text.splitlines()
    model = next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")), "?")
    flags = next((ln.split(":", 1)[1].split() for ln in lines if ln.startswith("flags")), [])
    vec = [f for f in ("sse4_2", "avx", "avx2", "fma", "avx512f") if f in flags]
    return f"{model} ({', '.join(vec)})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    cc = find_compiler()
    if cc is None:
        raise SystemExit("no C compiler: install gcc or set CC")
    sc = paper_scenario()
    code = controller_c(sc, scenario_digest(sc))
    x = _inputs()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "pdav_controller.h").write_text(code.header)
        (d / "pdav_controller.c").write_text(code.source)
        (d / "main.c").write_text(DRIVER)
        (d / "in.bin").write_bytes(x.tobytes())
        flags = ["-std=c99", "-O2", "-ffp-contract=off"]
        subprocess.run([*cc, *flags, "-D_POSIX_C_SOURCE=199309L", "-o", str(d / "bench"), str(d / "main.c"),
                        str(d / "pdav_controller.c"), "-lm"], check=True)  # fmt: skip
        out = subprocess.run([str(d / "bench"), str(a.calls), str(a.repeat), str(d / "in.bin")],
                             check=True, capture_output=True, text=True).stdout.split()  # fmt: skip
    ns_d, ns_f = float(out[0]), float(out[1])
    ns_nb = _numba_ns(x, a.calls, a.repeat)
    res = {
        "cpu": _cpu(),
        "compiler": " ".join(cc),
        "calls": a.calls,
        "ns_per_call_c_double": ns_d,
        "ns_per_call_c_float": ns_f,
        "ns_per_call_numba_model": ns_nb,
        "ratio_numba_over_c_double": ns_nb / ns_d,
        "ratio_c_double_over_c_float": ns_d / ns_f,
    }
    print(f"CPU: {res['cpu']}")
    print(f"pdav_control (double)      {ns_d:8.1f} ns/call")
    print(f"pdav_control_f32 (float)   {ns_f:8.1f} ns/call  (double/float {ns_d / ns_f:.2f}x)")
    print(f"Numba model control_torque {ns_nb:8.1f} ns/call  (Numba/C double {ns_nb / ns_d:.2f}x)")
    if a.json is not None:
        a.json.write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
