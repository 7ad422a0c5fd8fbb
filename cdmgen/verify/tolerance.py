"""What the sampled-data loop tolerates: the slowest servo and the largest extra delay.

Both are measured on the loop verify flies (the ZOH-sampled plant, the discrete controller
with its coefficients rounded to the target type, the config's computation delay), with the
same change on every command at once:

- ``servo_bandwidth_rad_s``: the smallest natural frequency ``wn`` of a second-order servo
  (damping :data:`SERVO_DAMPING` = 0.7) on every command such that the loop is stable for
  every ``wn`` above it (a scan down from 10^4 rad/s in factors of 1.25, then bisection to
  0.1 %: a loop that regains stability between two grid points would be missed, the scan
  says so by its step);
- ``delay_s``: the largest extra transport delay ``tau`` on every command below which the
  loop is stable (a scan up in whole frames, then bisection to 1e-5 s inside the first
  unstable frame). A delay that is not
  a whole number of frames is modelled exactly (the modified z-transform of the ZOH input:
  with ``tau = (n + f) T`` the plant sees ``u[k-n-1]`` over the first ``f T`` of each
  frame and ``u[k-n]`` over the rest), which at ``f = 0`` is the whole-sample shift.

Either search returns ``inf`` or 0 with a reason when the nominal loop is not stable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..codegen.discretize import DiscreteController, closed_loop_matrix, zoh_plant
from ..plant.actuators import Servo, augment

Array = NDArray[np.float64]
SERVO_DAMPING = 0.7


@dataclass(frozen=True)
class Tolerance:
    """The loop's tolerance of servos and delay on every command at once.

    Attributes
    ----------
    servo_bandwidth_rad_s : float
        Slowest tolerated servo (damping 0.7) [rad/s]; 0 when every servo is tolerated.
    delay_s : float
        Largest tolerated extra delay [s]; ``inf`` when unbounded in the searched range.
    sample_time : float
        T [s].
    stable : bool
        The nominal loop is stable (else both figures are meaningless: 0 delay, inf servo).
    """

    servo_bandwidth_rad_s: float
    delay_s: float
    sample_time: float
    stable: bool = True

    @property
    def delay_frames(self) -> float:
        """The delay in frames."""
        return self.delay_s / self.sample_time

    def to_json(self) -> dict[str, Any]:
        """``verify --json``'s ``tolerance`` object."""
        return {"servo_bandwidth_rad_s": _num(self.servo_bandwidth_rad_s),
                "servo_damping": SERVO_DAMPING, "delay_s": _num(self.delay_s),
                "delay_frames": _num(self.delay_frames), "stable": self.stable}

    def text(self) -> str:
        """One line for the verify table."""
        if not self.stable:
            return "tolerance: the nominal sampled-data loop is UNSTABLE (nothing tolerated)"
        return (f"tolerance (every command at once, sampled-data loop): a servo (damping "
                f"{SERVO_DAMPING:g}) down to {self.servo_bandwidth_rad_s:.4g} rad/s, an extra "
                f"delay up to {self.delay_s * 1e3:.4g} ms ({self.delay_frames:.2f} frames)")


def _num(x: float) -> float | str:
    return x if math.isfinite(x) else str(x)


def radius(m: Array) -> float:
    """Spectral radius."""
    return float(np.max(np.abs(np.linalg.eigvals(m)))) if m.size else 0.0


def servo_radius(plant: tuple[Array, Array, Array, Array], u_index: list[int],
                 y_index: list[int], ctl: DiscreteController, nr: int, delay: bool,
                 wn: float, damping: float = SERVO_DAMPING) -> float:
    """Spectral radius of the loop with a servo ``wn`` on every command."""
    a, b, c, d = plant
    aug = augment(a, b, c, d, [(j, Servo(wn, damping)) for j in u_index])
    return radius(closed_loop_matrix(aug, u_index, y_index, ctl, nr, delay))


def delay_matrix(plant: tuple[Array, Array, Array, Array], u_index: list[int],
                 y_index: list[int], ctl: DiscreteController, nr: int, tau: float,
                 zoh: tuple[Array, Array] | None = None) -> Array:
    """State matrix of the loop with ``tau`` [s] of delay on every command (reference 0).

    State ``[xp; xc; h_1 .. h_{n+1}]`` with ``h_i = u[k-i]``; the measurement sees the input
    in force just before the sample, ``y[k] = C xp + D u[k-n-1]``. ``zoh``: the plant's
    ``(Phi, Gamma)`` over T when already computed.
    """
    ap, bp, cp, dp = plant
    t = ctl.sample_time
    n = math.floor(tau / t + 1e-12)
    f = tau / t - n
    if f < 1e-12:
        f = 0.0
    bu = bp[:, u_index]
    phi, gam = zoh_plant(ap, bu, t) if zoh is None else zoh
    if f > 0:
        e_rest, g_b = zoh_plant(ap, bu, (1.0 - f) * t)    # over the last (1 - f) T: u[k-n]
        g_a = e_rest @ zoh_plant(ap, bu, f * t)[1]       # the first f T: u[k-n-1]
    else:
        g_a, g_b = np.zeros_like(gam), gam
    cy, dy = cp[y_index, :], dp[np.ix_(y_index, u_index)]
    a_c, bc_y, cc, dc_y = ctl.a, ctl.b[:, nr:], ctl.c, ctl.d[:, nr:]
    npl, nc, nu = ap.shape[0], a_c.shape[0], len(u_index)
    nh = n + 1
    size = npl + nc + nu * nh
    m = np.zeros((size, size))
    xp, xc = slice(0, npl), slice(npl, npl + nc)

    def h(i: int) -> slice:     # h_i, i = 1 .. n + 1
        s0 = npl + nc + nu * (i - 1)
        return slice(s0, s0 + nu)

    # u[k] = cc xc + dc_y (cy xp + dy h_{n+1})
    u_row = np.zeros((nu, size))
    u_row[:, xp] = dc_y @ cy
    u_row[:, xc] = cc
    u_row[:, h(nh)] += dc_y @ dy
    m[xp, xp] = phi
    m[xp, h(nh)] += g_a
    if n == 0:
        m[xp, :] += g_b @ u_row
    else:
        m[xp, h(n)] += g_b
    m[xc, xp] = bc_y @ cy
    m[xc, xc] = a_c
    m[xc, h(nh)] += bc_y @ dy
    m[h(1), :] = u_row
    for i in range(2, nh + 1):
        m[h(i), h(i - 1)] = np.eye(nu)
    return m


def tolerance(plant: tuple[Array, Array, Array, Array], u_index: list[int],
              y_index: list[int], ctl: DiscreteController, nr: int, delay: bool
              ) -> Tolerance:
    """Measure the servo and delay tolerance of a sampled-data loop.

    Parameters
    ----------
    plant : tuple of ndarray
        Continuous plant ``(A, B, C, D)``.
    u_index, y_index : list of int
        Plant inputs driven by the commands, outputs measured.
    ctl : DiscreteController
        The controller, rounded to the target type.
    nr : int
        Number of references.
    delay : bool
        The config's one-frame computation delay (part of the nominal loop).

    Returns
    -------
    Tolerance
    """
    t = ctl.sample_time
    base = 1.0 if delay else 0.0
    zoh = zoh_plant(plant[0], plant[1][:, u_index], t)

    def stable_delay(tau: float) -> bool:
        m = delay_matrix(plant, u_index, y_index, ctl, nr, base * t + tau, zoh)
        return radius(m) < 1.0

    def stable_servo(wn: float) -> bool:
        return servo_radius(plant, u_index, y_index, ctl, nr, delay, wn) < 1.0

    if not stable_delay(0.0):
        return Tolerance(math.inf, 0.0, t, stable=False)
    # delay: scan up whole frames (to 2 s at most), then bisect within the frame
    lo, hi = 0.0, math.nan
    frames = 1
    while frames * t <= 2.0 + 1e-12:
        if not stable_delay(frames * t):
            hi = frames * t
            break
        lo = frames * t
        frames += 1
    if math.isnan(hi):
        d_tol = math.inf
    else:
        while hi - lo > 1e-5:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if stable_delay(mid) else (lo, mid)
        d_tol = lo
    # servo: scan down from 1e4 rad/s in factors of 1.25 (to 0.01), then bisect in log
    prev = 1e4
    if not stable_servo(prev):
        return Tolerance(math.inf, d_tol, t)
    w_tol = 0.0
    while prev > 0.01:
        w = prev / 1.25
        if not stable_servo(w):
            lo_w, hi_w = float(w), prev
            while hi_w / lo_w > 1.001:
                mid = math.sqrt(lo_w * hi_w)
                lo_w, hi_w = (lo_w, mid) if stable_servo(mid) else (mid, hi_w)
            w_tol = hi_w
            break
        prev = float(w)
    return Tolerance(w_tol, d_tol, t)
