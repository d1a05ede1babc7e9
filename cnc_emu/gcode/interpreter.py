"""RS274/NGC interpreter: runs lexed lines with O-word control flow and emits canonical items.

The program counter walks the source lines; each line is lexed once (cached) when first reached,
so loops and subroutines do not re-lex. Block semantics live in :mod:`cnc_emu.gcode.block`.
Any error becomes a :class:`GcodeError` with file, line and column; nothing is returned for a
program that fails.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

from cnc_emu.config import MachineConfig
from cnc_emu.errors import GcodeError
from cnc_emu.gcode import control
from cnc_emu.gcode.block import BlockError, BlockExecutor
from cnc_emu.gcode.control import ControlIndex, Frame, Params, skipped_duplicate
from cnc_emu.gcode.expr import ExprError
from cnc_emu.gcode.lexer import (
    CAM_LINE,
    LexError,
    OWord,
    ParsedLine,
    evaluate,
    lex_fast,
    lex_line,
)
from cnc_emu.gcode.program import Program
from cnc_emu.gcode.screen import screen_items
from cnc_emu.gcode.tools import ToolTable

cam_match = CAM_LINE.fullmatch
_OLINE = re.compile(r"[ \t]*(?:/[ \t]*)?(?:[nN][ \t\d.]*)?[oO]")


class Interpreter:
    """Interprets one program text; ``run()`` returns the Program or raises GcodeError."""

    def __init__(
        self,
        text: str,
        file: str = "<string>",
        machine: MachineConfig | None = None,
        *,
        max_loop_iterations: int | None = None,
        max_call_depth: int | None = None,
        block_delete: bool = False,
        require_end: bool = False,
        tools: ToolTable | None = None,
        subroutine_path: Sequence[str | Path] | None = None,
    ) -> None:
        self.file = file
        self.block_delete = block_delete
        self.require_end = require_end
        self.lines = text.splitlines()
        self.main_len = len(self.lines)  # subroutine files are appended after the program
        self.segments: list[tuple[int, str]] = [(0, file)]  # (first line index, file name)
        if subroutine_path is None and machine is not None:
            subroutine_path = machine.subroutine_path
        self.sub_path = [Path(d) for d in subroutine_path or ()]
        self.max_loops = max_loop_iterations or control.MAX_LOOP_ITERATIONS
        self.max_depth = max_call_depth or control.MAX_CALL_DEPTH
        self.params = Params(self._special)
        self.block = BlockExecutor(self.params, machine, tools)
        self._cache: dict[int, ParsedLine] = {}
        self.index = ControlIndex(self._owords(self.lines), self.lines)

    def _owords(self, lines: list[str]) -> dict[int, OWord]:
        owords: dict[int, OWord] = {}
        for idx, raw in enumerate(lines):
            if "o" in raw or "O" in raw:
                if _OLINE.match(raw):
                    try:
                        pl = lex_line(raw)
                    except LexError:
                        continue  # reported if and when the line executes
                    if pl.oword is not None and not (pl.deleted and self.block_delete):
                        owords[idx] = pl.oword
        return owords

    def _load_sub_file(self, label: str) -> int:
        """Append ``label.ngc`` (program directory, then the subroutine path); its sub's index."""
        dirs = list(self.sub_path)
        here = Path(self.segments[0][1])
        if here.is_file():
            dirs.insert(0, here.resolve().parent)
        for d in dirs:
            path = d / f"{label}.ngc"
            if path.is_file():
                break
        else:
            where = ", ".join(str(d) for d in dirs) or "no directory (no program file, no path)"
            raise BlockError(f"Subroutine o<{label}> not defined (no {label}.ngc in {where})")
        try:
            text = path.read_bytes().decode("utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            why = exc.strerror if isinstance(exc, OSError) else "not UTF-8"
            raise BlockError(f"Cannot read subroutine file {path}: {why}") from None
        new = text.splitlines()
        offset = len(self.lines)
        self.lines.extend(new)
        self.segments.append((offset, str(path)))
        sub_index = ControlIndex(self._owords(new), new)
        if label not in sub_index.subs:
            raise BlockError(f"Subroutine file {path} does not define o<{label}> sub")
        self.index.merge(sub_index, offset)
        return self.index.subs[label]

    def _where(self, idx: int) -> tuple[str, int]:
        """File and 1-based line of a line index (the program, or an appended subroutine file)."""
        for start, file in reversed(self.segments):
            if idx >= start:
                return file, idx - start + 1
        return self.file, idx + 1

    def _special(self, name: str) -> float | None:
        return self.block.special_param(name)

    # -- errors ---------------------------------------------------------------------------------
    def _error(self, idx: int, message: str, col: int = 1) -> GcodeError:
        file, line = self._where(idx)
        return GcodeError(message, file=file, line=line, col=max(col, 1))

    def _located(self, pc: int, exc: BlockError) -> GcodeError:
        """A GcodeError for a BlockError raised while running line index ``pc``."""
        idx = exc.line - 1 if exc.line else pc
        col = exc.col or self._col_of(idx, exc.letter, exc.code, exc.nth)
        return self._error(idx, exc.message, col)

    def _col_of(self, idx: int, letter: str | None, code: float | None, nth: int = 1) -> int:
        if letter is None:
            raw = self.lines[idx]
            return len(raw) - len(raw.lstrip()) + 1
        try:
            pl = lex_line(self.lines[idx])
        except LexError as exc:
            return exc.col
        seen = 0
        for let, val, col in pl.words:
            if let == letter and (code is None or (isinstance(val, float) and val == code)):
                seen += 1
                if seen == nth:
                    return col
        for let, _val, col in pl.words:
            if let == letter:
                return col
        return 1

    # -- main loop ------------------------------------------------------------------------------
    def run(self) -> Program:
        """Interpret the whole program; return the validated canonical Program."""
        pc = 0
        n = self.main_len
        lines = self.lines
        cache = self._cache
        executed = 0
        loops = 0
        percent_open = percent_closed = False
        first_content = True
        blk = self.block
        while pc < n or (pc < len(lines) and len(self.params.frames) > 1):
            executed += 1
            if executed > control.MAX_EXECUTED_BLOCKS:
                raise self._error(pc, "Program executes too many blocks (runaway loop?)")
            raw = lines[pc]
            pl = cache.get(pc)
            if pl is None:
                cam = cam_match(raw.upper())
                if cam is not None and cam.lastindex and cam.lastindex >= 2:
                    try:
                        done = blk.execute_cam(cam.groups(), pc + 1)
                    except BlockError as exc:
                        raise self._located(pc, exc) from None
                    if done:
                        first_content = False
                        pc += 1
                        continue
                fast = lex_fast(raw)
                if fast is not None:
                    if not fast:
                        pc += 1
                        continue
                    first_content = False
                    try:
                        blk.execute_fast(fast, pc + 1)
                    except BlockError as exc:
                        raise self._located(pc, exc) from None
                    except (ExprError, ValueError, OverflowError) as exc:
                        raise self._error(pc, str(exc)) from None
                    if blk.ended:
                        break
                    if blk.g7x is not None and not blk.g7x.called:
                        try:
                            pc = self._g7x_call(pc)
                        except BlockError as exc:
                            raise self._located(pc, exc) from None
                        continue
                    pc += 1
                    continue
                try:
                    pl = lex_line(raw)
                except LexError as exc:
                    raise self._error(pc, exc.message, exc.col) from None
                cache[pc] = pl
            if pl.percent:
                if first_content:
                    percent_open = True
                    first_content = False
                    pc += 1
                    continue
                if percent_open:
                    percent_closed = True
                    break
                raise self._error(pc, "Bad character '%' used", raw.find("%") + 1)
            if pl.deleted and self.block_delete:
                pc += 1
                continue
            if pl.oword is None and not pl.words and not pl.assigns and not pl.messages:
                pc += 1
                continue
            first_content = False
            if pl.oword is not None:
                try:
                    new_pc = self._oword(pc, pl.oword)
                except BlockError as exc:
                    raise self._error(pc, exc.message, pl.oword.col) from None
                except ExprError as exc:
                    raise self._error(pc, str(exc), pl.oword.col) from None
                if new_pc > pc + 1 and self.index.duplicates:
                    msg = skipped_duplicate(self.index, pl.oword.label, pc, new_pc)
                    if msg is not None:
                        raise self._error(int(msg.split(":", 1)[0]) - 1, msg)
                if new_pc <= pc:
                    loops += 1
                    if loops > self.max_loops:
                        raise self._error(
                            pc, f"Loop iteration limit ({self.max_loops}) exceeded", pl.oword.col
                        )
                pc = new_pc
                continue
            try:
                blk.execute(pl, pc + 1)
            except BlockError as exc:
                raise self._located(pc, exc) from None
            except ExprError as exc:
                raise self._error(pc, str(exc), self._first_col(pl)) from None
            if blk.ended:
                break
            if blk.g7x is not None and not blk.g7x.called:
                try:
                    pc = self._g7x_call(pc)
                except BlockError as exc:
                    raise self._located(pc, exc) from None
                continue
            pc += 1
        last = min(pc, n - 1) if n else 0
        if self.require_end and not blk.ended and not percent_closed:
            if percent_open or not any(line.strip() for line in self.lines[:n]):
                raise self._error(max(n - 1, 0), "File ended with no percent sign")
            raise self._error(max(n - 1, 0), "File ended with no percent sign or program end")
        if len(self.params.frames) > 1 and not blk.ended:
            fr = self.params.frames[-1]
            raise self._error(
                fr.call_line, f"End of file inside subroutine o<{fr.label}> (missing endsub)"
            )
        try:
            blk.finish(last + 1)
        except BlockError as exc:
            raise self._located(last, exc) from None
        items = tuple(blk.items)
        straight = blk.straight.bind(items)
        # the figures of the load screen, now (the G1 moves from their record, by columns)
        screen = screen_items(items, straight)
        return Program(
            items=items, file=self.file, source_lines=n, straight=straight, screen=screen
        )

    @staticmethod
    def _first_col(pl: ParsedLine) -> int:
        if pl.words:
            return pl.words[0][2]
        if pl.assigns:
            return pl.assigns[0][2]
        return 1

    # -- O-words --------------------------------------------------------------------------------
    def _partner(self, idx: int, what: str) -> int:
        p = self.index.partner.get(idx)
        if p is None:
            raise BlockError(self.index.errors.get(idx, f"Missing {what} for this o-word"))
        return p

    def _cond(self, ow: OWord) -> float:
        if not ow.args:
            raise BlockError(f"Missing expression after o-word {ow.keyword}")
        return evaluate(ow.args[0], self.params)

    def _oword(self, pc: int, ow: OWord) -> int:
        if pc in self.index.errors:
            raise BlockError(self.index.errors[pc])
        kw = ow.keyword
        idx = self.index
        frame = self.params.frames[-1]
        if kw == "sub":
            return self._partner(pc, f"endsub for o<{ow.label}> sub") + 1
        if kw in ("endsub", "return"):
            if len(self.params.frames) == 1:
                text = self.lines[pc].strip()
                raise BlockError(f"{pc + 1}: not in a subroutine definition: '{text}'")
            if ow.args:
                value = evaluate(ow.args[0], self.params)
                self.params.globals["_value"] = value
                self.params.globals["_value_returned"] = 1.0
            else:
                self.params.globals["_value_returned"] = 0.0
            self.params.frames.pop()
            for k in range(1, 31):
                if k in frame.saved:
                    self.params.num[k] = frame.saved[k]
                else:
                    self.params.num.pop(k, None)
            if frame.g7x:
                self.block.g7x_finish(pc + 1)  # errors name the endsub line, as LinuxCNC's
            return frame.return_pc
        if kw == "call":
            start = idx.subs.get(ow.label)
            if start is None:
                start = self._load_sub_file(ow.label)
                idx = self.index
            self._partner(start, f"endsub for o<{ow.label}> sub")
            if len(self.params.frames) > self.max_depth:
                raise BlockError(f"Too many nested subroutine calls (limit {self.max_depth})")
            args = [evaluate(a, self.params) for a in ow.args]
            if len(args) > 30:
                raise BlockError("Too many arguments to subroutine call (max 30)")
            saved = {k: self.params.num[k] for k in range(1, 31) if k in self.params.num}
            for k in range(1, 31):
                self.params.num.pop(k, None)
            for k, v in enumerate(args, start=1):
                self.params.num[k] = v
            self.params.frames.append(
                Frame(return_pc=pc + 1, label=ow.label, saved=saved, call_line=pc)
            )
            return start + 1
        if kw in ("if", "elseif"):
            if kw == "elseif":
                # Reached in normal flow: the previous branch ran; skip to endif.
                return idx.endif.get(pc, self._partner(pc, "endif")) + 1
            return self._branch(pc, ow)
        if kw == "else":
            return self._endif(pc) + 1
        if kw == "endif":
            return pc + 1
        if kw == "while":
            if pc in idx.dowhile_end:
                if self._cond(ow) != 0.0:
                    return self._partner(pc, "do") + 1
                return pc + 1
            if self._cond(ow) != 0.0:
                self._partner(pc, f"endwhile for o<{ow.label}>")
                return pc + 1
            return self._partner(pc, f"endwhile for o<{ow.label}>") + 1
        if kw == "endwhile":
            return self._partner(pc, "while")
        if kw == "do":
            self._partner(pc, f"while for o<{ow.label}> do")
            return pc + 1
        if kw == "repeat":
            end = self._partner(pc, f"endrepeat for o<{ow.label}>")
            count = self._cond(ow)
            if count != round(count):
                raise BlockError("Repeat count must be an integer")
            if count <= 0:
                return end + 1
            frame.repeat_left[pc] = int(count)
            return pc + 1
        if kw == "endrepeat":
            start = self._partner(pc, "repeat")
            left = frame.repeat_left.get(start, 1) - 1
            if left > 0:
                frame.repeat_left[start] = left
                return start + 1
            frame.repeat_left.pop(start, None)
            return pc + 1
        if kw in ("break", "continue"):
            loop = idx.loop_of.get(pc)
            if loop is None:
                raise BlockError(idx.errors.get(pc, f"{kw} outside a loop"))
            end = self._partner(loop, "loop end")
            start_kw = self._cache_oword(loop)
            if kw == "break":
                frame.repeat_left.pop(loop, None)
                return end + 1
            if start_kw == "while":
                return loop
            return end  # do-while: evaluate the condition; repeat: count down
        raise BlockError(f"Unknown o-word keyword {kw}")

    def _g7x_call(self, pc: int) -> int:
        """Run the profile subroutine of the G7x cycle started on line ``pc``."""
        req = self.block.g7x
        assert req is not None
        req.called = True
        label = self.block.g7x_label()
        start = self.index.subs.get(label)
        if start is None:
            start = self._load_sub_file(label)
        self._partner(start, f"endsub for o<{label}> sub")
        saved = {k: self.params.num[k] for k in range(1, 31) if k in self.params.num}
        self.params.frames.append(
            Frame(return_pc=pc + 1, label=label, saved=saved, call_line=pc, g7x=True)
        )
        return start + 1

    def _cache_oword(self, idx: int) -> str:
        return lex_line(self.lines[idx]).oword.keyword  # type: ignore[union-attr]

    def _endif(self, pc: int) -> int:
        end = self.index.endif.get(pc)
        if end is None:
            raise BlockError(self.index.errors.get(pc, "Missing endif for this o-word"))
        return end

    def _branch(self, pc: int, ow: OWord) -> int:
        """Evaluate an if/elseif chain starting at ``pc``; return the next pc to run."""
        self._endif(pc)
        cur, cur_ow = pc, ow
        while True:
            if cur_ow.keyword == "else":
                return cur + 1
            if cur_ow.keyword == "endif":
                return cur + 1
            if self._cond(cur_ow) != 0.0:
                return cur + 1
            nxt = self._partner(cur, "endif")
            nxt_ow = lex_line(self.lines[nxt]).oword
            if nxt_ow is None:
                raise BlockError("Broken if chain")
            cur, cur_ow = nxt, nxt_ow
