"""Servo model: gains, damping, tracking with feedforward, fault timing, 402 logic."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from cnc_emu.config import DrivesConfig
from cnc_emu.drives.model import AxisServo, ServoGains
from cnc_emu.link.cia402 import DriveState, decode_state, next_state, state_bits


def test_gains_place_a_triple_pole():
    cfg = DrivesConfig()
    g = ServoGains.from_config(cfg)
    m = cfg.mass / 1000.0
    b = cfg.viscous_friction / 1000.0
    poles = np.roots([m, b + g.kd, g.kp, g.ki])  # mm units
    assert np.allclose(poles, -g.omega, rtol=1e-3)
    assert g.omega == pytest.approx(2 * math.pi * cfg.bandwidth_hz)
    assert ServoGains.from_config(DrivesConfig(kp=100.0)).omega == 100.0


def test_small_step_is_well_damped():
    """A 10 µm step without feedforward: the overshoot comes from the PID zeros only."""
    cfg = DrivesConfig(coulomb_friction=0.0, accel_feedforward=0.0, velocity_feedforward=0.0)
    s = AxisServo(cfg, 0.001)
    s.set_position(0.0)
    target = 100  # counts
    resp = []
    for _ in range(200):
        s.run_period(target)
        resp.append(s.x * 1e4)
    resp = np.array(resp)
    overshoot = (resp.max() - target) / target
    assert overshoot < 0.3
    assert np.all(np.diff(resp[60:]) <= 1e-9) or np.ptp(resp[60:]) < 2.0  # no ringing
    assert abs(resp[-1] - target) < 1.0
    # compare with the continuous closed loop (scipy): same overshoot to within 5 points
    g = s.gains
    m, b = cfg.mass / 1000.0, cfg.viscous_friction / 1000.0
    sys_ = signal.lti([g.kd, g.kp, g.ki], [m, b + g.kd, g.kp, g.ki])
    _, y = signal.step(sys_, T=np.arange(0, 0.2, 1e-4))
    assert abs(overshoot - (y.max() - 1.0)) < 0.05


def test_sine_tracking_with_feedforward():
    cfg = DrivesConfig()
    T = 0.001
    s = AxisServo(cfg, T)
    s.set_position(0.0)
    t = np.arange(0, 1.0, T)
    x = 20.0 * (1 - np.cos(2 * np.pi * 2 * t))  # 250 mm/s peak, 3158 mm/s² peak
    err = []
    for k in range(len(t)):
        err.append(s.counts / s.cpm - (x[k - 1] if k else 0.0))
        s.run_period(math.floor(x[k] * s.cpm + 0.5))
    assert np.max(np.abs(err[5:])) < 0.005
    s_noff = AxisServo(DrivesConfig(velocity_feedforward=0, accel_feedforward=0), T)
    s_noff.set_position(0.0)
    err2 = []
    for k in range(len(t)):
        err2.append(s_noff.counts / s_noff.cpm - (x[k - 1] if k else 0.0))
        s_noff.run_period(math.floor(x[k] * s_noff.cpm + 0.5))
    assert np.max(np.abs(err2)) > 20 * np.max(np.abs(err[5:]))  # feedforward matters


def test_following_error_trips_after_timeout():
    cfg = DrivesConfig(following_error_window=0.5, following_error_timeout=0.004)
    s = AxisServo(cfg, 0.001)
    s.set_position(0.0)
    s.fe_window = 0.5 * s.cpm
    s.fe_timeout = 0.004
    s.external_force = 3 * cfg.max_force  # jammed: cannot hold
    trips = [s.run_period(0) for _ in range(200)]
    first = trips.index(True)
    # error must exceed 0.5 mm first, then stay above for 4 ms
    assert 4 <= first <= 60


def test_state_machine_round_trip():
    for state in DriveState:
        assert decode_state(state_bits(state)) is state
    s = DriveState.SWITCH_ON_DISABLED
    for cw, want in (
        (0x06, DriveState.READY_TO_SWITCH_ON),
        (0x07, DriveState.SWITCHED_ON),
        (0x0F, DriveState.OPERATION_ENABLED),
        (0x0B, DriveState.QUICK_STOP_ACTIVE),
        (0x00, DriveState.SWITCH_ON_DISABLED),
    ):
        s = next_state(s, cw, 0)
        assert s is want
    assert next_state(DriveState.FAULT, 0x80, 0x80) is DriveState.FAULT  # no edge
    assert next_state(DriveState.FAULT, 0x80, 0x0F) is DriveState.SWITCH_ON_DISABLED
    assert next_state(DriveState.FAULT, 0x0F, 0x00) is DriveState.FAULT
