"""The scalar geometry of SO(3) shared by every backend: the hat-map algebra and Rodrigues.

Vectors are 3-tuples and matrices row-major 9-tuples of scalars; the primitives ``sqrt``,
``sin``, ``cos``, ``select``, ``branch``, ``fmin``, ``fmax`` are rebound per backend by
:func:`pdav._rebind.build_backend` (Numba, JAX, NumPy). :mod:`pdav.model.equations` builds
the model on these functions and :mod:`pdav.so3` wraps them for JAX arrays, so Rodrigues'
formula (eq:expm) exists once.
"""

from __future__ import annotations

from math import cos, sin, sqrt  # rebound per backend

__all__ = [
    "select",
    "branch",
    "fmin",
    "fmax",
    "select3",
    "select9",
    "cross",
    "dot",
    "axpy",
    "scale",
    "sub",
    "add",
    "mv",
    "mtv",
    "mm",
    "mat9",
    "vec3",
    "sinc_poly",
    "rodrigues_poly",
    "rodrigues_trig",
    "rodrigues_ab",
    "expm_minus_eye",
    "expm",
    "times_expm",
    "dexpinv",
    "rot_z",
]

#: Below this squared angle (rad^2), ``(pi/4)^2``, Rodrigues' coefficients come from the
#: polynomial :func:`sinc_poly` (the interval its coefficients were fitted on).
POLY_T2 = 0.6168502750680849
#: fdlibm's k_sin.c minimax coefficients S1..S6: ``|sin(t)/t - (1 + S1 t^2 + ... + S6 t^12)|
#: <= 2^-58`` for ``|t| <= pi/4`` (the kernel glibc and musl use for sin).
SINC_S = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
)


def select(c, a, b):
    """``a`` where ``c`` else ``b`` (JAX: ``jnp.where``)."""
    return a if c else b


def branch(c, f, g, x):
    """``f(x)`` where ``c`` else ``g(x)``, for ``f`` and ``g`` that return tuples. Numba
    takes one side (a branch: the other is not evaluated); JAX and NumPy evaluate both and
    pick per element (``where``), so each side must stay finite (with finite derivatives)
    where the other is taken."""
    return f(x) if c else g(x)


def fmin(a, b):
    return a if a < b else b


def fmax(a, b):
    return a if a > b else b


def select3(c, a, b):
    return (select(c, a[0], b[0]), select(c, a[1], b[1]), select(c, a[2], b[2]))


def select9(c, a, b):
    return (
        select(c, a[0], b[0]), select(c, a[1], b[1]), select(c, a[2], b[2]),
        select(c, a[3], b[3]), select(c, a[4], b[4]), select(c, a[5], b[5]),
        select(c, a[6], b[6]), select(c, a[7], b[7]), select(c, a[8], b[8]),
    )  # fmt: skip


# --- small linear algebra (eq:iso: S(a) b = a x b) -----------------------------------------


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def axpy(s, a, b):
    """``s a + b``."""
    return (s * a[0] + b[0], s * a[1] + b[1], s * a[2] + b[2])


def scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def mv(m, v):
    """``m v`` for a row-major 9-tuple ``m``."""
    return (
        m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
        m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
        m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
    )


def mtv(m, v):
    """``m^T v``."""
    return (
        m[0] * v[0] + m[3] * v[1] + m[6] * v[2],
        m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
        m[2] * v[0] + m[5] * v[1] + m[8] * v[2],
    )


def mm(a, b):
    return (
        a[0] * b[0] + a[1] * b[3] + a[2] * b[6],
        a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
        a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
        a[3] * b[0] + a[4] * b[3] + a[5] * b[6],
        a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
        a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
        a[6] * b[0] + a[7] * b[3] + a[8] * b[6],
        a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
        a[6] * b[2] + a[7] * b[5] + a[8] * b[8],
    )


def mat9(p, i):
    """The row-major 3x3 matrix stored at ``p[i:i+9]`` as a 9-tuple."""
    return (p[i], p[i + 1], p[i + 2], p[i + 3], p[i + 4], p[i + 5], p[i + 6], p[i + 7], p[i + 8])


def vec3(p, i):
    return (p[i], p[i + 1], p[i + 2])


# --- Rodrigues (eq:expm) ------------------------------------------------------------------------


def sinc_poly(z):
    """``sin(t)/t`` for ``z = t^2 <= POLY_T2`` from fdlibm's polynomial (:data:`SINC_S`):
    within an ulp, with no square root, division or call to ``sin``."""
    s1, s2, s3, s4, s5, s6 = SINC_S
    return 1.0 + z * (s1 + z * (s2 + z * (s3 + z * (s4 + z * (s5 + z * s6)))))


def rodrigues_poly(t2):
    """``(a, b)`` of :func:`rodrigues_ab` for ``t2 = t^2 < POLY_T2``:
    ``b = (1 - cos t)/t^2 = (sin(t/2)/(t/2))^2 / 2`` (``1 - cos t = 2 sin^2(t/2)``)."""
    s = sinc_poly(0.25 * t2)
    return sinc_poly(t2), 0.5 * s * s


def rodrigues_trig(t2):
    """``(a, b)`` of :func:`rodrigues_ab` for ``t2 >= POLY_T2``, from ``sin``. Below that
    the angle is replaced by ``pi/4`` so that this side stays finite, with finite
    derivatives, where it is evaluated and not used (JAX, NumPy; see :func:`branch`).
    ``select``, not ``fmax``: at ``t2 == POLY_T2`` (a quarter turn's half, say) JAX's
    ``maximum`` would pass half the derivative to each of its equal arguments."""
    t = sqrt(select(t2 < POLY_T2, POLY_T2, t2))
    r = 1.0 / t
    sh = sin(0.5 * t) * r
    return sin(t) * r, 2.0 * sh * sh


def rodrigues_ab(u):
    """``a = sin(t)/t`` and ``b = (1 - cos t)/t^2`` for ``t = |u|`` (eq:expm).

    Below ``t = pi/4`` (every integration step's angle) both come from fdlibm's polynomial
    in ``t^2`` (:func:`rodrigues_poly`), above it from ``sin``. The polynomial side has no
    square root, division or call: on the batched Numba kernels, which take one side of
    :func:`branch`, it made an RKMK4 step 1.25x faster. It is also the more accurate
    (against 50-digit values over 20,000 angles up to pi/4: ``a`` within 0.64 ulp and ``b``
    within 1.6 ulp, where ``sin(t)/t`` and ``2 sin^2(t/2)/t^2`` in floating point were within
    1.9 and 4.0 ulp; tests/test_rodrigues.py checks it against the exact series).
    ``1 - cos t`` is never formed: its difference loses digits for small angles, and that
    error has one sign, so it would accumulate in ``R``.
    """
    t2 = dot(u, u)
    return branch(t2 < POLY_T2, rodrigues_poly, rodrigues_trig, t2)


def expm_minus_eye(u):
    """``exp(S(u)) - I = a S(u) + b S(u)^2`` by Rodrigues (eq:expm), formed apart from the identity."""
    a, b = rodrigues_ab(u)
    x, y, z = u[0], u[1], u[2]
    return (
        -b * (y * y + z * z), -a * z + b * x * y, a * y + b * x * z,
        a * z + b * x * y, -b * (x * x + z * z), -a * x + b * y * z,
        -a * y + b * x * z, a * x + b * y * z, -b * (x * x + y * y),
    )  # fmt: skip


def expm(u):
    """``exp(S(u))`` (eq:expm)."""
    d = expm_minus_eye(u)
    return (d[0] + 1.0, d[1], d[2], d[3], d[4] + 1.0, d[5], d[6], d[7], d[8] + 1.0)


def times_expm(R, u):
    """``R exp(S(u))`` as ``R + R (exp(S(u)) - I)``: the small increment is formed apart from
    the identity, so the rounding of each step is that of one addition to ``R``."""
    rd = mm(R, expm_minus_eye(u))
    return (R[0] + rd[0], R[1] + rd[1], R[2] + rd[2], R[3] + rd[3], R[4] + rd[4],
            R[5] + rd[5], R[6] + rd[6], R[7] + rd[7], R[8] + rd[8])  # fmt: skip


def dexpinv(u, v):
    """``dexp_{-u}^{-1}(v)`` to third order: ``v + u x v / 2 + u x (u x v) / 12``."""
    uv = cross(u, v)
    return axpy(1.0 / 12.0, cross(u, uv), axpy(0.5, uv, v))


def rot_z(a):
    c, s = cos(a), sin(a)
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
