"""A C backend of the one model source: trace a source function, emit C99 (issue 23).

The other backends hand the source functions of :mod:`pdav.model.equations` to a compiler
(Numba) or a tracer (JAX). This one is a tracer too: the function is called once on symbolic
scalars (:class:`Expr`), every arithmetic operation, comparison and primitive (``sqrt``,
``select``, ``branch``, ...) records one node of a graph, and the graph is written out as
straight-line C, one ``const`` temporary per node, in the order Python evaluated it. Nothing
of the law is re-typed: a term added to the source reaches the C export as it reaches Numba.

What the trace keeps:

- **Python's order of operations**, node for node: ``a * b * c`` is ``(a * b) * c`` in both,
  and no algebraic simplification is made (``x * 0.0`` stays, as ``-0.0`` and NaN propagate
  through it), so the double build computes exactly what the Numba and NumPy backends do.
  Compiled without contraction into fused multiply-adds (``-ffp-contract=off``, the default
  of ``-std=c99`` with GCC), it agrees with them to the last bit (tests/test_c_export.py).
- **Constant folding of parameters**: arguments given as numbers (the scenario's gains, the
  controller's model) are Python floats, so every operation between them is done here in
  double precision and only its result is written, as the shortest decimal that reads
  back to the same double (``repr``) or float (``numpy.float32``'s shortest repr).
- **Tables indexed by a traced value** (the reference's segment chosen by time) become
  ``static const`` arrays: read-only data, not mutable state.
- **Dead code is dropped**: only the nodes the outputs depend on are written (the source's
  diagnostics, the unused side of a constant ``select``), so ``-Wall -Wextra`` stay quiet.
- Common subexpressions are shared (the same operation on the same operands is one node).

In ``float`` precision every temporary is a ``float``, every literal has the ``f`` suffix
and every call is the ``f`` form (``sqrtf``, ``sinf``, ``powf``), so nothing is promoted to
double (``-Wdouble-promotion`` checks it).

Written by hand because no library traces plain Python scalar code into C: SymPy's code
printers work on expression trees (it would re-associate and simplify them) and symforce
generates from its own symbolic types, neither from the source functions the Numba and
JAX backends compile.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from pdav.errors import ParameterError

__all__ = ["Precision", "Expr", "Trace", "CTable", "c_primitives"]

Precision = Literal["double", "float"]

# kinds of a node's value: a floating-point number, an integer (a table index), a truth value
_D, _I, _B = "d", "i", "b"


class Expr:
    """A traced scalar: one node of a :class:`Trace` (``name`` is its C spelling)."""

    __slots__ = ("trace", "name", "kind")
    __array_ufunc__ = None  # NumPy scalars defer to our operators (no object arrays)

    def __init__(self, trace: Trace, name: str, kind: str) -> None:
        self.trace, self.name, self.kind = trace, name, kind

    # arithmetic: each records one node, operands in Python's order
    def __add__(self, o):
        return self.trace.binary("+", self, o)

    def __radd__(self, o):
        return self.trace.binary("+", o, self)

    def __sub__(self, o):
        return self.trace.binary("-", self, o)

    def __rsub__(self, o):
        return self.trace.binary("-", o, self)

    def __mul__(self, o):
        return self.trace.binary("*", self, o)

    def __rmul__(self, o):
        return self.trace.binary("*", o, self)

    def __truediv__(self, o):
        return self.trace.binary("/", self, o, kind=_D)

    def __rtruediv__(self, o):
        return self.trace.binary("/", o, self, kind=_D)

    def __pow__(self, o):
        return self.trace.power(self, o)

    def __neg__(self):
        return self.trace.node(f"-{self.name}", (self,), self.kind)

    def __pos__(self):
        return self

    def __abs__(self):
        return self.trace.call("fabs", self)

    def __lt__(self, o):
        return self.trace.binary("<", self, o, kind=_B)

    def __le__(self, o):
        return self.trace.binary("<=", self, o, kind=_B)

    def __gt__(self, o):
        return self.trace.binary(">", self, o, kind=_B)

    def __ge__(self, o):
        return self.trace.binary(">=", self, o, kind=_B)

    def __bool__(self):
        raise TypeError(
            "a traced value has no truth value: the model source must branch with select() or "
            "branch(), not 'if' (the C backend evaluates both sides)"
        )

    def __float__(self):
        raise TypeError("a traced value is not a number: the source must use the rebound primitives")

    __hash__ = object.__hash__


class CTable:
    """A read-only table of numbers (a flat or 2-D array) that traced indices may read.

    A Python integer index returns the number itself (folded into the code); a traced index
    reads the ``static const`` array ``name`` of the generated file.
    """

    def __init__(self, trace: Trace, name: str, values: Any) -> None:
        arr = np.asarray(values, dtype=float)
        if arr.ndim not in (1, 2):
            raise ValueError(f"table {name}: 1 or 2 dimensions, not {arr.ndim}")
        self.trace, self.name, self.values = trace, name, arr
        self.shape = arr.shape

    def __getitem__(self, idx):
        if self.values.ndim == 1:
            if isinstance(idx, Expr):
                return self.trace.table_read(self, idx)
            return float(self.values[idx])
        row, col = idx
        if isinstance(row, Expr) or isinstance(col, Expr):
            flat = row * self.shape[1] + col
            return self.trace.table_read(self, flat)
        return float(self.values[row, col])


@dataclass
class _Node:
    name: str
    expr: str
    kind: str
    deps: tuple[Expr, ...]


class Trace:
    """The graph of one traced function, and its C text (:meth:`emit`)."""

    def __init__(self, precision: Precision = "double") -> None:
        if precision not in ("double", "float"):
            raise ValueError(f"precision must be 'double' or 'float', not {precision!r}")
        self.precision = precision
        self.nodes: dict[str, _Node] = {}
        self._cse: dict[str, Expr] = {}
        self.tables: dict[str, CTable] = {}
        self._emitted: list[_Node] = []

    # --- building -------------------------------------------------------------------------
    @property
    def ctype(self) -> str:
        return self.precision

    def input(self, name: str) -> Expr:
        """A scalar argument of the generated function (``name`` is its C spelling)."""
        return Expr(self, name, _D)

    def vector(self, name: str, n: int) -> tuple[Expr, ...]:
        """The elements ``name[0] .. name[n-1]`` of an array argument."""
        return tuple(self.input(f"{name}[{i}]") for i in range(n))

    def table(self, name: str, values: Any) -> CTable:
        t = CTable(self, name, values)
        self.tables[name] = t
        return t

    def literal(self, x: Any, kind: str | None = None) -> tuple[str, str]:
        """``(C text, kind)`` of a Python number."""
        if isinstance(x, bool | np.bool_):
            return ("1" if x else "0"), _B
        if isinstance(x, numbers.Integral) and kind != _D:
            return str(int(x)), _I
        v = float(x)
        if math.isnan(v):
            raise ParameterError("C export", v, "a NaN constant reached the generated code")
        if self.precision == "float":
            f = np.float32(v)
            if math.isinf(f):
                if not math.isinf(v):
                    raise ParameterError(
                        "C export", v, "a constant of the model is outside the range of float (3.4e38)"
                    )
                return ("-HUGE_VALF" if v < 0 else "HUGE_VALF"), _D
            text = str(f)
            if "e" not in text and "." not in text and "inf" not in text:
                text += ".0"
            return f"{text}f", _D
        if math.isinf(v):
            return ("-HUGE_VAL" if v < 0 else "HUGE_VAL"), _D
        return repr(v), _D

    def _operand(self, x: Any) -> tuple[str, str, tuple[Expr, ...]]:
        if isinstance(x, Expr):
            return x.name, x.kind, (x,)
        text, kind = self.literal(x)
        return (f"({text})" if text.startswith("-") else text), kind, ()

    def node(self, expr: str, deps: tuple[Expr, ...], kind: str) -> Expr:
        """The node computing the C expression ``expr`` (shared with an equal one)."""
        hit = self._cse.get(expr)
        if hit is not None:
            return hit
        name = f"t{len(self.nodes)}"
        self.nodes[name] = _Node(name, expr, kind, deps)
        e = Expr(self, name, kind)
        self._cse[expr] = e
        return e

    def binary(self, op: str, a: Any, b: Any, kind: str | None = None) -> Expr:
        ta, ka, da = self._operand(a)
        tb, kb, db = self._operand(b)
        if kind is None:
            kind = _I if (ka == _I and kb == _I) else _D
        if op == "/" and ka == _I and kb == _I:
            ta = f"({self.ctype}){ta}"
        return self.node(f"{ta} {op} {tb}", da + db, kind)

    def power(self, a: Any, b: Any) -> Expr:
        if not isinstance(b, numbers.Real) or isinstance(b, Expr):
            raise TypeError("the C backend raises traced values to constant powers only")
        # Python's float ** int is C's pow with the exponent as a double: the same result
        return self.call("pow", a, float(b))

    def call(self, fn: str, *args: Any) -> Expr:
        """``fn(args)`` in the build's precision (``sqrtf`` for float)."""
        texts: list[str] = []
        deps: tuple[Expr, ...] = ()
        for x in args:
            if isinstance(x, Expr):
                texts.append(x.name)
                deps += (x,)
            else:
                texts.append(self.literal(x, _D)[0])
        name = fn + ("f" if self.precision == "float" else "")
        return self.node(f"{name}({', '.join(texts)})", deps, _D)

    def select(self, c: Any, a: Any, b: Any) -> Any:
        """``a`` where ``c`` else ``b`` (C's conditional operator; a constant ``c`` picks now)."""
        if not isinstance(c, Expr):
            return a if c else b
        ta, ka, da = self._operand(a)
        tb, kb, db = self._operand(b)
        kind = _I if (ka == _I and kb == _I) else _D
        return self.node(f"{c.name} ? {ta} : {tb}", (c, *da, *db), kind)

    def table_read(self, table: CTable, idx: Expr) -> Expr:
        return self.node(f"{table.name}[{idx.name}]", (idx,), _D)

    # --- writing ----------------------------------------------------------------------------
    def live(self, outputs: Sequence[Any]) -> list[_Node]:
        """The nodes the outputs depend on, in the order they were recorded."""
        seen: set[str] = set()
        stack = [o.name for o in outputs if isinstance(o, Expr)]
        while stack:
            n = stack.pop()
            if n in seen or n not in self.nodes:
                continue
            seen.add(n)
            stack.extend(d.name for d in self.nodes[n].deps)
        return [node for name, node in self.nodes.items() if name in seen]

    def emit_body(self, outputs: Sequence[tuple[str, Any]], params: Sequence[str]) -> list[str]:
        """The statements of a function body: the live temporaries, then ``target = value``
        for each output; a parameter the outputs do not read is marked ``(void)``."""
        values = [v for _, v in outputs]
        nodes = self.live(values)
        self._emitted = nodes
        used = {i for n in nodes for d in n.deps for i in [d.name.split("[")[0]]}
        used |= {v.name.split("[")[0] for v in values if isinstance(v, Expr)}
        lines = [f"    (void){p};" for p in params if p not in used]
        ctype = {_D: self.ctype, _I: "int", _B: "int"}
        for n in nodes:
            lines.append(f"    const {ctype[n.kind]} {n.name} = {n.expr};")
        for target, v in outputs:
            text = v.name if isinstance(v, Expr) else self._operand(float(v))[0]
            lines.append(f"    {target} = {text};")
        return lines

    def emit_tables(self, storage: str = "static const") -> list[str]:
        """The tables that the code :meth:`emit_body` wrote reads by traced indices, as C arrays
        of this precision (one no live node reads would be an unused-variable warning)."""
        out = []
        for t in self.tables.values():
            flat = t.values.reshape(-1)
            if not any(n.expr.startswith(t.name + "[") for n in self._emitted):
                continue
            vals = ", ".join(self.literal(float(v), _D)[0] for v in flat)
            out.append(f"{storage} {self.ctype} {t.name}[{flat.size}] = {{{vals}}};")
        return out


def c_primitives(trace: Trace) -> dict[str, Callable[..., Any]]:
    """The source's primitives over traced values (see :func:`pdav._rebind.build_backend`).

    ``branch`` evaluates both sides and picks per element, as the JAX and NumPy backends
    do (the source keeps each side finite where the other is taken), so the generated code
    has no control flow at all: its time does not depend on the state.
    """

    def select(c, a, b):
        return trace.select(c, a, b)

    def branch(c, f, g, x):
        if not isinstance(c, Expr):
            return f(x) if c else g(x)
        return tuple(trace.select(c, a, b) for a, b in zip(f(x), g(x), strict=True))

    def fmin(a, b):  # the source's own definition, a if a < b else b
        return trace.select(_lt(a, b), a, b)

    def fmax(a, b):
        return trace.select(_lt(b, a), a, b)

    def _lt(a, b):
        if isinstance(a, Expr):
            return a < b
        if isinstance(b, Expr):
            return b > a
        return a < b

    def unary(fn: str, py: Callable[[float], float]):
        def f(x):
            return trace.call(fn, x) if isinstance(x, Expr) else py(x)

        return f

    return {
        "sqrt": unary("sqrt", math.sqrt),
        "sin": unary("sin", math.sin),
        "cos": unary("cos", math.cos),
        "exp": unary("exp", math.exp),
        "select": select,
        "branch": branch,
        "fmin": fmin,
        "fmax": fmax,
    }
