"""Line lexer for RS274/NGC: comments, words, parameter settings, O-words, expressions.

A source line becomes a :class:`ParsedLine`. Word values are either plain floats (the common case,
parsed by a compiled-regex fast path) or :data:`Node` callables that evaluate an expression or a
parameter reference against a :class:`ParamContext` when the block executes.

Like LinuxCNC, the lexer lower-cases the line and drops spaces and tabs outside comments, so
``G 1 X 1 . 5`` reads as ``g1x1.5``. Columns in errors refer to the original line (1-based).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from cnc_emu.gcode.expr import BINARY_OPS, FUNCTIONS, ExprError, apply_binary, apply_function


class ParamContext(Protocol):
    """What an expression node needs from the interpreter to evaluate."""

    def get_num(self, index: float) -> float: ...

    def get_named(self, name: str) -> float: ...

    def exists(self, name: str) -> bool: ...


Node = Callable[[ParamContext], float]
Value = float | Node


class LexError(Exception):
    """A lexing error at a 1-based column of the original line."""

    def __init__(self, message: str, col: int) -> None:
        super().__init__(message)
        self.message = message
        self.col = col


@dataclass(slots=True)
class OWord:
    """An O-word control statement: ``o<label> keyword [args]``."""

    label: str
    keyword: str
    args: list[Value]
    col: int


@dataclass(slots=True)
class ParsedLine:
    """One lexed source line."""

    words: list[tuple[str, Value, int]] = field(default_factory=list)  # (letter, value, col)
    assigns: list[tuple[Value, Value, int]] = field(default_factory=list)  # (#index|name, value)
    messages: list[str] = field(default_factory=list)
    oword: OWord | None = None
    deleted: bool = False  # starts with the block-delete slash '/'
    percent: bool = False  # a '%' program delimiter line
    fast: bool = False  # all values are plain floats and columns are not tracked


# ASCII digits only: float() would also accept other Unicode digits, LinuxCNC does not.
_SIMPLE_LINE = re.compile(r"(?:[A-Z][-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+) ?)*")
_FAST_LINE = re.compile(r"[ \t]*(?:[A-Z][ \t]*[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)[ \t]*)*\r?\n?")
_FAST_WORD = re.compile(r"([A-Z])[ \t]*([-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+))")
_NUMBER = re.compile(r"[0-9]+\.?[0-9]*|\.[0-9]+")
_LINE_NUMBER = re.compile(r"n[0-9]*\.?[0-9]*")
_MSG = re.compile(r"\s*msg\s*,(.*)$", re.IGNORECASE | re.DOTALL)
_KEYWORDS = (
    "endsub",
    "endwhile",
    "endrepeat",
    "endif",
    "elseif",
    "else",
    "sub",
    "call",
    "return",
    "if",
    "while",
    "do",
    "repeat",
    "break",
    "continue",
)
WORD_LETTERS = frozenset("abcdefghijklmpqrstxyz@^")  # u, v, w: no such axes; @ ^ polar
_FUNCTION_INITIALS = frozenset(name[0] for name in FUNCTIONS)


_NUM = r"([-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+))"
# The commonest CAM line, matched in one call: [N..] [G1|G01] [X..] [Y..] [Z..] [F..]
CAM_LINE = re.compile(
    rf"(?:N[0-9]+ ?)?(G0?1 ?)?(?:X{_NUM} ?)?(?:Y{_NUM} ?)?(?:Z{_NUM} ?)?(?:F{_NUM} ?)?"
)


def lex_fast(text: str) -> list[tuple[str, str]] | None:
    """Words of a plain line (letters and numbers only) or None if the slow path is needed."""
    up = text.upper()
    if _SIMPLE_LINE.fullmatch(up) is None and _FAST_LINE.fullmatch(up) is None:
        return None
    return _FAST_WORD.findall(up)


def _strip(text: str) -> tuple[str, list[int], list[str]]:
    """Lower-case, drop blanks and comments; return (chars, 1-based columns, comment texts)."""
    chars: list[str] = []
    cols: list[int] = []
    comments: list[str] = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "(":
            j = i + 1
            while j < n and text[j] != ")":
                if text[j] == "(":
                    raise LexError("Nested comment found", j + 1)
                j += 1
            if j >= n:
                raise LexError("Unclosed comment found", i + 1)
            comments.append(text[i + 1 : j])
            i = j + 1
            continue
        if c == ";":
            break
        if c in " \t\r\n":
            i += 1
            continue
        chars.append(c.lower())
        cols.append(i + 1)
        i += 1
    cols.append(len(text) + 1)
    return "".join(chars), cols, comments


class _Reader:
    """Recursive-descent reader over the stripped, lower-cased line."""

    __slots__ = ("s", "cols", "i")

    def __init__(self, s: str, cols: list[int]) -> None:
        self.s = s
        self.cols = cols
        self.i = 0

    def col(self, i: int | None = None) -> int:
        k = self.i if i is None else i
        return self.cols[min(k, len(self.cols) - 1)]

    def fail(self, message: str, i: int | None = None) -> LexError:
        return LexError(message, self.col(i))

    def peek(self) -> str:
        return self.s[self.i] if self.i < len(self.s) else ""

    def real_value(self) -> Value:
        c = self.peek()
        if c == "":
            raise self.fail("No characters found in reading real value")
        if c == "[":
            return self.expression()
        if c == "#":
            return self.parameter()
        if c in "+-":
            self.i += 1
            v = self.real_value()
            if c == "+":
                return v
            if isinstance(v, float):
                return -v
            return lambda ctx, v=v: -v(ctx)
        if c.isalpha():
            return self.function()
        m = _NUMBER.match(self.s, self.i)
        if m is None:
            raise self.fail("No characters found in reading real value")
        if m.end() < len(self.s) and self.s[m.end()] == ".":
            tail = re.compile(r"[0-9.]*").match(self.s, m.start())
            text = tail.group() if tail else m.group()
            raise self.fail(f"bad number format (trailing characters) parsing '{text}'")
        self.i = m.end()
        return float(m.group())

    def expression(self) -> Value:
        start = self.i
        self.i += 1  # '['
        values: list[Value] = [self.real_value()]
        ops: list[str] = []
        while True:
            if self.i >= len(self.s):
                raise self.fail("Unclosed expression", start)
            if self.s[self.i] == "]":
                self.i += 1
                break
            op = self.operator()
            prec = BINARY_OPS[op]
            while ops and BINARY_OPS[ops[-1]] >= prec:
                _reduce(values, ops)
            ops.append(op)
            values.append(self.real_value())
        while ops:
            _reduce(values, ops)
        return values[0]

    def operator(self) -> str:
        s, i = self.s, self.i
        if s.startswith("**", i):
            self.i += 2
            return "**"
        if s[i] in "*/+-":
            self.i += 1
            return s[i]
        for name in ("mod", "and", "xor", "or", "eq", "ne", "gt", "ge", "lt", "le"):
            if s.startswith(name, i):
                self.i += len(name)
                return name
        raise self.fail("Unknown operation")

    def function(self) -> Value:
        s, i = self.s, self.i
        for name in FUNCTIONS:
            if s.startswith(name, i):
                break
        else:
            # LinuxCNC's read_operation_unary: a letter that starts some function name but
            # not this one is an unknown word; any other letter cannot start an operation.
            if s[i] in _FUNCTION_INITIALS:
                raise self.fail(f"Unknown word starting with {s[i]}")
            raise self.fail("Unknown word where unary operation could be")
        self.i += len(name)
        if self.peek() != "[":
            raise self.fail("Left bracket missing after unary operation name")
        if name == "exists":
            self.i += 1
            if not self.s.startswith("#<", self.i):
                raise self.fail("EXISTS argument must be a named parameter")
            end = self.s.find(">", self.i)
            if end < 0:
                raise self.fail("Named parameter not terminated")
            pname = self.s[self.i + 2 : end]
            self.i = end + 1
            if self.peek() != "]":
                raise self.fail("Unclosed expression")
            self.i += 1
            return lambda ctx, p=pname: 1.0 if ctx.exists(p) else 0.0
        arg = self.expression()
        if name == "atan":
            if self.peek() != "/":
                raise self.fail("Slash missing after first atan argument")
            self.i += 1
            if self.peek() != "[":
                raise self.fail("Left bracket missing after slash with atan")
            arg2 = self.expression()
            return _combine("atan2", arg, arg2, self.col())
        return _unary(name, arg, self.col())

    def parameter(self) -> Node:
        col = self.col()
        self.i += 1  # '#'
        if self.peek() == "<":
            name = self.named_parameter()
            return lambda ctx, n=name: ctx.get_named(n)
        index = self.real_value()
        if isinstance(index, float):
            _check_index(index, col)
            return lambda ctx, k=index: ctx.get_num(k)
        return lambda ctx, k=index: ctx.get_num(k(ctx))

    def named_parameter(self) -> str:
        """The name of ``<name>`` at the cursor (after the '#'); moves past the '>'."""
        end = self.s.find(">", self.i)
        if end < 0:
            raise self.fail("Named parameter not terminated")
        name = self.s[self.i + 1 : end]
        if not name:
            raise self.fail("Named parameter name is empty")
        self.i = end + 1
        return name

    def param_target(self) -> tuple[Value, int]:
        """The left side of ``#n = value``: a float index or a named-parameter string."""
        col = self.col()
        self.i += 1
        if self.peek() == "<":
            return self.named_parameter(), col  # type: ignore[return-value]
        index = self.real_value()
        if isinstance(index, float):
            _check_index(index, col)
        return index, col


def _check_index(index: float, col: int) -> None:
    if index != round(index) or not 1 <= index <= 5601:
        raise LexError("Parameter number out of range", col)


def _reduce(values: list[Value], ops: list[str]) -> None:
    op = ops.pop()
    b = values.pop()
    a = values.pop()
    values.append(_combine(op, a, b, 0))


def _combine(op: str, a: Value, b: Value, col: int) -> Value:
    if isinstance(a, float) and isinstance(b, float):
        try:
            return apply_binary(op, a, b)
        except ExprError:
            pass  # report when (and only if) the block executes
    fa = a if not isinstance(a, float) else (lambda ctx, x=a: x)
    fb = b if not isinstance(b, float) else (lambda ctx, x=b: x)
    return lambda ctx: apply_binary(op, fa(ctx), fb(ctx))


def _unary(name: str, arg: Value, col: int) -> Value:
    if isinstance(arg, float):
        try:
            return apply_function(name, arg)
        except ExprError:
            pass
        return lambda ctx: apply_function(name, arg)
    return lambda ctx: apply_function(name, arg(ctx))


def lex_line(text: str) -> ParsedLine:
    """Lex one source line (without its line end) into a ParsedLine; raises LexError."""
    try:
        return _lex_line(text)
    except RecursionError:
        raise LexError("Expression nested too deeply", 1) from None


def _lex_line(text: str) -> ParsedLine:
    s, cols, comments = _strip(text)
    out = ParsedLine()
    for com in comments:
        m = _MSG.match(com)
        if m:
            out.messages.append(m.group(1).strip())
    if not s:
        return out
    r = _Reader(s, cols)
    if s[0] == "/":
        out.deleted = True  # the interpreter skips it only when block delete is switched on
        r.i = 1
        if len(s) == 1:
            return out
    if s == "%":
        out.percent = True
        return out
    if r.peek() == "n":
        m = _LINE_NUMBER.match(s, r.i)
        r.i = m.end() if m else r.i + 1
    if r.peek() == "o":
        out.oword = _oword(r)
        return out
    while r.i < len(s):
        c = s[r.i]
        if c == "#":
            target, col = r.param_target()
            if r.peek() != "=":
                raise r.fail("Equal sign missing in parameter setting")
            r.i += 1
            out.assigns.append((target, r.real_value(), col))
            continue
        if c in WORD_LETTERS:
            col = r.col()
            r.i += 1
            if r.i >= len(s):
                raise LexError("No characters found in reading real value", r.col())
            out.words.append((c.upper(), r.real_value(), col))
            continue
        raise r.fail(f"Bad character '{c}' used")
    return out


def _oword(r: _Reader) -> OWord:
    col = r.col()
    r.i += 1
    s = r.s
    if r.peek() == "<":
        end = s.find(">", r.i)
        if end < 0:
            raise r.fail("Named parameter not terminated")
        label = s[r.i + 1 : end]
        r.i = end + 1
    else:
        m = _NUMBER.match(s, r.i)
        if m is None:
            raise r.fail("Bad o-word number or name")
        v = float(m.group())
        if v != int(v):
            raise r.fail("O-word number must be an integer")
        label = str(int(v))
        r.i = m.end()
    for kw in _KEYWORDS:
        if s.startswith(kw, r.i):
            r.i += len(kw)
            break
    else:
        raise r.fail("Unknown control command in o word")
    args: list[Value] = []
    while r.i < len(s):
        if r.peek() != "[":
            raise r.fail(f"Bad character '{r.peek()}' used")
        args.append(r.expression())
    return OWord(label, kw, args, col)


def evaluate(value: Value, ctx: ParamContext) -> float:
    """Evaluate a word value (float or node) to a finite float."""
    try:
        v = value if isinstance(value, float) else value(ctx)
    except RecursionError:
        raise ExprError("Expression nested too deeply") from None
    if not math.isfinite(v):
        raise ExprError("Value is not a finite number")
    return v
