"""Closed-form travel times of the room's servo-driven agents (docs/mjx.md, docs/model.md).

Each agent of the MJX room is a point mass on a velocity servo (time
constant ``tau``) commanded at ``min(cap, kp * remaining path)`` with
``kp = KP_TAU / tau``, and it has arrived when it is within ``ARRIVE_TOL_M``
of its stand point. The event backend has no stepped agents; with
``dynamics.kinematics=room`` it takes its travel and red-light times from
this module, so that it times actions as the MJX room does:

* a straight leg of length L takes ``L / v + leg_lag(v)``: the servo starts
  from rest (the agent falls ``tau`` behind the cruise), and the last
  ``v / kp`` metres are a damped linear approach that ends on entering the
  arrival radius;
* the robot leaves a zone of radius R around its start ``zone_leave_s``
  after it sets off, and is inside the zone of its destination for the last
  ``zone_approach_s`` of a leg.

The approach obeys r'' + r'/tau + (kp/tau) r = 0 from r = v/kp at speed v
(the servo has caught up with the cruise by then). In units of v tau and
tau this is rho'' + rho' + KP_TAU rho = 0, rho(0) = 1/KP_TAU, rho'(0) = -1,
solved once on a grid with the matrix exponential (scipy). Valid for legs
much longer than v tau (every leg of the room: >= 2 m against <= 0.4 m).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import linalg, optimize

MODES = ("room", "nominal")  # dynamics.kinematics of the event backend
KP_TAU = 0.5  # kp * tau: damping ratio 1 / (2 sqrt(kp tau)) = 1/sqrt(2) around the first-order servo
ARRIVE_TOL_M = 0.05  # "at the stand point": within 5 cm (a stand mark is 16 cm across)
APPROACH_GRID = 4001  # samples of the dimensionless approach over its first descent to zero


@lru_cache(maxsize=None)
def _approach(kp_tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(s, rho): the dimensionless approach on a grid, up to its first zero (rho decreasing)."""
    a = np.array([[0.0, 1.0], [-kp_tau, -1.0]])
    x0 = np.array([1.0 / kp_tau, -1.0])
    rho = lambda s: (linalg.expm(a * s) @ x0)[0]  # noqa: E731
    s_end = 1.0
    while rho(s_end) > 0.0:  # bracket the first zero (an overdamped approach never reaches 0: cap it)
        s_end *= 2.0
        if s_end > 1e3:
            break
    if rho(s_end) <= 0.0:
        s_end = optimize.brentq(rho, 0.0, s_end)
    s = np.linspace(0.0, s_end, APPROACH_GRID)
    r = linalg.expm(a[None] * s[:, None, None]) @ x0
    return s, np.minimum.accumulate(r[:, 0])  # monotone for np.interp (it is, up to rounding, before its zero)


def _approach_s(rho_end, kp_tau: float) -> np.ndarray:
    """Dimensionless time of the linear approach from rho = 1/KP_TAU down to ``rho_end``."""
    s, r = _approach(kp_tau)
    return np.interp(np.asarray(rho_end, float), r[::-1], s[::-1])


def leg_lag(speed, tau: float, kp_tau: float = KP_TAU, tol: float = ARRIVE_TOL_M) -> np.ndarray:
    """Seconds a straight leg takes beyond length / speed, at cruise ``speed`` (array)."""
    v = np.asarray(speed, float)
    r0 = v * tau / kp_tau  # where the command drops below the cap
    lin = np.where(r0 > tol, tau * _approach_s(tol / (v * tau), kp_tau) - (r0 - tol) / v, 0.0)
    return tau - tol / v + lin


def zone_leave_s(zone: float, speed: float, tau: float) -> float:
    """Seconds from setting off at rest until ``zone`` metres from the start."""
    v, z = float(speed), float(zone)
    f = lambda t: v * (t - tau * (1.0 - np.exp(-t / tau))) - z  # noqa: E731  (saturated servo from rest)
    return float(optimize.brentq(f, 0.0, z / v + 10.0 * tau))


def zone_approach_s(zone: float, speed: float, tau: float, kp_tau: float = KP_TAU,
                    tol: float = ARRIVE_TOL_M) -> float:
    """Seconds an agent is within ``zone`` of its destination before arriving (cruise ``speed``)."""
    v, z = float(speed), float(zone)
    r0 = v * tau / kp_tau
    if z <= tol:
        return 0.0
    if z >= r0:
        return (z - r0) / v + tau * float(_approach_s(tol / (v * tau), kp_tau))
    return tau * float(_approach_s(tol / (v * tau), kp_tau) - _approach_s(z / (v * tau), kp_tau))
