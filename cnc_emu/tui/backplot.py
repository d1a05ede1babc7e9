"""The backplot: the programmed toolpath and the executed path on a braille canvas.

Every terminal cell holds 2×4 braille dots. The programmed path is sampled once per program
through the curve protocol (``curve(u)`` and ``curve.curvature(u)``: lines, arcs, NURBS and any
other Curve alike, so that a new segment kind needs nothing here), then projected and
rasterised with numpy. Rasterising *is* the display decimation: whatever the number of segments,
a frame costs the dots of the screen, and the path data is never thinned. The programmed layer
is cached per view, zoom, pan and size; a frame redraws only the executed path and the tool.

Colours: the programmed path by its planned feed (dim while the part is still unplanned), the
executed path by the commanded feed (or its chord error), on one key sampled from matplotlib's
turbo colormap; the current segment is bright white, the tool a magenta cross.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from rich.segment import Segment
from rich.style import Style
from textual.geometry import Size
from textual.reactive import reactive
from textual.strip import Strip
from textual.widget import Widget

VIEWS = ("XY", "XZ", "YZ", "ISO")
# dot (row % 4, col % 2) -> braille bit
_BITS = np.array([[0x01, 0x08], [0x02, 0x10], [0x04, 0x20], [0x40, 0x80]], dtype=np.uint8)
# feed key: matplotlib's turbo colormap sampled to FEED_BANDS colours, slow (blue) to fast (red);
# its ends are cut where it turns too dark for a dark terminal. Every band is saturated: no feed
# renders near white, which is the current segment's colour.
FEED_BANDS = 10
TURBO_RANGE = (0.08, 0.95)


def _turbo(n: int) -> tuple[str, ...]:
    from matplotlib import colormaps
    from matplotlib.colors import to_hex

    return tuple(to_hex(c) for c in colormaps["turbo"](np.linspace(*TURBO_RANGE, n)))


FEED_COLORS = _turbo(FEED_BANDS)
# colour indices: 0 = empty, 1 = unplanned, 2 = current, 3 = tool, 4.. feed bands
_UNPLANNED, _CURRENT, _TOOL, _FEED0 = 1, 2, 3, 4
_STYLES = [Style(), Style(color="grey42"), Style(color="white", bold=True)]
_STYLES += [Style(color="magenta", bold=True)]
_STYLES += [Style(color=c) for c in FEED_COLORS]
DISPLAY_TOL_MM = 0.01  # chord of the sampled programmed path
MAX_PIECES = 256  # per segment


@dataclass(frozen=True, slots=True)
class Toolpath:
    """The programmed path sampled for display: points (n, 3), the arc length of each and the
    segment each belongs to."""

    xyz: np.ndarray
    s: np.ndarray
    seg: np.ndarray
    seg_start: np.ndarray  # index in xyz of each segment's first point (len(segments) + 1)
    lines: np.ndarray  # source line of each segment


def sample_path(path: Any, tol_mm: float = DISPLAY_TOL_MM) -> Toolpath:
    """Points along every segment of `path`, through the curve protocol only: a curved piece
    gets enough points for a chord of `tol_mm` (sagitta L²κ/8), a straight one its two ends."""
    pts: list[np.ndarray] = []
    ss: list[np.ndarray] = []
    segs: list[np.ndarray] = []
    starts = [0]
    probe = np.linspace(0.0, 1.0, 9)
    for i, seg in enumerate(path.segments):
        c = seg.curve
        u0, u1 = c.interval
        length = float(path.s_start[i + 1] - path.s_start[i])
        k_max = float(np.max(c.curvature(u0 + (u1 - u0) * probe)))
        pieces = 1
        if k_max * length > 1e-9:
            pieces = int(min(MAX_PIECES, math.ceil(length / math.sqrt(8.0 * tol_mm / k_max))))
        brk = np.asarray(c.breakpoints(), dtype=float)
        u = np.unique(np.concatenate([np.linspace(u0, u1, max(1, pieces) + 1), brk]))
        frac = (u - u0) / (u1 - u0) if u1 > u0 else np.zeros_like(u)
        if i > 0:  # the start is the end of the previous segment
            u, frac = u[1:], frac[1:]
        pts.append(np.asarray(c(u), dtype=float).reshape(-1, 3))
        ss.append(path.s_start[i] + frac * length)
        segs.append(np.full(len(u), i))
        starts.append(starts[-1] + len(u))
    return Toolpath(
        xyz=np.concatenate(pts),
        s=np.concatenate(ss),
        seg=np.concatenate(segs),
        seg_start=np.asarray(starts),
        lines=np.array([seg.line for seg in path.segments]),
    )


def project(xyz: np.ndarray, view: str) -> np.ndarray:
    """(n, 2) screen-plane coordinates (right, up) of points (n, 3) in the view."""
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    if view == "XY":
        return np.column_stack([x, y])
    if view == "XZ":
        return np.column_stack([x, z])
    if view == "YZ":
        return np.column_stack([y, z])
    c30 = math.cos(math.pi / 6)
    return np.column_stack([(x - y) * c30, (x + y) * 0.5 + z])


class Canvas:
    """Braille dots of a cell grid, each cell with the colour index last drawn into it."""

    def __init__(self, cols: int, rows: int) -> None:
        self.cols, self.rows = cols, rows
        self.bits = np.zeros((rows, cols), dtype=np.uint8)
        self.color = np.zeros((rows, cols), dtype=np.int16)

    @property
    def dots(self) -> tuple[int, int]:
        """(width, height) in dots."""
        return 2 * self.cols, 4 * self.rows

    def overlay(self, top: Canvas) -> None:
        """Draw `top`'s dots over these (its colour wins where it has dots)."""
        mask = top.bits > 0
        self.bits |= top.bits
        self.color[mask] = top.color[mask]

    def copy(self) -> Canvas:
        out = Canvas(self.cols, self.rows)
        out.bits[:] = self.bits
        out.color[:] = self.color
        return out

    def points(self, px: np.ndarray, py: np.ndarray, color: np.ndarray | int) -> None:
        """Set the dots at (px, py) (dot coordinates, y down); off-canvas ones are dropped."""
        w, h = self.dots
        ix = np.floor(px).astype(np.int64)
        iy = np.floor(py).astype(np.int64)
        ok = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        ix, iy = ix[ok], iy[ok]
        col = np.broadcast_to(np.asarray(color, dtype=np.int16), ok.shape)[ok]
        np.bitwise_or.at(self.bits, (iy // 4, ix // 2), _BITS[iy % 4, ix % 2])
        self.color[iy // 4, ix // 2] = col

    def polyline(self, px: np.ndarray, py: np.ndarray, color: np.ndarray | int) -> None:
        """Draw the segments between consecutive points (colour of each segment's end)."""
        if len(px) == 0:
            return
        if len(px) == 1:
            self.points(px, py, color)
            return
        w, h = self.dots
        x0, x1, y0, y1 = px[:-1], px[1:], py[:-1], py[1:]
        col = np.broadcast_to(np.asarray(color, dtype=np.int16), px.shape)[1:]
        # segments entirely off one side of the canvas draw nothing
        off = (
            ((x0 < 0) & (x1 < 0))
            | ((x0 >= w) & (x1 >= w))
            | ((y0 < 0) & (y1 < 0))
            | ((y0 >= h) & (y1 >= h))
        )
        keep = ~off & np.isfinite(x0 + x1 + y0 + y1)
        x0, x1, y0, y1, col = x0[keep], x1[keep], y0[keep], y1[keep], col[keep]
        steps = np.ceil(np.maximum(np.abs(x1 - x0), np.abs(y1 - y0))).astype(np.int64)
        steps = np.clip(steps, 1, 2 * (w + h))  # a zoomed-in segment: at most the screen's dots
        n = steps + 1
        idx = np.repeat(np.arange(len(n)), n)
        first = np.repeat(np.cumsum(n) - n, n)
        f = (np.arange(int(n.sum())) - first) / np.repeat(steps, n)
        self.points(x0[idx] + f * (x1 - x0)[idx], y0[idx] + f * (y1 - y0)[idx], col[idx])

    def strips(self, base: Style) -> list[Strip]:
        """One Strip per row: braille characters styled by colour index."""
        out = []
        chars = np.where(self.bits > 0, self.bits.astype(np.int32) + 0x2800, 0x20)
        for r in range(self.rows):
            row = "".join(map(chr, chars[r]))
            cols = self.color[r]
            cols = np.where(self.bits[r] > 0, cols, 0)
            cuts = np.flatnonzero(np.diff(cols)) + 1
            bounds = np.concatenate(([0], cuts, [self.cols]))
            segs = [
                Segment(row[a:b], base + _STYLES[int(cols[a])])
                for a, b in zip(bounds[:-1], bounds[1:])
            ]
            out.append(Strip(segs, self.cols))
        return out


def feed_level(v: np.ndarray, vmax: float) -> np.ndarray:
    """Colour index of each feed on the key (0 to vmax in len(FEED_COLORS) bands)."""
    n = len(FEED_COLORS)
    band = np.clip((np.asarray(v, dtype=float) / max(vmax, 1e-9) * n).astype(np.int64), 0, n - 1)
    return (band + _FEED0).astype(np.int16)


class Backplot(Widget, can_focus=True):
    """Programmed and executed toolpath, tool marker, current segment; views, zoom and pan.

    The app binds the keys: v next view, z / Z zoom in / out, 0 fit, h j k l pan.
    """

    DEFAULT_CSS = """
    Backplot { border: round $primary; }
    Backplot:focus { border: round $accent; }
    """

    view: reactive[str] = reactive("XY")
    color_by: reactive[str] = reactive("feed")  # executed path: "feed" or "chord" error
    zoom: reactive[float] = reactive(1.0)

    ZOOM_STEP = 1.5
    PAN_STEP = 0.2  # of the visible extent

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:  # noqa: A002
        super().__init__(id=id, classes=classes)
        self.toolpath: Toolpath | None = None
        self.center = np.zeros(2)  # pan offset in view units, from the fitted centre
        self.vmax = 1.0
        self._seg_feed: np.ndarray | None = None  # planned feed per sampled point
        self._planned_mm = 0.0
        self._exec: np.ndarray = np.zeros((0, 3))
        self._exec_v: np.ndarray = np.zeros(0)
        self._exec_e: np.ndarray = np.zeros(0)
        self.tolerance_mm = 1e-3  # top of the chord-error key
        self._tool: np.ndarray | None = None
        self._segment = -1
        self._cache_key: tuple | None = None
        self._cache: Canvas | None = None
        self._exec_layer: Canvas | None = None  # the executed path drawn so far
        self._exec_key: tuple | None = None
        self._exec_drawn = 0  # samples already in the executed layer
        self._frame: list[Strip] = []
        self._fit_cache: tuple | None = None
        self.frames = 0  # canvases composed (tests)

    # -- data ---------------------------------------------------------------------------------
    def set_path(self, toolpath: Toolpath | None, vmax: float) -> None:
        """A new program: its sampled path and the feed at the top of the key."""
        self.toolpath = toolpath
        self.vmax = vmax
        self._seg_feed = None
        self._planned_mm = 0.0
        self.clear_run()
        self.center = np.zeros(2)
        self.zoom = 1.0
        self._cache_key = None
        self._redraw()

    def set_plan(self, grid_s: np.ndarray, grid_v: np.ndarray, planned_mm: float) -> None:
        """Colour the programmed path by the planned feed v(s) (the part planned so far)."""
        tp = self.toolpath
        if tp is None or len(grid_s) < 2:
            return
        self._seg_feed = np.interp(tp.s, grid_s, grid_v)
        self._planned_mm = planned_mm
        self._cache_key = None
        self._redraw()

    def clear_run(self) -> None:
        """Forget the executed path (a new run)."""
        self._exec = np.zeros((0, 3))
        self._exec_v = np.zeros(0)
        self._exec_e = np.zeros(0)
        self._tool = None
        self._segment = -1
        self._redraw()

    def set_run(
        self, xyz: np.ndarray, feed: np.ndarray, segment: int, chord: np.ndarray | None = None
    ) -> None:
        """The executed path so far (commanded positions), its feeds, chord errors and the
        current segment."""
        self._exec = np.asarray(xyz, dtype=float).reshape(-1, 3)
        self._exec_v = np.asarray(feed, dtype=float)
        self._exec_e = np.zeros(len(self._exec)) if chord is None else np.asarray(chord)
        self._tool = self._exec[-1] if len(self._exec) else None
        self._segment = segment
        self._redraw()

    def set_tool(self, xyz: np.ndarray | None) -> None:
        """Move the tool marker only (jog, MDI)."""
        self._tool = None if xyz is None else np.asarray(xyz, dtype=float)
        self._redraw()

    # -- view ---------------------------------------------------------------------------------
    def action_next_view(self) -> None:
        """XY → XZ → YZ → ISO → XY."""
        self.view = VIEWS[(VIEWS.index(self.view) + 1) % len(VIEWS)]
        self.center = np.zeros(2)

    def action_color_by(self) -> None:
        """Colour the executed path by feed or by chord error (0 to the tolerance)."""
        self.color_by = "chord" if self.color_by == "feed" else "feed"

    def watch_color_by(self) -> None:
        self._exec_layer = None
        self._redraw()

    def action_zoom(self, steps: int) -> None:
        """Zoom in (+) or out (−) about the centre of the view."""
        self.zoom = float(min(1e4, max(0.05, self.zoom * self.ZOOM_STEP**steps)))

    def action_fit(self) -> None:
        """The whole path in view."""
        self.zoom = 1.0
        self.center = np.zeros(2)
        self._redraw()

    def action_pan(self, dx: int, dy: int) -> None:
        """Move the view by a fifth of its extent."""
        _, _, extent = self._fit()
        self.center = self.center + np.array([dx, dy]) * self.PAN_STEP * extent / self.zoom
        self._redraw()

    def watch_view(self) -> None:
        self._redraw()

    def watch_zoom(self) -> None:
        self._redraw()

    def on_resize(self) -> None:
        self._redraw()

    # -- drawing ------------------------------------------------------------------------------
    def _fit(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(lower corner, upper corner, extent) of the projected path in the view (without a
        program: a 20 mm square about the tool)."""
        tp = self.toolpath
        key = (id(tp), self.view, None if tp is not None else self._tool_key())
        if self._fit_cache is None or self._fit_cache[0] != key:
            if tp is not None:
                pts = project(tp.xyz, self.view)
            else:
                tool = np.zeros(3) if self._tool is None else self._tool
                pts = project(np.vstack([tool - 10.0, tool + 10.0]), self.view)
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            self._fit_cache = (key, lo, hi, float(max(hi[0] - lo[0], hi[1] - lo[1], 1e-6)))
        return self._fit_cache[1], self._fit_cache[2], self._fit_cache[3]

    def _tool_key(self) -> tuple | None:
        return None if self._tool is None else tuple(np.round(self._tool, 6))

    def transform(self, canvas: Canvas) -> tuple[np.ndarray, float]:
        """(centre in view units, dots per mm) for `canvas`."""
        lo, hi, _ = self._fit()
        w, h = canvas.dots
        span = np.maximum(hi - lo, 1e-6)
        scale = 0.92 * min((w - 1) / span[0], (h - 1) / span[1]) * self.zoom
        return (lo + hi) / 2 + self.center, float(scale)

    def to_dots(self, xyz: np.ndarray, canvas: Canvas) -> tuple[np.ndarray, np.ndarray]:
        """Dot coordinates (x right, y down) of points (n, 3)."""
        c, scale = self.transform(canvas)
        p = project(np.asarray(xyz, dtype=float).reshape(-1, 3), self.view)
        w, h = canvas.dots
        return (p[:, 0] - c[0]) * scale + w / 2, (c[1] - p[:, 1]) * scale + h / 2

    def _program_layer(self, cols: int, rows: int) -> Canvas:
        lo, hi, _ = self._fit()
        key = (cols, rows, self.view, self.zoom, tuple(self.center), id(self._seg_feed))
        key += (*lo, *hi)
        if self._cache is not None and self._cache_key == key:
            return self._cache
        canvas = Canvas(cols, rows)
        tp = self.toolpath
        if tp is not None:
            px, py = self.to_dots(tp.xyz, canvas)
            if self._seg_feed is not None:
                color = feed_level(self._seg_feed, self.vmax)
                color = np.where(tp.s <= self._planned_mm + 1e-9, color, _UNPLANNED)
            else:
                color = np.full(len(px), _UNPLANNED, dtype=np.int16)
            canvas.polyline(px, py, color)
        self._cache, self._cache_key = canvas, key
        return canvas

    def _executed_layer(self, cols: int, rows: int) -> Canvas:
        """The executed path; only the samples new since the last frame are rasterised."""
        lo, hi, _ = self._fit()
        key = (cols, rows, self.view, self.zoom, tuple(self.center), self.vmax, *lo, *hi)
        n = len(self._exec)
        if self._exec_layer is None or self._exec_key != key or n < self._exec_drawn:
            self._exec_layer, self._exec_key, self._exec_drawn = Canvas(cols, rows), key, 0
        layer = self._exec_layer
        if n > self._exec_drawn:
            a = max(0, self._exec_drawn - 1)
            px, py = self.to_dots(self._exec[a:], layer)
            if self.color_by == "chord":
                color = feed_level(self._exec_e[a:], self.tolerance_mm)
            else:
                color = feed_level(self._exec_v[a:], self.vmax)
            layer.polyline(px, py, color)
            self._exec_drawn = n
        return layer

    def compose_canvas(self) -> Canvas:
        """The frame: programmed layer, executed path, current segment, tool marker."""
        cols, rows = max(1, self.content_size.width), max(1, self.content_size.height - 1)
        canvas = self._program_layer(cols, rows).copy()
        tp = self.toolpath
        canvas.overlay(self._executed_layer(cols, rows))
        if tp is not None and 0 <= self._segment < len(tp.seg_start) - 1:
            a = max(0, tp.seg_start[self._segment] - 1)
            b = tp.seg_start[self._segment + 1]
            px, py = self.to_dots(tp.xyz[a:b], canvas)
            canvas.polyline(px, py, _CURRENT)
        if self._tool is not None:
            tx, ty = self.to_dots(self._tool, canvas)
            d = np.arange(-3, 4)
            canvas.points(tx[0] + d, np.full(7, ty[0]), _TOOL)
            canvas.points(np.full(7, tx[0]), ty[0] + d, _TOOL)
        self.frames += 1
        return canvas

    def _redraw(self) -> None:
        if not self.is_mounted:
            return
        self._frame = []
        self.refresh()

    def key_line(self) -> Strip:
        """The bottom row: view, zoom, the feed key and the planned share."""
        base = self.rich_style
        segs = [Segment(f" {self.view} ×{self.zoom:.3g} ", base + Style(bold=True))]
        segs.append(Segment("feed 0 ", base))
        for i in range(len(FEED_COLORS)):
            segs.append(Segment("█", base + _STYLES[_FEED0 + i]))
        segs.append(Segment(f" {self.vmax:.0f} mm/s", base))
        if self.color_by == "chord":
            segs.append(Segment(f"  run: chord 0–{self.tolerance_mm * 1e3:g} µm", base))
        if self.toolpath is not None and self._planned_mm < float(self.toolpath.s[-1]) - 1e-6:
            segs.append(Segment("  ░ unplanned", base + _STYLES[_UNPLANNED]))
        return Strip(segs).crop_extend(0, self.content_size.width, base)

    def render_line(self, y: int) -> Strip:
        """Row `y` of the frame (composed once per refresh)."""
        width = self.content_size.width
        if y == self.content_size.height - 1:
            return self.key_line()
        if not self._frame:
            self._frame = self.compose_canvas().strips(self.rich_style)
        if y < len(self._frame):
            return self._frame[y].crop_extend(0, width, self.rich_style)
        return Strip.blank(width, self.rich_style)

    def get_content_height(self, container: Size, viewport: Size, width: int) -> int:
        return container.height

    def plain(self) -> str:
        """The frame as text (tests)."""
        return "\n".join(s.text for s in self.compose_canvas().strips(Style()))
