"""Motor-and-axis model with the drive's position loop (pure numerics, no CAN).

Physics per axis (mm, s, N, kg): ``m·a = F + F_ext - b·v - F_c·sgn(v)`` (viscous and
Coulomb friction, the latter integrated implicitly so that the axis sticks instead of
chattering through zero speed), with the force F saturated at ``max_force``. The encoder
quantizes the position to ``1/counts_per_mm``.

Control, at ``inner_steps`` per SYNC period: the target of SYNC k is reached at SYNC k+1 by
linear interpolation of the demand (one period of pipeline delay, as in any CSP drive), and
a PID on the quantized position with velocity and acceleration feedforward computed from the
received targets::

    F = Kp·e + Ki·∫e + Kd·(kvff·v_ff - v̂) + kaff·m·a_ff + kvff·(b·v_ff + F_c·sgn(v_ff))

Gains place the three closed-loop poles at ``-ω`` (critically damped, ``ω = kp`` if
``kp > 0`` else ``2π·bandwidth_hz``): ``Kp = 3mω²``, ``Kd = 3mω - b``, ``Ki = mω³``.
The per-period loop is flat scalar Python on purpose: three drives at eight inner steps must
run many times faster than real time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cnc_emu.config import DrivesConfig


@dataclass(frozen=True, slots=True)
class ServoGains:
    """Position-loop gains in mm units."""

    kp: float  # [N/mm]
    ki: float  # [N/(mm·s)]
    kd: float  # [N/(mm/s)]
    omega: float  # [rad/s] closed-loop pole

    @staticmethod
    def from_config(cfg: DrivesConfig) -> ServoGains:
        """Pole-placement gains (triple pole at -ω) for the configured mass and friction."""
        omega = cfg.kp if cfg.kp > 0 else 2.0 * math.pi * cfg.bandwidth_hz
        m = cfg.mass
        b = cfg.viscous_friction
        return ServoGains(
            kp=3.0 * m * omega**2 / 1000.0,
            ki=m * omega**3 / 1000.0,
            kd=max(3.0 * m * omega - b, 0.0) / 1000.0,
            omega=omega,
        )


class AxisServo:
    """One axis: mechanics, encoder and position loop, advanced one SYNC period at a time."""

    def __init__(self, cfg: DrivesConfig, period_s: float) -> None:
        self.cfg = cfg
        self.gains = ServoGains.from_config(cfg)
        self.cpm = float(cfg.counts_per_mm)
        self.x = 0.0  # [mm] true position
        self.v = 0.0  # [mm/s]
        self.v_meas = 0.0  # [mm/s] encoder-rate estimate
        self.integ = 0.0  # [mm·s]
        self.force = 0.0  # [N] last commanded force
        self.external_force = 0.0  # [N] disturbance
        self.brake = False  # holding brake engaged (in FAULT): the axis cannot move
        self.demand = 0.0  # [counts] position demand at the last SYNC
        self.v_ff = 0.0  # [mm/s]
        self.counts = 0  # encoder reading at the last inner step
        self.following_error = 0.0  # [counts] demand - actual at the last inner step
        self.fe_time = 0.0  # [s] time the following error has been above the window
        self.fe_window = 1.0 * self.cpm  # [counts]
        self.fe_timeout = 0.005  # [s]
        self.set_period(period_s)

    def set_period(self, period_s: float) -> None:
        """Interpolation period (0x60C2); recomputes the inner step."""
        self.period = float(period_s)
        self.n_inner = int(self.cfg.inner_steps)
        self.h = self.period / self.n_inner

    def set_position(self, x_mm: float) -> None:
        """Place the axis at rest at `x_mm` (emulator only: power-up position)."""
        self.x = float(x_mm)
        self.v = 0.0
        self.v_meas = 0.0
        self.integ = 0.0
        self.counts = int(math.floor(self.x * self.cpm + 0.5))
        self.demand = float(self.counts)
        self.v_ff = 0.0
        self.following_error = 0.0
        self.fe_time = 0.0

    def hold_here(self) -> None:
        """Freeze the demand at the actual position (enable, fault, quick stop)."""
        self.demand = float(self.counts)
        self.v_ff = 0.0
        self.integ = 0.0
        self.fe_time = 0.0

    def run_period(self, target_counts: float | None, control: bool = True) -> bool:
        """Advance one SYNC period towards `target_counts` (None: hold the demand).

        `control=False` runs the mechanics with the power stage off (F = 0).
        Returns True when the following error stayed above the window for longer than the
        timeout during this period.
        """
        cfg = self.cfg
        n = self.n_inner
        h = self.h
        cpm = self.cpm
        inv_cpm = 1.0 / cpm
        g = self.gains
        kp, ki, kd = g.kp, g.ki, g.kd
        m_mm = cfg.mass / 1000.0  # [N/(mm/s²)]
        b_mm = cfg.viscous_friction / 1000.0  # [N/(mm/s)]
        fc = cfg.coulomb_friction
        fmax = cfg.max_force
        inv_m = 1000.0 / cfg.mass
        fric_dv = fc * inv_m * h  # [mm/s] velocity Coulomb friction removes per step
        floor = math.floor
        kvff = cfg.velocity_feedforward
        kaff = cfg.accel_feedforward
        p0 = self.demand
        if target_counts is None:
            dp = 0.0
        else:
            dp = float(target_counts) - p0
        v_ff = dp * inv_cpm / self.period
        a_ff = (v_ff - self.v_ff) / self.period
        f_ff = kaff * m_mm * a_ff + kvff * b_mm * v_ff
        if v_ff > 0.0:
            f_ff += kvff * fc
        elif v_ff < 0.0:
            f_ff -= kvff * fc
        vd = kvff * v_ff
        x = self.x
        v = self.v
        integ = self.integ
        f_ext = self.external_force
        brake = self.brake
        counts = self.counts
        window = self.fe_window
        fe_time = self.fe_time
        timeout = self.fe_timeout
        tripped = False
        force = 0.0
        err = 0.0
        v_meas = self.v_meas
        for i in range(1, n + 1):
            demand = p0 + dp * (i - 1) / n  # demand at the sampling instant
            err = demand - counts
            if control:
                e_mm = err * inv_cpm
                integ += e_mm * h
                force = kp * e_mm + ki * integ + kd * (vd - v_meas) + f_ff
                if force > fmax:
                    force = fmax
                    integ -= e_mm * h  # anti-windup: stop integrating in saturation
                elif force < -fmax:
                    force = -fmax
                    integ -= e_mm * h
            else:
                force = 0.0
            v_new = v + (force + f_ext - b_mm * v) * inv_m * h
            if brake:
                v_new = 0.0
            # Coulomb friction, implicit: it stops the axis within the step or slows it
            if v_new > fric_dv:
                v_new -= fric_dv
            elif v_new < -fric_dv:
                v_new += fric_dv
            else:
                v_new = 0.0
            x += 0.5 * (v + v_new) * h
            v = v_new
            new_counts = floor(x * cpm + 0.5)
            v_meas = (new_counts - counts) * inv_cpm / h  # encoder rate (backward difference)
            counts = new_counts
            if err > window or err < -window:
                fe_time += h
                if fe_time > timeout:
                    tripped = True
            else:
                fe_time = 0.0
        self.x = x
        self.v = v
        self.v_meas = v_meas
        self.integ = integ
        self.force = force
        self.counts = counts
        self.fe_time = fe_time
        self.following_error = err
        self.demand = p0 + dp
        self.v_ff = v_ff
        return tripped
