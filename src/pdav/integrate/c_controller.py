"""The exported C controller, compiled and loaded: for software in the loop (issue 23).

:func:`compile_controller` writes :func:`pdav.model.c_controller.controller_c` of a scenario
to a private temporary folder, compiles it with the system's C compiler into a shared
library (the flags of ``docs/embedded.md``: ``-std=c99 -O2 -ffp-contract=off``), loads it
with :mod:`ctypes` and removes the folder. The library is never cached on disk: it is
rebuilt from the scenario each time (about 0.3 s), so nothing stale can be loaded.

:func:`c_control_torque` is a Numba function with the signature of
:func:`pdav.model.equations.control_torque` that calls a loaded controller, so the sampled
loop's kernel (:mod:`pdav.integrate.sampled_kernels`) runs the C code at every sample in
place of the model source. The export has its model and gains built in, so the loop's
``model`` row carries the controller's entry point instead (:func:`entry_row`): the address
is data, not code, and the kernel that calls it is compiled once and kept in Numba's disk
cache like the others (embedding a :mod:`ctypes` function cost 5-14 s of compilation in
every process).
"""

from __future__ import annotations

import ctypes
import functools
import os
import shlex
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from pdav.errors import PdavError
from pdav.model.params import Scenario

__all__ = [
    "CompilerError",
    "ControllerKind",
    "CONTROLLER_KINDS",
    "find_compiler",
    "CompiledController",
    "compile_controller",
    "c_control_torque",
    "entry_row",
    "STRICT_FLAGS",
]

#: Where the control law comes from in the loop: pdav's model source, or its C export
#: compiled in double (``c``) or float (``c32``).
ControllerKind = Literal["pdav", "c", "c32"]
CONTROLLER_KINDS: tuple[str, ...] = ("pdav", "c", "c32")

#: The warning flags the export compiles clean under (issue 23; tests/test_c_export.py).
STRICT_FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wdouble-promotion")


class CompilerError(PdavError, RuntimeError):
    """No C compiler, or the compiler refused the generated code."""


def find_compiler() -> list[str] | None:
    """The C compiler command: ``$CC`` if set, else the first of ``cc``, ``gcc``, ``clang`` on
    the PATH; ``None`` when there is none."""
    env = os.environ.get("CC")
    if env:
        cmd = shlex.split(env)
        if cmd and shutil.which(cmd[0]):
            return cmd
        return None
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path]
    return None


@dataclass(frozen=True)
class CompiledController:
    """A loaded export: its ctypes functions and the library's handle (kept alive here)."""

    library: Any
    control: Any  # pdav_control, arguments as c_void_p (pointers to float64 arrays)
    control_f32: Any
    reference_fn: Any
    source: str

    def torque(self, R, omega, R_d, q_d, q_d_dot, omega_d, omega_d_dot, *, single: bool = False):
        """``u`` (N m, body) from the compiled law; arrays as in ``pdav_control`` (any shape
        that flattens to its lengths), converted to float32 first with ``single``."""
        dt = np.float32 if single else np.float64
        args = [np.ascontiguousarray(np.asarray(a, dtype=dt).reshape(-1)) for a in
                (R, omega, R_d, q_d, q_d_dot, omega_d, omega_d_dot)]  # fmt: skip
        u = np.zeros(3, dtype=dt)
        fn = self.control_f32 if single else self.control
        fn(*(a.ctypes.data for a in args), u.ctypes.data)
        return u.astype(float)

    def reference(self, t: float) -> tuple[np.ndarray, ...]:
        """``(R_d (3, 3), q_d, q_d_dot, omega_d, omega_d_dot)`` at ``t`` s from ``pdav_reference``."""
        outs = [np.zeros(9), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)]
        self.reference_fn(ctypes.c_double(float(t)), *(o.ctypes.data for o in outs))
        return (outs[0].reshape(3, 3), *outs[1:])


def compile_controller(
    sc: Scenario, *, flags: tuple[str, ...] = ("-std=c99", "-O2", "-ffp-contract=off")
) -> CompiledController:
    """Generate, compile and load ``sc``'s controller (:class:`CompiledController`).

    Raises :class:`CompilerError` where no C compiler exists or it fails (its first error
    line in the message).
    """
    from pdav.model.c_controller import controller_c

    cc = find_compiler()
    if cc is None:
        raise CompilerError(
            "no C compiler found: install one (Debian: apt-get install gcc) or set CC; "
            "'pdav export c' still writes the C files"
        )
    code = controller_c(sc)
    with tempfile.TemporaryDirectory(prefix="pdav-c-") as tmp:
        d = Path(tmp)
        (d / "pdav_controller.h").write_text(code.header)
        (d / "pdav_controller.c").write_text(code.source)
        lib_path = d / "libpdav_controller.so"
        cmd = [*cc, *flags, "-fPIC", "-shared", "-o", str(lib_path), str(d / "pdav_controller.c"), "-lm"]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
        except (OSError, subprocess.TimeoutExpired) as e:
            raise CompilerError(f"the C compiler {cc[0]} could not run: {e}") from None
        if proc.returncode != 0:
            first = next((ln for ln in proc.stderr.splitlines() if "error" in ln), proc.stderr.strip()[:200])
            raise CompilerError(f"the C compiler {cc[0]} refused the generated controller: {first}")
        lib = ctypes.CDLL(str(lib_path))  # mapped: the file may go with the folder
    ptr = ctypes.c_void_p
    control, control_f32, ref = lib.pdav_control, lib.pdav_control_f32, lib.pdav_reference
    for fn in (control, control_f32):
        fn.argtypes = [ptr] * 8
        fn.restype = None
    ref.argtypes = [ctypes.c_double] + [ptr] * 5
    ref.restype = None
    return CompiledController(lib, control, control_f32, ref, code.source)


def entry_row(ctrl: CompiledController, single: bool) -> np.ndarray:
    """The loop's ``model`` row for :func:`c_control_torque`: the address of ``pdav_control``
    (``single``: ``pdav_control_f32``), its 64 bits held in one float64 (a bit copy, read
    back with ``view``). Valid while ``ctrl`` is alive."""
    fn = ctrl.control_f32 if single else ctrl.control
    address = ctypes.cast(fn, ctypes.c_void_p).value
    if not address:
        raise CompilerError("the compiled controller has no entry point pdav_control")
    return np.array([address], dtype=np.int64).view(np.float64)


def _control_source(model, gains, R, w, r_d, q_d, q_d_dot, om_d, om_d_dot):  # noqa: N803
    """The compiled law at ``model``'s entry point; ``_DT`` and ``_call`` are bound per build."""
    a = np.empty(33, dtype=_DT)  # noqa: F821  (the seven inputs packed end to end)
    for i in range(9):
        a[i] = R[i]
        a[12 + i] = r_d[i]
    for i in range(3):
        a[9 + i] = w[i]
        a[21 + i] = q_d[i]
        a[24 + i] = q_d_dot[i]
        a[27 + i] = om_d[i]
        a[30 + i] = om_d_dot[i]
    u = np.empty(3, dtype=_DT)  # noqa: F821
    p = a.ctypes.data
    size = a.itemsize
    _call(model.view(np.int64)[0], p, p + 9 * size, p + 12 * size, p + 21 * size, p + 24 * size,  # noqa: F821
          p + 27 * size, p + 30 * size, u.ctypes.data)  # fmt: skip
    return (float(u[0]), float(u[1]), float(u[2])), 0.0


@functools.cache
def _call_entry() -> Callable[..., Any]:
    """A Numba intrinsic: call ``void f(void *, ..., void *)`` (eight pointers) at an address
    given at run time. Written by hand (llvmlite) because Numba's own ways to call C freeze
    the address into the compiled code (ctypes, cffi functions as globals), which its disk
    cache cannot keep, and a function object passed as an argument (its
    ``WrapperAddressProtocol``) did not type here (Numba 0.68: "non-precise type pyobject")."""
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def call(typingctx, entry, p0, p1, p2, p3, p4, p5, p6, p7):
        sig = types.void(types.intp, *([types.intp] * 8))

        def codegen(context, builder, signature, args):
            i8p = ir.IntType(8).as_pointer()
            fnty = ir.FunctionType(ir.VoidType(), [i8p] * 8)
            f = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(f, [builder.inttoptr(x, i8p) for x in args[1:]])
            return context.get_dummy_value()

        return sig, codegen

    return call


@functools.cache
def c_control_torque(single: bool) -> Callable[..., Any]:
    """A Numba function ``(model, gains, R, w, r_d, q_d, q_d_dot, om_d, om_d_dot) -> (u, 0.0)``
    that calls the compiled law whose entry :func:`entry_row` put in ``model`` (``single``:
    ``pdav_control_f32``, its inputs rounded to float and its output widened back), for
    :func:`pdav.integrate.sampled_kernels.sampled_kernels_with`. ``gains`` is ignored: the
    export has them built in."""
    import numba as nb

    from pdav._rebind import rebound
    from pdav.model.backends import numba_options

    jit = nb.njit(**numba_options(nogil=True, inline="always"))
    dt = np.float32 if single else np.float64
    # the name is Numba's cache key: one entry per precision
    return rebound(_control_source, f"c_control_{dt.__name__}", jit, _DT=dt, _call=_call_entry())
