"""Motion profiles MP: [0, 1] -> [0, 1], MP(0) = 0, MP(1) = 1, monotone.

An interpolation x(t) = x0 + MP(t / T) (x1 - x0). Each profile returns (MP(s), dMP/ds).
"""

from __future__ import annotations

import math

from ..errors import UnknownNameError


def ramp(s: float) -> tuple[float, float]:
    """Constant velocity (a jump in velocity at both ends)."""
    return s, 1.0


def sine(s: float) -> tuple[float, float]:
    """The seeds' 1/2 (1 - cos(pi s)): zero velocity at both ends."""
    return 0.5 * (1.0 - math.cos(math.pi * s)), 0.5 * math.pi * math.sin(math.pi * s)


def smoothstep(s: float) -> tuple[float, float]:
    """Cubic 3 s^2 - 2 s^3: zero velocity at both ends."""
    return s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s)


def minimum_jerk(s: float) -> tuple[float, float]:
    """Quintic 10 s^3 - 15 s^4 + 6 s^5: zero velocity and acceleration at both ends."""
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s)), 30.0 * s * s * (1.0 - s) ** 2


def trapezoid(s: float, blend: float = 0.25) -> tuple[float, float]:
    """Trapezoidal velocity: constant acceleration over the first and last ``blend`` of the
    time, constant velocity v = 1 / (1 - blend) between."""
    v = 1.0 / (1.0 - blend)
    if s < blend:
        return 0.5 * v * s * s / blend, v * s / blend
    if s > 1.0 - blend:
        r = 1.0 - s
        return 1.0 - 0.5 * v * r * r / blend, v * r / blend
    return v * (s - 0.5 * blend), v


PROFILES = {"ramp": ramp, "sine": sine, "smoothstep": smoothstep,
            "minimum_jerk": minimum_jerk, "trapezoid": trapezoid}


def profile(name: str):
    """A profile by name (see PROFILES)."""
    if name not in PROFILES:
        raise UnknownNameError("motion profile", name, PROFILES)
    return PROFILES[name]


def at(mp, t: float, duration: float) -> tuple[float, float]:
    """(MP(t / T), d/dt MP(t / T)), held at 0 before the start and 1 after the end."""
    if t <= 0.0:
        return 0.0, 0.0
    if t >= duration:
        return 1.0, 0.0
    s, ds = mp(t / duration)
    return s, ds / duration
