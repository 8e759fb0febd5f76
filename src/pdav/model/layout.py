"""The one named layout of the flat parameter arrays the compiled kernels take.

:mod:`pdav.model.equations` reads parameters from flat float64 arrays by these offsets and
:func:`pdav.model.arrays.pack_loop` writes them by the same offsets, so the packer and
every kernel agree by construction (a test round-trips them). Integers only: Numba folds
module-level integers into constants, JAX indexes with them statically. The plant's offsets
are derived from its one declaration (:class:`pdav.model.params.Plant`), never typed here.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from pdav.model.params import plant_parameters

__all__ = [
    "PLANT_SLOTS",
    "plant_offset",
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


def _plant_slots() -> dict[str, tuple[int, int]]:
    """``name -> (offset, size)`` of every plant slot: each declared parameter of
    :class:`~pdav.model.params.Plant`, in field order, each followed by its derived slots."""
    slots: dict[str, tuple[int, int]] = {}
    at = 0
    for name, spec in plant_parameters().items():
        for slot in (name, *(d for d, _ in spec.derived)):
            slots[slot] = (at, spec.size)
            at += spec.size
    return slots


#: the plant (and the controller's model of it), derived from its one declaration (read-only)
PLANT_SLOTS: Mapping[str, tuple[int, int]] = MappingProxyType(_plant_slots())
PLANT_SIZE = sum(size for _, size in PLANT_SLOTS.values())


def plant_offset(name: str) -> int:
    """Offset of the plant slot ``name`` (a :class:`~pdav.model.params.Plant` field or a
    derived slot such as ``inertia_inv``) in the flat plant array. The model source reads a
    parameter as ``P_NAME = plant_offset("name")`` at module level: an integer that Numba
    folds into a constant and JAX indexes with statically."""
    return PLANT_SLOTS[name][0]


P_J = plant_offset("inertia")  # 9, row-major inertia J (kg m^2)
P_J_INV = plant_offset("inertia_inv")  # 9, row-major J^-1
P_MASS = plant_offset("mass")  # m (kg)
P_ARM = plant_offset("arm")  # d (m), centre of mass at d e3 from the pivot
P_GRAVITY = plant_offset("gravity")  # g (m/s^2)
P_M_P = plant_offset("propeller_torque")  # 3, propeller drag torque M_p (N m, body)
P_F_P = plant_offset("thrust")  # 3, propeller thrust F_p (N, body), acting at d e3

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
