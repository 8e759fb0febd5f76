"""Gains for the user's hardware: the fastest robust PDAV gains for a sample rate, delay and
actuator, or the answer that none exist and the sample rate that would (issue 24).

Semantics and derivation: docs/design_gains.md. In short:

- About the spinning desired equilibrium, at linear order, eq:u depends on the gains only
  through ``a = Lambda / eta`` and ``gamma``: ``omega_dot_cmd = -a e_q_dot - a gamma e_q -
  gamma e_omega - alpha`` (the ``Psi / eta`` terms are second order there). The controller's
  gain ``K = du/d(eta, dw)`` is therefore bilinear, ``K = K0 + a Ka + gamma Kg + a gamma
  Kag``; :func:`gain_basis` finds the four matrices from four autodiff gains and a test pins
  the form to autodiff at other points.
- The loop is :mod:`pdav.analysis.sampled.zoh`'s one-sample map (ZOH, delay, actuator lag) of
  the body-frame linear plant, which is affine in ``K``: ``M = C0 + k (L(K0) + a L(Ka) +
  gamma L(Kg) + a gamma L(Kag))`` with ``k`` the torque scale. Each uncertainty point (a
  torque scale, a delay, an inertia scale) gets its five matrices once; the whole
  ``(a, gamma)`` plane is then a batch of small eigenvalue problems.
- ``rho_worst`` is the largest spectral radius (the symmetry's neutral mode set aside) over
  the three families, each sampled over its whole interval; ``sigma = -ln(rho_worst) / T``.

Written here rather than with a general optimizer: the feasible set can be a thin sliver of
the plane (a few per cent of a log grid), where a local optimizer started outside it sees a
flat ``sigma < 0`` landscape; a log grid followed by two zooms finds it and the optimum to 1 %.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pdav.analysis.sampled.sampled_map import LoopPoint, controller_gain, loop_point
from pdav.analysis.sampled.zoh import body_plant_model, loop_holds, loop_matrix, reduced
from pdav.errors import ParameterError
from pdav.model.design_spec import DesignSpec
from pdav.model.params import Gains, Plant, Scenario

__all__ = [
    "UncertaintyPoint",
    "DesignProblem",
    "gain_basis",
    "design_problem",
    "scaled_model",
    "scaled_inertia_plant",
    "PlaneSearch",
    "search_plane",
]

#: points per family over its interval (ends included): the worst case of a family is at an
#: end in every case measured (the spectral radius is monotone in the delay and, away from
#: k = 1, in the scale), the inner points guard against a maximum inside
POINTS = {"gain": 9, "delay": 5, "inertia": 5}


@dataclass(frozen=True)
class UncertaintyPoint:
    """One point of one family: ``kind`` and ``value`` (the torque scale ``k``, the total
    delay in s, or the inertia scale ``s``), and its five matrices of the affine loop."""

    kind: str
    value: float
    scale: float
    C0: np.ndarray = field(repr=False)
    L: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] = field(repr=False)

    def matrices(self, a: np.ndarray, gamma: np.ndarray) -> np.ndarray:
        """``M`` at every ``(a, gamma)`` of the broadcast arrays: shape ``a.shape + (N, N)``."""
        a = np.asarray(a, dtype=float)[..., None, None]
        g = np.asarray(gamma, dtype=float)[..., None, None]
        L0, La, Lg, Lag = self.L
        return self.C0 + self.scale * (L0 + a * La + g * Lg + (a * g) * Lag)


def gain_basis(sc: Scenario, spin: float) -> tuple[np.ndarray, ...]:
    """``(K0, Ka, Kg, Kag)`` with ``K(a, gamma) = K0 + a Ka + gamma Kg + a gamma Kag``
    (N m per rad and per rad/s, body chart), from the autodiff gain at four points of the
    ``(a, gamma)`` plane with the scenario's ``eta``."""
    g0 = sc.gains
    a1, g1 = g0.Lambda / g0.eta, g0.gamma
    a2, g2 = 2.0 * a1, 2.0 * g1

    def K(a: float, g: float) -> np.ndarray:
        gains = Gains(Lambda=a * g0.eta, eta=g0.eta, gamma=g)
        return controller_gain(LoopPoint(dataclasses.replace(sc, gains=gains), spin, 1.0))

    K11, K12, K21, K22 = K(a1, g1), K(a1, g2), K(a2, g1), K(a2, g2)
    Kag = (K22 - K21 - K12 + K11) / ((a2 - a1) * (g2 - g1))
    Ka = (K21 - K11) / (a2 - a1) - g1 * Kag
    Kg = (K12 - K11) / (g2 - g1) - a1 * Kag
    K0 = K11 - a1 * Ka - g1 * Kg - a1 * g1 * Kag
    return K0, Ka, Kg, Kag


def scaled_model(model: Plant, k: float) -> Plant:
    """A controller model whose eq:u is ``k`` times the nominal one's: eq:u is linear in the
    model's inertia, mass, propeller torque and thrust and friction (``u = J w_cmd - f``), so
    scaling them all by ``k`` scales the applied torque exactly (the nonlinear simulation of
    the gain family)."""
    return dataclasses.replace(
        model,
        inertia=tuple(tuple(k * x for x in row) for row in model.inertia),
        mass=k * model.mass,
        propeller_torque=_scaled3(k, model.propeller_torque),
        thrust=_scaled3(k, model.thrust),
        friction=_scaled3(k, model.friction),
    )


def _scaled3(k: float, v: tuple[float, float, float]) -> tuple[float, float, float]:
    return (k * v[0], k * v[1], k * v[2])


def scaled_inertia_plant(plant: Plant, s: float) -> Plant:
    """The plant with its pivot inertia ``s J`` (the inertia family), or a ParameterError
    naming the family when no real body has it with this mass and arm."""
    J = s * plant.J
    try:
        return dataclasses.replace(plant, inertia=tuple(map(tuple, J)), inertia_about="pivot")
    except ParameterError as e:
        raise ParameterError(
            "inertia_uncertainty", 1.0 - s, f"the inertia {s:g} J is no real body here ({e.rule}); narrow it"
        ) from None


@dataclass(frozen=True)
class DesignProblem:
    """The robust-gain search of one scenario at one sample rate (delay kept in seconds)."""

    scenario: Scenario
    spec: DesignSpec
    sample_rate: float
    points: tuple[UncertaintyPoint, ...] = field(repr=False)

    @property
    def period(self) -> float:
        return 1.0 / self.sample_rate

    def radii(self, a: np.ndarray, gamma: np.ndarray) -> np.ndarray:
        """Spectral radius (neutral mode set aside) at every ``(a, gamma)`` and every point:
        shape ``(n_points,) + broadcast shape``."""
        a, gamma = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(gamma, dtype=float))
        out = np.empty((len(self.points),) + a.shape)
        for i, p in enumerate(self.points):
            M = reduced(p.matrices(a, gamma))  # eta_3: the symmetry's neutral mode set aside
            out[i] = np.abs(np.linalg.eigvals(M)).max(axis=-1)
        return out

    def decay(self, a: np.ndarray, gamma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(sigma, binding point index)``: the worst-case decay rate (1/s) and where it binds."""
        r = self.radii(a, gamma)
        worst = r.max(axis=0)
        with np.errstate(divide="ignore"):
            sigma = -np.log(worst) / self.period
        return sigma, r.argmax(axis=0)


def design_problem(
    sc: Scenario, sample_rate: float | None = None, spec: DesignSpec | None = None
) -> DesignProblem:
    """The :class:`DesignProblem` of ``sc`` (its ``[implementation]``, ``[actuator]`` lag and
    ``[design]`` spec; ``sample_rate`` (Hz) overrides the scenario's, the delay stays)."""
    spec = spec or sc.design or DesignSpec()
    pt0 = loop_point(sc, sample_rate=sample_rate)
    basis = gain_basis(sc, pt0.spin)
    A0, B0 = body_plant_model(sc.plant, pt0.spin, pt0.bandwidth_hz)
    points: list[UncertaintyPoint] = []

    def add(kind: str, value: float, scale: float, A: np.ndarray, B: np.ndarray, pt: LoopPoint) -> None:
        holds = loop_holds(A, B, pt, "expm")  # once: the map is affine in K
        C0 = loop_matrix(holds, np.zeros((3, 6)), pt)
        L = tuple(loop_matrix(holds, K, pt) - C0 for K in basis)
        points.append(UncertaintyPoint(kind, value, scale, C0, (L[0], L[1], L[2], L[3])))

    kmin, kmax = spec.gain_interval
    for k in np.unique(np.geomspace(kmin, kmax, POINTS["gain"]) if kmax > kmin else [1.0]):
        add("gain", float(k), float(k), A0, B0, pt0)
    if spec.delay_margin_s > 0.0:
        for d in np.linspace(pt0.delay, pt0.delay + spec.delay_margin_s, POINTS["delay"])[1:]:
            add("delay", float(d), 1.0, A0, B0, dataclasses.replace(pt0, delay=float(d)))
    lo, hi = spec.inertia_interval
    if hi > lo:
        for s in np.linspace(lo, hi, POINTS["inertia"]):
            if s == 1.0:
                continue
            A, B = body_plant_model(scaled_inertia_plant(sc.plant, float(s)), pt0.spin, pt0.bandwidth_hz)
            add("inertia", float(s), 1.0, A, B, pt0)
    return DesignProblem(sc, spec, float(pt0.sample_rate), tuple(points))


@dataclass(frozen=True)
class PlaneSearch:
    """The best ``(a, gamma)`` of a :class:`DesignProblem` and the coarse grid it came from."""

    a: float
    gamma: float
    sigma: float
    binding: int
    grid_a: np.ndarray = field(repr=False)
    grid_gamma: np.ndarray = field(repr=False)
    grid_sigma: np.ndarray = field(repr=False)  # (n_gamma, n_a)
    on_boundary: bool


def search_plane(
    prob: DesignProblem,
    *,
    points: int = 48,
    zooms: int = 2,
    include: tuple[float, float] | None = None,
    progress: Callable[[], None] | None = None,
) -> PlaneSearch:
    """Maximize ``sigma`` over a log grid of ``(a, gamma)`` (1/s), then zoom twice around the
    best cell (to well below 1 %). The grid spans ``[1e-4, 2] / T`` in both (rates beyond
    twice the sample rate cannot be held by a sampled loop), widened to hold ``include``
    (the scenario's gains); it is widened by a decade where the best point lies on its edge."""
    T = prob.period
    lo, hi = 1e-4 / T, 2.0 / T
    a_lo, a_hi, g_lo, g_hi = lo, hi, lo, hi
    if include is not None:
        a_lo, a_hi = min(a_lo, include[0] / 2), max(a_hi, include[0] * 2)
        g_lo, g_hi = min(g_lo, include[1] / 2), max(g_hi, include[1] * 2)
    for _ in range(4):
        ga = np.geomspace(a_lo, a_hi, points)
        gg = np.geomspace(g_lo, g_hi, points)
        A, G = np.meshgrid(ga, gg)
        sig, bind = prob.decay(A, G)
        if progress is not None:
            progress()
        i, j = np.unravel_index(np.nanargmax(np.where(np.isfinite(sig), sig, -np.inf)), sig.shape)
        edge_a = j in (0, points - 1)
        edge_g = i in (0, points - 1)
        if not (edge_a or edge_g):
            break
        # widen where the optimum sits on the edge, by a decade, then search again
        if j == 0:
            a_lo /= 10
        if j == points - 1:
            a_hi *= 10
        if i == 0:
            g_lo /= 10
        if i == points - 1:
            g_hi *= 10
    on_boundary = bool(edge_a or edge_g)
    best_a, best_g, best_s, best_b = ga[j], gg[i], sig[i, j], bind[i, j]
    ra = (a_hi / a_lo) ** (1.0 / (points - 1))
    rg = (g_hi / g_lo) ** (1.0 / (points - 1))
    for _ in range(zooms):
        za = np.geomspace(best_a / ra, best_a * ra, 15)
        zg = np.geomspace(best_g / rg, best_g * rg, 15)
        A2, G2 = np.meshgrid(za, zg)
        s2, b2 = prob.decay(A2, G2)
        if progress is not None:
            progress()
        k, m = np.unravel_index(np.nanargmax(np.where(np.isfinite(s2), s2, -np.inf)), s2.shape)
        if s2[k, m] >= best_s:
            best_a, best_g, best_s, best_b = za[m], zg[k], s2[k, m], b2[k, m]
        ra, rg = ra ** (2.0 / 14.0), rg ** (2.0 / 14.0)
    return PlaneSearch(float(best_a), float(best_g), float(best_s), int(best_b), ga, gg, sig, on_boundary)
