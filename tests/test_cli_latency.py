"""The fast paths behind the CLI's latency (issue 13 item 3) compute what the slow ones did.

- ``pdav simulate`` runs without JAX: the NumPy forms of the geometry (:mod:`pdav.so3_array`)
  equal the JAX ones, and the parameters packed in NumPy equal those packed from JAX arrays;
- the spectral peak search that stops early equals the search over every local maximum;
- :func:`pdav._jax.jit_traced_cache` (traced programs kept on disk) returns what
  ``pdav._jax.jit`` returns, bitwise, and falls back to ``jax.jit`` inside other transformations.
"""

from __future__ import annotations

import dataclasses

from pdav._jax import jit, jit_traced_cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdav import so3, so3_array
from pdav.analysis.tracking.metrics import _local_floor, amplitude_spectrum, find_peaks, hann_interpolate
from pdav.io.scenario import paper_scenario
from pdav.model.arrays import pack_loop, pack_scenario
from pdav.model.closed_loop import loop_arrays

RNG = np.random.default_rng(13)


def _rotations(n: int) -> np.ndarray:
    return np.asarray(so3.expm_so3(jnp.asarray(RNG.normal(size=(n, 3)) * 2.0)))


def test_numpy_rodrigues_is_the_jax_one_bitwise():
    # the same source (pdav.so3_scalar) over NumPy and over jnp: sin/cos/sqrt of XLA and of
    # NumPy agree on these arguments, so the two forms are equal, not merely close
    u = np.concatenate([RNG.normal(size=(500, 3)), RNG.normal(size=(50, 3)) * 1e-5, np.zeros((1, 3))])
    u = np.concatenate([u, [[np.pi / 2, 0.0, 0.0], [0.0, 0.0, np.pi / 2], [np.pi, 0.0, 0.0]]])
    got = so3_array.expm_so3(u)
    assert isinstance(got, np.ndarray)
    assert np.array_equal(got, np.asarray(so3.expm_so3(jnp.asarray(u))))


def test_numpy_euler_angles_rates_and_drift_match_jax():
    R = _rotations(400)
    w = RNG.normal(size=(400, 3)) * 100.0
    ang = so3_array.euler313(R)
    # arccos/arctan2/sin/cos of XLA and of NumPy may differ in the last bit: 4 ulp of pi
    assert np.allclose(ang, np.asarray(so3.euler313(jnp.asarray(R))), rtol=0, atol=4 * np.pi * 2.2e-16)
    # the angles reproduce R (an independent check of the formula, not of the backend)
    rebuilt = np.asarray(
        so3.matmul(so3.matmul(so3.rot_z(ang[:, 0]), so3.rot_x(ang[:, 1])), so3.rot_z(ang[:, 2]))
    )
    assert np.abs(rebuilt - R).max() < 1e-12
    rates = so3_array.euler313_rates(ang, w)
    ref = np.asarray(so3.euler313_rates(jnp.asarray(ang), jnp.asarray(w)))
    # phi_dot divides by sin(theta): relative rounding of a few ulp of the largest rate
    assert np.allclose(rates, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    drift = so3_array.orthogonality_error(R)
    assert np.allclose(drift, np.asarray(so3.orthogonality_error(jnp.asarray(R))), rtol=0, atol=1e-15)


@pytest.mark.parametrize("kind", ["paper", "consistent"])
def test_numpy_packing_equals_packing_the_jax_arrays(kind):
    sc = paper_scenario()
    ref = dataclasses.replace(sc.reference, kind=kind).with_segment_duration(1.3)
    sc = dataclasses.replace(sc, reference=ref)
    for a, b in zip(pack_scenario(sc), pack_loop(loop_arrays(sc)), strict=True):
        assert np.array_equal(a, b)


JAX = ("jax", "jaxlib", "diffrax")


def test_simulate_and_its_metrics_import_no_jax(fresh_imports):
    code = (
        "from pdav.integrate.simulate import simulate; "
        "from pdav.analysis.tracking.metrics import tracking_summary; "
        "from pdav.io.scenario import paper_scenario; "
        "s = tracking_summary(simulate(paper_scenario(), duration=0.05)); print(s.steps)"
    )
    out, loaded = fresh_imports(code, JAX)
    assert out.strip() and loaded == [], loaded


def test_the_sampled_loop_and_its_summary_import_no_jax(fresh_imports):
    """`pdav simulate` on a scenario with [implementation] runs the Numba kernel: no JAX."""
    code = (
        "import dataclasses; from pdav.integrate.sampled_loop import simulate_sampled; "
        "from pdav.analysis.sampled.sampled_summary import sampled_summary; "
        "from pdav.io.scenario import paper_scenario; "
        "from pdav.model.implementation import Implementation, Actuator; "
        "sc = dataclasses.replace(paper_scenario(), implementation=Implementation(2000.0, delay=1e-4), "
        "actuator=Actuator(bandwidth_hz=500.0)); s = sampled_summary(simulate_sampled(sc, duration=0.05)); "
        "print(s.samples)"
    )
    out, loaded = fresh_imports(code, JAX)
    assert out.strip() and loaded == [], loaded


def _peaks_filtering_every_maximum(f, a, n, rel, floor_ratio, floor_bins=100):
    """The search before the early stop: the floor of every local maximum, then the
    ``rel`` threshold, then the ``n`` strongest, refined as find_peaks refines them."""
    idx = np.where((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]) & (f[1:-1] >= 5.0))[0] + 1
    idx = idx[a[idx] >= floor_ratio * _local_floor(a, idx, floor_bins)]
    if idx.size == 0:
        return []
    idx = idx[a[idx] >= rel * a[idx].max()]
    idx = idx[np.argsort(-a[idx], kind="stable")][:n]
    out = []
    for i in idx:
        d, amp = hann_interpolate(float(a[i - 1]), float(a[i]), float(a[i + 1]))
        out.append((float(f[i] + d * (f[1] - f[0])), amp))
    return out


@pytest.mark.parametrize("seed", range(6))
def test_peak_search_that_stops_early_equals_the_full_one(seed):
    rng = np.random.default_rng(seed)
    fs, n_samp = 10_000.0, int(rng.integers(2_000, 40_000))
    t = np.arange(n_samp) / fs
    x = rng.normal(size=n_samp) * 10 ** rng.uniform(-6, -1)
    for _ in range(int(rng.integers(0, 8))):
        x += 10 ** rng.uniform(-3, 1) * np.sin(2 * np.pi * rng.uniform(5, 4_900) * t + rng.uniform(0, 6))
    f, a = amplitude_spectrum(x, fs)
    for n, rel, ratio in [(5, 1e-3, 10.0), (int(rng.integers(1, 12)), 10 ** rng.uniform(-6, -1), 3.0)]:
        got = [(p.hz, p.amplitude) for p in find_peaks(f, a, n=n, rel=rel, floor_ratio=ratio)]
        assert got == _peaks_filtering_every_maximum(f, a, n, rel, ratio)  # the same floats


def _field(x, pair, scale: float = 1.0, *, mode: str = "sin"):
    calls.append(mode)  # runs only while JAX traces
    a, b = pair
    g = jnp.sin if mode == "sin" else jnp.cos
    return jax.jacfwd(lambda y: g(y * a) * b * scale)(x)


calls: list[str] = []


def test_traced_cache_equals_jit_and_skips_tracing_in_a_new_process(monkeypatch, tmp_path):
    pytest.importorskip("flatbuffers")  # jax.export serialization needs it
    monkeypatch.setenv("PDAV_JAX_CACHE", str(tmp_path))
    x, pair = jnp.linspace(0.1, 1.0, 4), (jnp.asarray(1.7), jnp.arange(4.0))
    want = jit(_field, static_argnames=("mode",))(x, pair, 2.0, mode="cos")  # pdav's jit: its XLA options
    calls.clear()
    first = jit_traced_cache(_field, static_argnames=("mode",))
    got = first(x, pair, 2.0, mode="cos")
    assert calls == ["cos"] and np.array_equal(np.asarray(got), np.asarray(want))
    assert len(list((tmp_path / "traced").glob("*.bin"))) == 1
    calls.clear()
    fresh = jit_traced_cache(_field, static_argnames=("mode",))  # as a new process would
    assert np.array_equal(np.asarray(fresh(x, pair, 2.0, mode="cos")), np.asarray(want))
    assert calls == []  # read from disk: the Python body did not run
    # another static value or shape is another program
    fresh(x, pair, 2.0, mode="sin")
    fresh(jnp.ones(3), (pair[0], jnp.arange(3.0)), 2.0, mode="sin")
    assert calls == ["sin", "sin"] and len(list((tmp_path / "traced").glob("*.bin"))) == 3
    # inside another transformation it is plain jax.jit (tracers are not cached)
    calls.clear()
    out = jax.vmap(lambda s: fresh(x, pair, s, mode="cos"))(jnp.array([2.0, 3.0]))
    assert out.shape == (2, 4, 4) and calls == ["cos"]
    # a corrupt file is traced again and replaced
    for p in (tmp_path / "traced").glob("*.bin"):
        p.write_bytes(b"not a program")
    calls.clear()
    again = jit_traced_cache(_field, static_argnames=("mode",))
    assert np.array_equal(np.asarray(again(x, pair, 2.0, mode="cos")), np.asarray(want)) and calls == ["cos"]
    # a valid program whose bytes changed by one bit fails its checksum: traced again
    files = sorted((tmp_path / "traced").glob("*.bin"))
    for p in files:
        blob = bytearray(p.read_bytes())
        blob[-1] ^= 1
        p.write_bytes(bytes(blob))
    calls.clear()
    third = jit_traced_cache(_field, static_argnames=("mode",))
    assert np.array_equal(np.asarray(third(x, pair, 2.0, mode="cos")), np.asarray(want)) and calls == ["cos"]
    # a link in a program's place is not followed: traced again, the link's target left alone
    for k, p in enumerate(files):
        target = tmp_path / f"elsewhere{k}.bin"
        target.write_bytes(p.read_bytes())
        p.unlink()
        p.symlink_to(target)
    calls.clear()
    fourth = jit_traced_cache(_field, static_argnames=("mode",))
    assert np.array_equal(np.asarray(fourth(x, pair, 2.0, mode="cos")), np.asarray(want)) and calls == ["cos"]
    assert any(not p.is_symlink() for p in files)
    assert all((tmp_path / f"elsewhere{k}.bin").stat().st_size > 0 for k in range(len(files)))


def test_cached_jacobians_are_bitwise_those_of_jit(monkeypatch, tmp_path):
    pytest.importorskip("flatbuffers")
    monkeypatch.setenv("PDAV_JAX_CACHE", str(tmp_path))
    from pdav.analysis.linear.linearize import autodiff_A, paper_A
    from pdav.model.equilibria import equilibrium

    for which in ("desired", "antipodal"):
        eq = equilibrium(paper_scenario(), which, spin=730.0)
        for fn in (paper_A, autodiff_A):
            args = (eq.R, eq.omega, eq.ref_state, eq.gains)
            assert np.array_equal(np.asarray(fn(*args)), np.asarray(fn._jit(*args)))
