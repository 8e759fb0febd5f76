"""The scalar geometry of SO(3) shared by every backend: the hat-map algebra and Rodrigues.

Vectors are 3-tuples and matrices row-major 9-tuples of scalars; the primitives ``sqrt``,
``sin``, ``cos``, ``select``, ``fmin``, ``fmax`` are rebound per backend by
:func:`pdav._rebind.build_backend` (Numba, JAX, NumPy). :mod:`pdav.model.equations` builds
the model on these functions and :mod:`pdav.so3` wraps them for JAX arrays, so Rodrigues'
formula (eq:expm) exists once.
"""

from __future__ import annotations

from math import cos, sin, sqrt  # rebound per backend

__all__ = [
    "select",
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
    "rodrigues_ab",
    "expm_minus_eye",
    "expm",
    "times_expm",
    "dexpinv",
    "rot_z",
]

# the series of exp's coefficients is used below this squared angle (rad^2): there its
# truncation error t^6/5040 is below 1e-27 while sin(t)/t would lose digits
SERIES_T2 = 1e-8


def select(c, a, b):
    """``a`` where ``c`` else ``b`` (JAX: ``jnp.where``)."""
    return a if c else b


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


def rodrigues_ab(u):
    """``a = sin(t)/t`` and ``b = (1 - cos t)/t^2`` for ``t = |u|`` (eq:expm).

    ``1 - cos t = 2 sin^2(t/2)``: the direct difference loses digits for the small angles of
    one integration step, and that error has one sign, so it would accumulate in ``R``.
    Below ``SERIES_T2`` both come from their series, and the angle is replaced by a safe 1
    so that the unused side of ``select`` stays finite (and so do derivatives at ``u = 0``).

    One division per call (``1/t``), products elsewhere: both sides of ``select`` are
    evaluated on every backend, and six divisions per call were a fifth of an RKMK4 step's
    time in the batched kernel. In the series a product by ``1/6`` for the division by 6
    changes a term below 2e-9 in its last bit, which reaches ``a`` or ``b`` only at a tie of
    their rounding; ``x * (1/t)`` for ``x / t`` moves ``a`` and ``b`` by about an ulp.
    """
    t2 = dot(u, u)
    small = t2 < SERIES_T2
    t = sqrt(select(small, 1.0, t2))
    r = 1.0 / t
    sh = sin(0.5 * t) * r
    a = select(small, 1.0 - t2 * (1.0 / 6.0) + t2 * t2 * (1.0 / 120.0), sin(t) * r)
    b = select(small, 0.5 - t2 * (1.0 / 24.0) + t2 * t2 * (1.0 / 720.0), 2.0 * sh * sh)
    return a, b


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
