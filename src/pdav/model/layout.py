"""The one named layout of the flat parameter arrays the compiled kernels take.

:mod:`pdav.model.equations` reads parameters from flat float64 arrays by these offsets and
:func:`pdav.model.arrays.pack_loop` writes them by the same offsets, so the packer and
every kernel agree by construction (a test round-trips them). Integers only: Numba folds
module-level integers into constants, JAX indexes with them statically.
"""

from __future__ import annotations

__all__ = [
    "P_J",
    "P_J_INV",
    "P_MASS",
    "P_ARM",
    "P_GRAVITY",
    "P_M_P",
    "P_F_P",
    "PLANT_SIZE",
    "G_LAMBDA",
    "G_ETA",
    "G_GAMMA",
    "GAINS_SIZE",
    "REF_SPIN",
    "REF_CONSISTENT",
    "REF_SEG0",
    "SEG_AXIS",
    "SEG_T0",
    "SEG_DURATION",
    "SEG_ANGLE",
    "SEG_C",
    "SEG_PSI_BEFORE",
    "SEG_STRIDE",
    "ref_size",
]

# plant (and the controller's model of it): 27 numbers
P_J = 0  # 9, row-major inertia J (kg m^2)
P_J_INV = 9  # 9, row-major J^-1
P_MASS = 18  # m (kg)
P_ARM = 19  # d (m), centre of mass at d e3 from the pivot
P_GRAVITY = 20  # g (m/s^2)
P_M_P = 21  # 3, propeller drag torque M_p (N m, body)
P_F_P = 24  # 3, propeller thrust F_p (N, body), acting at d e3
PLANT_SIZE = 27

# gains of eq:u
G_LAMBDA = 0
G_ETA = 1
G_GAMMA = 2
GAINS_SIZE = 3

# reference table: header, then one record of SEG_STRIDE numbers per segment
REF_SPIN = 0  # omega_d (rad/s)
REF_CONSISTENT = 1  # 1.0 for the consistent kind, 0.0 for the paper's literal one
REF_SEG0 = 2
SEG_AXIS = 0  # 3, unit inertial axis E_k
SEG_T0 = 3  # start time (s)
SEG_DURATION = 4  # duration (s)
SEG_ANGLE = 5  # rotation angle (rad)
SEG_C = 6  # E_k . q_d at the segment's start
SEG_PSI_BEFORE = 7  # sum_{j<k} c_j angle_j
SEG_STRIDE = 9  # one spare slot keeps records 9 wide


def ref_size(n_segments: int) -> int:
    """Length of the reference table for ``n_segments`` segments."""
    return REF_SEG0 + SEG_STRIDE * n_segments
