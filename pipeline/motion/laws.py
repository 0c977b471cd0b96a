"""Motion laws: a unit rise in unit time, ``u(s)``, ``u'(s)``, ``u''(s)`` in closed form, vectorised.

``modified-trapezoid`` (Soni, thesis ref. 28) drives the end effector's distance along a straight
line in the standard motion; ``quintic-joint`` (``10 s^3 - 15 s^4 + 6 s^5``) drives every joint
from q0 to qT directly and works for any arm.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.errors import InputError

# Peak acceleration of the modified trapezoid for a unit rise in unit time. With peak A, the
# displacement at mid-stroke is A (pi + 2) / (16 pi) (see modified_trapezoid), and it must be 1/2.
MODIFIED_TRAPEZOID_PEAK = 8.0 * math.pi / (math.pi + 2.0)  # 4.8881...


def modified_trapezoid(s: np.ndarray) -> np.ndarray:
    """The modified trapezoidal law (Soni): ``u, u', u''`` at ``s`` in [0, 1], shape ``(3, N)``.

    Acceleration, with peak ``A`` = :data:`MODIFIED_TRAPEZOID_PEAK` and ``w = 4 pi``: a quarter
    sine ``A sin(w s)`` up to s = 1/8, constant ``A`` to 3/8, a half cosine ``A cos(w (s - 3/8))``
    through zero at 1/2 to ``-A`` at 5/8, then the mirror image (the acceleration is
    antisymmetric about s = 1/2, so ``u(s) = 1 - u(1 - s)``). Integrating twice from rest on the
    first half (continuity of ``u'`` and ``u`` at 1/8 and 3/8):

    * ``0 <= s <= 1/8``: ``u' = A/w (1 - cos w s)``, ``u = A/w (s - sin(w s)/w)``;
    * ``1/8 <= s <= 3/8``: ``u' = A/w + A (s - 1/8)``, ``u = u(1/8) + A/w (s - 1/8) + A/2 (s - 1/8)^2``;
    * ``3/8 <= s <= 1/2``: ``u' = u'(3/8) + A/w sin(w (s - 3/8))``,
      ``u = u(3/8) + u'(3/8) (s - 3/8) + A/w^2 (1 - cos(w (s - 3/8)))``;

    which gives ``u(1/2) = A (1/16 + 1/(8 pi))``; ``u(1) = 2 u(1/2) = 1`` fixes ``A = 8 pi/(pi + 2)``.
    """
    s = np.asarray(s, dtype=float)
    A, w = MODIFIED_TRAPEZOID_PEAK, 4.0 * math.pi
    h = np.minimum(s, 1.0 - s)  # the mirrored first-half argument
    b, c = 0.125, 0.375
    u_b, v_b = A / w * (b - 1.0 / w), A / w
    u_c, v_c = u_b + v_b * (c - b) + 0.5 * A * (c - b) ** 2, v_b + A * (c - b)
    hb, hc = h - b, h - c
    ramp, flat = h <= b, h <= c
    u = np.select(
        [ramp, flat],
        [A / w * (h - np.sin(w * h) / w), u_b + v_b * hb + 0.5 * A * hb**2],
        u_c + v_c * hc + A / w**2 * (1.0 - np.cos(w * hc)),
    )
    v = np.select([ramp, flat], [A / w * (1.0 - np.cos(w * h)), v_b + A * hb], v_c + A / w * np.sin(w * hc))
    a = np.select([ramp, flat], [A * np.sin(w * h), np.full_like(h, A)], A * np.cos(w * hc))
    second = s > 0.5
    return np.stack([np.where(second, 1.0 - u, u), v, np.where(second, -a, a)])


def quintic(s: np.ndarray) -> np.ndarray:
    """``10 s^3 - 15 s^4 + 6 s^5`` and its two derivatives (rest to rest, zero end accelerations)."""
    s = np.asarray(s, dtype=float)
    return np.stack(
        [
            s**3 * (10.0 - 15.0 * s + 6.0 * s**2),
            30.0 * s**2 * (1.0 - s) ** 2,
            60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
        ]
    )


@dataclass(frozen=True)
class MotionLaw:
    """A rise law ``u(s)`` on [0, 1] with ``u(0) = 0``, ``u(1) = 1``, nondecreasing.

    ``space`` is what it drives: ``"line"``, the end effector's distance along the straight line
    (inverse kinematics needed), or ``"joint"``, every joint from q0 to qT. ``breakpoints`` are
    the interior points where the law is not analytic (the modified trapezoid's acceleration is
    continuously differentiable, its next derivative jumps); quadrature panels end there.
    """

    name: str
    description: str
    space: str
    breakpoints: tuple[float, ...]
    profile: Callable[[np.ndarray], np.ndarray]

    def __call__(self, s: np.ndarray) -> np.ndarray:
        """``(u, u', u'')`` at ``s``, shape ``(3, N)``."""
        return self.profile(np.atleast_1d(np.asarray(s, dtype=float)))

    def scaled(self, t: np.ndarray, T: float) -> np.ndarray:
        """``(u, du/dt, d2u/dt2)`` at times ``t`` of a rise in time ``T``, shape ``(3, N)``."""
        u = self(np.clip(np.asarray(t, dtype=float) / T, 0.0, 1.0))
        return u * np.array([1.0, 1.0 / T, 1.0 / T**2])[:, None]

    def time_of(self, fraction: float, T: float) -> float:
        """The first time at which the rise reaches ``fraction`` (for messages)."""
        if fraction <= 0.0:
            return 0.0
        if fraction >= 1.0:
            return T
        from scipy.optimize import brentq  # on use: scipy.optimize costs about 1 s to import

        return T * brentq(lambda s: float(self(s)[0, 0]) - fraction, 0.0, 1.0, xtol=1e-12)

    @property
    def panels(self) -> np.ndarray:
        return np.array([0.0, *self.breakpoints, 1.0])


LAWS: dict[str, MotionLaw] = {
    "modified-trapezoid": MotionLaw(
        "modified-trapezoid",
        "straight end-effector line, modified trapezoidal law (thesis 3.7, Soni)",
        "line",
        (0.125, 0.375, 0.625, 0.875),
        modified_trapezoid,
    ),
    "quintic-joint": MotionLaw(
        "quintic-joint",
        "joint-space quintic q0 + (qT - q0)(10 s^3 - 15 s^4 + 6 s^5), any arm",
        "joint",
        (),
        quintic,
    ),
}
DEFAULT_LAW = "modified-trapezoid"


def get_law(law: str | MotionLaw) -> MotionLaw:
    """A law by name (or the law itself). Raises InputError for an unknown name."""
    if isinstance(law, MotionLaw):
        return law
    if law not in LAWS:
        raise InputError(f"unknown standard-motion law {law!r} (expected one of {', '.join(LAWS)})")
    return LAWS[law]
