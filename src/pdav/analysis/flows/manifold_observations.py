"""The numbers behind the paper's observations of Fig. 3 and Fig. 5: equator crossings,
spin sign changes, the spiral's pitch."""

from __future__ import annotations

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import numpy as np

from pdav.analysis.flows.manifold_flow import Flow, Study
from pdav.analysis.flows.manifold_points import (
    _E3,
)
from pdav.analysis.linear.floquet import true_linearization
from pdav.analysis.linear.linearize import frozen_eigen
from pdav.model.equilibria import equilibrium

__all__ = ["spiral_pitch", "observations"]

# --------------------------------------------------------------------------------------
# Numbers for the paper's observations
# --------------------------------------------------------------------------------------


def _polar(q: np.ndarray, pole: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angle from ``pole`` (rad) and unwrapped azimuth about it (rad) of unit ``q`` (..., 3)."""
    rho = np.arctan2(np.linalg.norm(np.cross(q, pole), axis=-1), q @ pole)
    a = np.array([1.0, 0.0, 0.0]) if abs(pole[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = a - (a @ pole) * pole
    u /= np.linalg.norm(u)
    v = np.cross(pole, u)
    return rho, np.unwrap(np.arctan2(q @ v, q @ u), axis=-1)


def spiral_pitch(fl: Flow, pole: np.ndarray, rho_range: tuple[float, float]) -> np.ndarray:
    """Logarithmic-spiral pitch ``|d ln(rho) / d phi|`` of each trajectory around ``pole``.

    Least-squares slope of ``ln rho`` against the unwrapped azimuth ``phi`` over the samples
    with ``rho`` (rad) in ``rho_range``. For a linear mode ``exp((a + i b) t)`` seen on the
    sphere the pitch is ``|a / b|``; NaN where fewer than 8 samples fall in the range.
    """
    rho, phi = _polar(fl.q, np.asarray(pole, dtype=float))
    out = np.full(rho.shape[0], np.nan)
    for k in range(rho.shape[0]):
        m = (rho[k] > rho_range[0]) & (rho[k] < rho_range[1])
        if np.count_nonzero(m) >= 8:
            out[k] = abs(np.polyfit(phi[k, m], np.log(rho[k, m]), 1)[0])
    return out


def _crossings(x: np.ndarray) -> list[np.ndarray]:
    """Indices ``i`` with a sign change between samples ``i`` and ``i+1``, per row."""
    return [np.nonzero(np.signbit(r[:-1]) != np.signbit(r[1:]))[0] for r in x]


def _first_time(fl: Flow, idx: list[np.ndarray]) -> np.ndarray:
    return np.array([fl.t[i[0] + 1] if len(i) else np.nan for i in idx])


def observations(st: Study) -> dict:
    """The paper's remarks on the flows as numbers (a JSON-ready dict).

    Saddle study: backward spiral pitch near the saddle against the frozen and true
    predictions, azimuth windings and equator crossings of the backward paths, the spin
    range at ``t_max``, the spin at the forward flows' closest approach, and the stays.
    Focus study: the same for the focus, the first equator crossing of each backward path
    and the spin there, and the first change of sign of the spin and ``q . e3`` then.
    """
    back = st.backward
    which = st.points.equilibrium
    pole = -_E3 if which == "antipodal" else _E3
    rho, phi = _polar(back.q, pole)
    q3 = back.q[..., 2]
    eq_cross = _crossings(q3)
    spin_cross = _crossings(back.spin)
    out: dict = {
        "backward_azimuth_turns": (np.abs(phi[:, -1] - phi[:, 0]) / (2 * np.pi)).tolist(),
        "backward_equator_crossings": [len(c) for c in eq_cross],
        "backward_first_equator_time": _first_time(back, eq_cross).tolist(),
        "backward_spin_at_t_max": back.spin[:, -1].tolist(),
        "backward_spin_range": [float(back.spin.min()), float(back.spin.max())],
        "backward_max_angle_from_equilibrium": rho.max(axis=1).tolist(),
    }
    eq = equilibrium(st.scenario, which)
    fz = frozen_eigen(eq).eigenvalues
    tl = true_linearization(eq, "inertial").eigenvalues
    rate = abs(eq.inertial_rate)
    # the q-plane modes: frozen v1 pair (saddle) / both pairs (focus); true: real exponents
    # seen in the co-rotating chart, so on the sphere they turn at the inertial rate
    if which == "antipodal":
        frozen_pitch = [abs(fz[0].real / fz[0].imag)]
        true_pitch = sorted({round(abs(ev.real) / rate, 12) for ev in tl if ev.real < -1e-6})
        out["backward_spiral_pitch"] = spiral_pitch(back, pole, (3e-8, 1e-3)).tolist()
    else:
        frozen_pitch = [abs(ev.real / ev.imag) for ev in fz if ev.imag > 1e-6]
        true_pitch = sorted({round(abs(ev.real) / rate, 12) for ev in tl if ev.real < -1e-6})
        # the fastest backward mode (-(Lambda/eta)) dominates only beyond ~1e-2 rad; closer
        # in the -gamma modes mix in (fitted pitch 6.2 at 3e-6..1e-5 rad, 2.16 at 1e-4..1e-3)
        out["backward_spiral_pitch"] = spiral_pitch(back, pole, (1e-2, 1e-1)).tolist()
    out["predicted_pitch_frozen"] = frozen_pitch
    out["predicted_pitch_true"] = true_pitch
    fs, fb = st.forward_from_sample, st.forward_from_backward
    idx = lambda f: np.clip(np.searchsorted(f.t, f.approach.time_of_min_distance), 0, f.t.size - 1)  # noqa: E731
    out["forward_from_sample_spin_at_min"] = fs.spin[np.arange(fs.spin.shape[0]), idx(fs)].tolist()
    out["forward_from_backward_spin_at_min"] = fb.spin[np.arange(fb.spin.shape[0]), idx(fb)].tolist()
    out["forward_from_sample_stay"] = fs.approach.stay.tolist()
    out["forward_from_backward_stay"] = fb.approach.stay.tolist()
    if which == "desired":
        out["backward_first_spin_sign_change_time"] = _first_time(back, spin_cross).tolist()
        out["backward_q3_at_spin_sign_change"] = [
            float(q3[k, c[0] + 1]) if len(c) else None for k, c in enumerate(spin_cross)
        ]
        out["backward_spin_at_first_equator"] = [
            float(back.spin[k, c[0] + 1]) if len(c) else None for k, c in enumerate(eq_cross)
        ]
        out["backward_min_spin"] = back.spin.min(axis=1).tolist()
    return out
