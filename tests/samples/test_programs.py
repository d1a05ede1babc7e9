"""The generated CAM-style programs: seeded, valid G-code, inside the machine's travel."""

import numpy as np

from cnc_emu.config import load_machine
from cnc_emu.gcode import parse_string
from cnc_emu.geometry import Path
from cnc_emu.samples.programs import carving_program


def test_carving_is_seeded_and_cuts_below_the_surface_only():
    assert carving_program(5) == carving_program(5)
    assert carving_program(5) != carving_program(6)
    m = load_machine("hsc")
    path = Path.from_program(parse_string(carving_program(5), "c.ngc", m), m, smoothing="off")
    feed = [s for s in path.segments if s.kind.value == "feed"]
    ends = np.array([s.curve.end for s in feed])
    assert len(feed) > 1000
    assert np.all(np.abs(ends[:, :2]) < 80.0)
    assert np.all((ends[:, 2] <= -0.2 + 1e-9) & (ends[:, 2] >= -1.0 - 1e-9))
    # corner-dense: many feed moves turn sharply (the zig-zag strokes and polygons)
    d = np.array([s.curve.direction for s in feed if s.curve.length > 0.05])
    turns = np.degrees(np.arccos(np.clip(np.sum(d[:-1] * d[1:], axis=1), -1.0, 1.0)))
    assert np.sum(turns > 30.0) > 30
