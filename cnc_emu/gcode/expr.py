"""RS274/NGC expression semantics as LinuxCNC defines them.

Binary operators are left-associative within one precedence level (so ``2**3**2`` is 64);
precedence from low to high: ``AND OR XOR`` < ``EQ NE GT GE LT LE`` < ``+ -`` < ``* / MOD``
< ``**``.
Trigonometric functions work in degrees. ``EQ``/``NE`` compare with LinuxCNC's tolerance 1e-4.
"""

from __future__ import annotations

import math


class ExprError(Exception):
    """An expression could not be evaluated (LinuxCNC wording)."""


BINARY_OPS: dict[str, int] = {
    "and": 2,
    "or": 2,
    "xor": 2,
    "eq": 3,
    "ne": 3,
    "gt": 3,
    "ge": 3,
    "lt": 3,
    "le": 3,
    "+": 4,
    "-": 4,
    "*": 5,
    "/": 5,
    "mod": 5,
    "**": 6,
}

# Longest names first where one is a prefix of another (acos before abs is irrelevant; asin/atan).
FUNCTIONS = (
    "abs",
    "acos",
    "asin",
    "atan",
    "cos",
    "exists",
    "exp",
    "fix",
    "fup",
    "round",
    "ln",
    "sin",
    "sqrt",
    "tan",
)

TOLERANCE_EQUAL = 0.0001


def apply_binary(op: str, a: float, b: float) -> float:
    """Apply one binary operator with LinuxCNC's rules and error messages."""
    if op == "+":
        return a + b
    if op == "-":
        return a - b
    if op == "*":
        return a * b
    if op == "/":
        if b == 0.0:
            raise ExprError("Attempt to divide by zero")
        return a / b
    if op == "mod":
        if b == 0.0:
            raise ExprError("Attempt to divide by zero")
        r = math.fmod(a, b)
        return r + abs(b) if r < 0.0 else r
    if op == "**":
        if a < 0.0 and math.floor(b) != b:
            raise ExprError("Attempt to raise negative to non integer power")
        if a == 0.0 and b < 0.0:
            raise ExprError("Attempt to divide by zero")
        try:
            return float(a**b)
        except OverflowError:
            raise ExprError("Value is not a finite number") from None
    if op == "eq":
        return 1.0 if abs(a - b) < TOLERANCE_EQUAL else 0.0
    if op == "ne":
        return 0.0 if abs(a - b) < TOLERANCE_EQUAL else 1.0
    if op == "gt":
        return 1.0 if a > b else 0.0
    if op == "ge":
        return 1.0 if a >= b else 0.0
    if op == "lt":
        return 1.0 if a < b else 0.0
    if op == "le":
        return 1.0 if a <= b else 0.0
    if op == "and":
        return 0.0 if a == 0.0 or b == 0.0 else 1.0
    if op == "or":
        return 1.0 if a != 0.0 or b != 0.0 else 0.0
    if op == "xor":
        return 1.0 if (a != 0.0) != (b != 0.0) else 0.0
    if op == "atan2":
        return math.degrees(math.atan2(a, b))
    raise ExprError("Unknown operation")


def apply_function(name: str, x: float) -> float:
    """Apply one unary function (degrees for trigonometry)."""
    if not math.isfinite(x):
        raise ExprError("Value is not a finite number")
    if name == "abs":
        return abs(x)
    if name == "acos":
        if x < -1.0 or x > 1.0:
            raise ExprError("Argument to acos out of range")
        return math.degrees(math.acos(x))
    if name == "asin":
        if x < -1.0 or x > 1.0:
            raise ExprError("Argument to asin out of range")
        return math.degrees(math.asin(x))
    if name == "atan":
        return math.degrees(math.atan(x))
    if name == "cos":
        return math.cos(math.radians(x))
    if name == "sin":
        return math.sin(math.radians(x))
    if name == "tan":
        return math.tan(math.radians(x))
    if name == "exp":
        try:
            return math.exp(x)
        except OverflowError:
            raise ExprError("Value is not a finite number") from None
    if name == "fix":
        return float(math.floor(x))
    if name == "fup":
        return float(math.ceil(x))
    if name == "round":
        return float(math.floor(x + 0.5)) if x >= 0 else -float(math.floor(-x + 0.5))
    if name == "ln":
        if x <= 0.0:
            raise ExprError("Zero or negative argument to ln")
        return math.log(x)
    if name == "sqrt":
        if x < 0.0:
            raise ExprError("Negative argument to sqrt")
        return math.sqrt(x)
    raise ExprError("Unknown operation")
