"""Coefficient expressions: scenario data such as ``"0.01*(1 + 0.3*sin(2*pi*x))"``.

A scenario is data, never a code edit, so spatial coefficients and time signals are written as
arithmetic expressions in a small whitelisted language: numbers, ``+ - * / **``, parentheses,
the variables a context allows (``x``, ``y``, ``t``), the constants ``pi``, ``lx``, ``ly``, the
scenario's named ``parameters`` and the functions below. Expressions are parsed once with
:mod:`ast`, checked node by node, and evaluated vectorized with numpy; nothing else of Python
is reachable.

Expressions are bounded: at most :data:`MAX_LENGTH` characters and :data:`MAX_DEPTH` levels of
nesting (a sum of n terms nests n deep), checked before Python's parser and compiler could
recurse (a 10^5-fold ``-`` or a 1000-term sum is an ExpressionError, never a RecursionError).
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hazard_core.arraytypes import FloatArray

ARITY: Mapping[str, int] = {"minimum": 2, "maximum": 2}  # every other function takes 1
FUNCTIONS: Mapping[str, Callable[..., Any]] = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "exp": np.exp,
    "log": np.log,
    "sqrt": np.sqrt,
    "abs": np.abs,
    "tanh": np.tanh,
    "sinh": np.sinh,
    "cosh": np.cosh,
    "arctan": np.arctan,
    "heaviside": lambda v: np.heaviside(v, 1.0),
    "minimum": np.minimum,
    "maximum": np.maximum,
}
VARIABLES = ("x", "y", "t")
MAX_LENGTH = 2000
"""Characters of one expression (the paper's longest has 90)."""
MAX_DEPTH = 100
"""Nesting depth of one expression's syntax tree (a 50-term series nests ~100 deep)."""
CONSTANTS = ("pi", "lx", "ly")

_ALLOWED_NODES = (
    ast.Expression,
    ast.BinOp,
    ast.UnaryOp,
    ast.Call,
    ast.Name,
    ast.Load,
    ast.Constant,
    ast.Add,
    ast.Sub,
    ast.Mult,
    ast.Div,
    ast.Pow,
    ast.USub,
    ast.UAdd,
)


class ExpressionError(ValueError):
    """An expression that does not parse or uses something outside the language."""


def _clip(text: str, limit: int = 80) -> str:
    """``repr(text)``, at most ``limit`` characters of it (error messages stay short)."""
    out = repr(text)
    return out if len(out) <= limit else out[: limit - 4] + "...'"


def _depth(tree: ast.AST) -> int:
    """Nesting depth of a syntax tree, without recursion."""
    deepest, stack = 0, [(tree, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        stack.extend((child, d + 1) for child in ast.iter_child_nodes(node))
    return deepest


@dataclass(frozen=True)
class Expr:
    """A parsed, checked coefficient expression.

    ``variables`` is the subset of ``x``, ``y``, ``t`` the expression uses; an expression with
    none is a constant and ``value`` holds it.
    """

    source: str
    variables: frozenset[str]
    _fn: Callable[..., Any] = field(repr=False, compare=False)
    constants: tuple[tuple[str, float], ...] = ()

    @property
    def is_constant(self) -> bool:
        return not self.variables

    def __call__(
        self,
        *,
        x: FloatArray | float = 0.0,
        y: FloatArray | float = 0.0,
        t: float = 0.0,
        lx: float = 1.0,
        ly: float = 1.0,
    ) -> FloatArray:
        """Evaluate, broadcasting the result to the common shape of ``x`` and ``y``."""
        with np.errstate(all="ignore"):
            out = self._fn(x, y, t, lx, ly)
        shape = np.broadcast_shapes(np.shape(x), np.shape(y))
        return np.broadcast_to(np.asarray(out, dtype=np.float64), shape).astype(np.float64)

    def scalar(self, *, x: float = 0.0, y: float = 0.0, t: float = 0.0, lx: float = 1.0,
               ly: float = 1.0) -> float:
        """Evaluate at one point / time (the per-step path: no array work)."""
        with np.errstate(all="ignore"):
            return float(self._fn(x, y, t, lx, ly))

    def signal(self, t: FloatArray, *, lx: float = 1.0, ly: float = 1.0) -> FloatArray:
        """Evaluate a time signal at the times ``t`` (s), shape of ``t``; a value that
        :meth:`scalar` would fail on (a division by zero) is inf or NaN here."""
        with np.errstate(all="ignore"):
            out = self._fn(0.0, 0.0, np.asarray(t, dtype=np.float64), lx, ly)
        return np.broadcast_to(np.asarray(out, dtype=np.float64), np.shape(t)).astype(np.float64)


def parse(source: object, allowed: tuple[str, ...],
          constants: Mapping[str, float] | None = None) -> Expr:
    """Parse ``source`` allowing only the variables in ``allowed`` and the named ``constants``
    (a scenario's ``parameters``), whose values are bound into the expression.

    Raises :class:`ExpressionError` naming the offending name or construct.
    """
    if isinstance(source, bool):
        raise ExpressionError(f"{source!r} is a boolean, not a number or expression")
    if isinstance(source, int | float):
        try:
            text = repr(float(source))
        except OverflowError:
            raise ExpressionError("a number beyond the float range") from None
    elif isinstance(source, str):
        text = source.strip()
    else:
        kind = type(source).__name__
        raise ExpressionError(f"a {kind}, expected a number or string")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"{len(text)} characters, more than the {MAX_LENGTH} allowed")
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"cannot parse {_clip(text)}: {exc.msg}") from None
    except (RecursionError, MemoryError):
        raise ExpressionError(f"nested more than {MAX_DEPTH} levels deep") from None
    if _depth(tree) > MAX_DEPTH:
        raise ExpressionError(f"nested more than {MAX_DEPTH} levels deep (a sum or product of "
                              "n terms nests n deep)")
    shown = _clip(text)
    consts = dict(constants or {})
    used: set[str] = set()
    call_names: set[int] = set()
    for node in ast.walk(tree):
        if not isinstance(node, _ALLOWED_NODES):
            raise ExpressionError(f"{type(node).__name__} is not allowed in {shown}")
        if isinstance(node, ast.Constant) and (
            isinstance(node.value, bool) or not isinstance(node.value, int | float)
        ):
            raise ExpressionError(f"constant {repr(node.value)[:40]} is not a number in {shown}")
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
                raise ExpressionError(
                    f"unknown function in {shown}; allowed: {', '.join(sorted(FUNCTIONS))}"
                )
            if node.keywords:
                raise ExpressionError(f"keyword arguments are not allowed in {shown}")
            want = ARITY.get(node.func.id, 1)
            if len(node.args) != want:
                raise ExpressionError(f"{node.func.id}() takes {want} argument(s), got "
                                      f"{len(node.args)} in {shown}")
            call_names.add(id(node.func))
        if isinstance(node, ast.Name):
            name = node.id
            if name in FUNCTIONS:
                continue  # checked below: only as the callee of a call
            if name in CONSTANTS or name in consts:
                continue
            if name not in allowed:
                raise ExpressionError(
                    f"name '{name[:40]}' is not allowed in {shown}; variables here: "
                    f"{', '.join(allowed) or 'none'}; constants: {', '.join(CONSTANTS)}"
                )
            used.add(name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id in FUNCTIONS and id(node) not in call_names:
            raise ExpressionError(f"function '{node.id}' used as a value in {shown}")
    # Integer constants become floats: no big-integer arithmetic (10**400, 9**9**9).
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, int):
            try:
                node.value = float(node.value)
            except OverflowError:
                raise ExpressionError(f"the integer {str(node.value)[:20]}... in {shown} is "
                                      "beyond the float range (about 1.8e308)") from None
    args = ast.arguments(posonlyargs=[], args=[ast.arg(arg=a) for a in ("x", "y", "t", "lx", "ly")],
                         kwonlyargs=[], kw_defaults=[], defaults=[])
    lam = ast.fix_missing_locations(ast.Expression(body=ast.Lambda(args=args, body=tree.body)))
    env: dict[str, Any] = {"__builtins__": {}, "pi": math.pi, **FUNCTIONS, **consts}
    try:
        fn = eval(compile(lam, "<expr>", "eval"), env)  # a checked AST only
    except (RecursionError, MemoryError):
        raise ExpressionError(f"nested more than {MAX_DEPTH} levels deep") from None
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    bound = tuple(sorted((k, float(v)) for k, v in consts.items() if k in names))
    return Expr(text, frozenset(used & set(VARIABLES)), fn, bound)
