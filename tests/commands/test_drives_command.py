"""`cnc-emu drives --response AXIS`: the step and frequency response PNG of one servo axis."""

from __future__ import annotations

import matplotlib.image as mpimg

from cnc_emu.cli import main


def test_response_png_is_written(tmp_path, capsys):
    out = tmp_path / "x.png"
    assert main(["drives", "--response", "x", "--machine", "paper-fan", "--out", str(out)]) == 0
    img = mpimg.imread(out)
    assert img.shape[0] > 500 and img.shape[1] > 800
    assert img[..., :3].std() > 0.05  # not a blank canvas
    assert str(out) in capsys.readouterr().out


def test_response_of_an_unknown_axis_is_a_clear_error(tmp_path, capsys):
    assert main(["drives", "--response", "q", "--out", str(tmp_path / "q.png")]) == 2
    err = capsys.readouterr().err
    assert "axis 'q' is not configured" in err
    assert not (tmp_path / "q.png").exists()


def test_drives_without_link_or_response_is_a_clear_error(capsys):
    assert main(["drives"]) == 2
    assert "--link" in capsys.readouterr().err
