"""The controller process's outbox: a slow UI never blocks the control loop, nothing is lost."""

from __future__ import annotations

import multiprocessing as mp
import threading

import numpy as np

from cnc_emu.tui import messages as m
from cnc_emu.tui.session import _Outbox


def _window(k0: int, n: int = 50) -> m.Window:
    t = np.arange(k0, k0 + n, dtype=float)
    return m.Window({"t": t, "xyz": np.column_stack([t, t, t])}, link=k0)


def test_a_ui_that_does_not_read_never_blocks_the_sender_and_loses_nothing() -> None:
    ui, ctl = mp.Pipe(duplex=True)
    out = _Outbox(ctl)

    def loop() -> None:  # the control loop's sends: ~10 MB, far more than a pipe buffers
        for k in range(0, 200_000, 50):
            out.send(_window(k))
            if k == 100_000:
                out.send(m.Paused(float(k)))

    sender = threading.Thread(target=loop, daemon=True)
    sender.start()
    sender.join(60.0)  # a deadlock check, not a timing: with a blocking send it never ends
    assert not sender.is_alive(), "the control loop blocked on a UI that does not read"
    # the UI reads only now
    got_t, order = [], []
    while True:
        msg = ui.recv()
        order.append(type(msg).__name__)
        if isinstance(msg, m.Window):
            got_t.append(msg.arrays["t"])
            assert msg.arrays["xyz"].shape == (len(msg.arrays["t"]), 3)
        if sum(len(t) for t in got_t) == 200_000:
            break
    out.close()
    t = np.concatenate(got_t)
    assert np.array_equal(t, np.arange(200_000, dtype=float))  # all, in order
    assert order.count("Paused") == 1
    # the pause comes after the windows up to its time and before the later ones
    before = sum(len(x) for x, _ in zip(got_t, range(order.index("Paused"))))
    assert before == 100_050, before
