"""Coefficient expressions: scenario data such as ``"0.01*(1 + 0.3*sin(2*pi*x))"``.

A scenario is data, never a code edit, so spatial coefficients and time signals are written as
arithmetic expressions in a small whitelisted language: numbers, ``+ - * / **``, parentheses,
the variables a context allows (``x``, ``y``, ``t``), the constants ``pi``, ``lx``, ``ly``, the
scenario's named ``parameters`` and the functions below. Expressions are parsed once with
:mod:`ast`, checked node by node, and evaluated vectorized with numpy; nothing else of Python
is reachable.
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


def parse(source: object, allowed: tuple[str, ...],
          constants: Mapping[str, float] | None = None) -> Expr:
    """Parse ``source`` allowing only the variables in ``allowed`` and the named ``constants``
    (a scenario's ``parameters``), whose values are bound into the expression.

    Raises :class:`ExpressionError` naming the offending name or construct.
    """
    if isinstance(source, bool):
        raise ExpressionError(f"{source!r} is a boolean, not a number or expression")
    if isinstance(source, int | float):
        text = repr(float(source))
    elif isinstance(source, str):
        text = source.strip()
    else:
        kind = type(source).__name__
        raise ExpressionError(f"{source!r} is a {kind}, expected a number or string")
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"cannot parse {text!r}: {exc.msg}") from None
    consts = dict(constants or {})
    used: set[str] = set()
    call_names: set[int] = set()
    for node in ast.walk(tree):
        if not isinstance(node, _ALLOWED_NODES):
            raise ExpressionError(f"{type(node).__name__} is not allowed in {text!r}")
        if isinstance(node, ast.Constant) and (
            isinstance(node.value, bool) or not isinstance(node.value, int | float)
        ):
            raise ExpressionError(f"constant {node.value!r} is not a number in {text!r}")
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
                raise ExpressionError(
                    f"unknown function in {text!r}; allowed: {', '.join(sorted(FUNCTIONS))}"
                )
            if node.keywords:
                raise ExpressionError(f"keyword arguments are not allowed in {text!r}")
            want = ARITY.get(node.func.id, 1)
            if len(node.args) != want:
                raise ExpressionError(f"{node.func.id}() takes {want} argument(s), got "
                                      f"{len(node.args)} in {text!r}")
            call_names.add(id(node.func))
        if isinstance(node, ast.Name):
            name = node.id
            if name in FUNCTIONS:
                continue  # checked below: only as the callee of a call
            if name in CONSTANTS or name in consts:
                continue
            if name not in allowed:
                raise ExpressionError(
                    f"name '{name}' is not allowed in {text!r}; variables here: "
                    f"{', '.join(allowed) or 'none'}; constants: {', '.join(CONSTANTS)}"
                )
            used.add(name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id in FUNCTIONS and id(node) not in call_names:
            raise ExpressionError(f"function '{node.id}' used as a value in {text!r}")
    # Integer constants become floats: no big-integer arithmetic (10**400, 9**9**9).
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, int):
            node.value = float(node.value)
    args = ast.arguments(posonlyargs=[], args=[ast.arg(arg=a) for a in ("x", "y", "t", "lx", "ly")],
                         kwonlyargs=[], kw_defaults=[], defaults=[])
    lam = ast.fix_missing_locations(ast.Expression(body=ast.Lambda(args=args, body=tree.body)))
    env: dict[str, Any] = {"__builtins__": {}, "pi": math.pi, **FUNCTIONS, **consts}
    fn = eval(compile(lam, "<expr>", "eval"), env)  # a checked AST only
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    bound = tuple(sorted((k, float(v)) for k, v in consts.items() if k in names))
    return Expr(text, frozenset(used & set(VARIABLES)), fn, bound)
