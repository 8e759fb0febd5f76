import ast
import gc
import os
import subprocess
import sys

import pytest
from threadpoolctl import threadpool_limits

os.environ.setdefault("MPLBACKEND", "Agg")
# One BLAS thread per test worker, as pdav gives its report workers (pdav.report.workers.
# WORKER_ENV): two workers' OpenBLAS pools of two threads each on two cores spin while they
# wait for work, taking the other worker's core. NumPy is loaded before this file (by
# jaxtyping's pytest plugin), so the limit is set through threadpoolctl; the variables are
# for the processes the tests start (and for SciPy's own OpenBLAS, loaded later). Five
# BLAS-heavy files (design, sampling, margins, floquet, vehicles) on two workers, warm
# caches, runs alternated: 30.1-35.4 s of wall time with this against 35.9-38.9 s.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
threadpool_limits(limits=1, user_api="blas")

import pdav._jax  # noqa: E402,F401  (float64 before any test builds arrays; `import pdav` is lazy)

from hypothesis import settings  # noqa: E402

from pdav._gc import FIRST_THRESHOLD  # noqa: E402

# A test worker is one long pdav run: it compiles what the commands compile, in every file,
# so its heap of long-lived objects grows to 1.5 million. With CPython's default first
# threshold (700) the collector ran 62 and 44 full collections in the two workers of a cold
# run (0.8 s each at the end), 92 s of the workers' time in all (25 Dec 2026, the cold
# fresh-clone run timed with gc.callbacks). The commands' own setting (pdav._gc) for the
# whole session.
gc.set_threshold(FIRST_THRESHOLD, *gc.get_threshold()[1:])


_LAST_FILE: list = [None]


def pytest_runtest_setup(item):
    # At each new file: collect what the files before left (one collection of what was
    # made since the last freeze, nothing older), then freeze the rest, which lives on
    # (modules, compiled kernels, caches), out of every later collection's scan. The
    # threshold alone took the cold run's collector time from 92 s to 46 s, this to 23 s
    # (the workers' peak memory 2.5-2.7 GB).
    if item.path != _LAST_FILE[0]:
        _LAST_FILE[0] = item.path
        gc.collect()
        gc.freeze()


# JAX compiles on a function's first call; wall-clock deadlines would measure that, not the test
settings.register_profile("pdav", deadline=None, max_examples=40)
settings.load_profile("pdav")


#: The test files that take longest from a fresh clone (cold Numba and JAX caches), longest
#: first (measured per file in a cold run on 25 Dec 2026). With ``--dist loadfile`` and
#: ``--no-loadscope-reorder`` (pyproject.toml) xdist hands whole files to the workers in
#: collection order, so these go first: a long file picked up last would
#: leave the other core idle while it runs. (Refreshed after the collector's settings above:
#: the per-file times of a cold run under a timing plugin, the same day.)
LONGEST_FIRST = (
    "test_vehicle_head.py",
    "test_sweep.py",
    "test_vehicle_motor.py",
    "test_lgvi.py",
    "test_montecarlo.py",
    "test_hardening_output.py",
    "test_lanes.py",
    "test_design.py",
    "test_manifold.py",
    "test_one_place.py",
    "test_backends.py",
    "test_batch.py",
    "test_types.py",
    "test_friction.py",
    "test_cluster_security.py",
    "test_sampling.py",
    "test_hardening_home.py",
    "test_margins.py",
    "test_cli_latency.py",
    "test_c_export.py",
    "test_floquet.py",
    "test_hardening_limits.py",
    "test_time_scales.py",
    "test_sampled_kernels.py",
    "test_api.py",
    "test_reference.py",
    "test_vehicles.py",
    "test_plots.py",
    "test_integrate.py",
    "test_closed_loop.py",
    "test_mujoco.py",
    "test_hardening_third.py",
)


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order


@pytest.fixture(scope="session")
def fresh_imports():
    """``run(code, roots) -> (stdout, loaded)``: ``code`` in a fresh interpreter, and which of
    the top-level packages ``roots`` it had imported when it ended (sorted)."""

    def run(code: str, roots: tuple[str, ...]) -> tuple[str, list[str]]:
        loaded = f"sorted({{m.split('.')[0] for m in sys.modules}} & {set(roots)!r})"
        probe = f"\nimport sys\nprint({loaded}, file=sys.stderr)"
        res = subprocess.run(
            [sys.executable, "-c", code + probe], capture_output=True, text=True, timeout=600
        )
        assert res.returncode == 0, res.stderr[-2000:]
        return res.stdout, ast.literal_eval(res.stderr.strip().splitlines()[-1])

    return run
