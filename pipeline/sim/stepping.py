"""How a replay steps: its integrator and time step chosen from the model, and its run time.

**The choice** (:func:`choose_integrator`). What limits an explicit integrator on an arm is the
stiffness of its joint-space modes: the damping ``D`` (the joints' ``damping`` plus the servos'
``kv``, ``gear^2 |b2|``) and the stiffness ``K`` (joint springs plus the servos' ``kp``,
``gear^2 |b1|``) over the joint-space inertia ``M`` (armature included). Their shortest time
scales, over a few configurations, are ``tau_d = 1 / max eig(M^-1 D)`` and
``tau_k = 1 / sqrt(max eig(M^-1 K))``. Measured (the xArm7 of example-robot-data, whose URDF
gives its 0.14 g m^2 wrist 2 N m s/rad of damping: ``tau_d`` = 68 us; friction loss off), explicit RK4
diverges from a step of 2.8 ``tau_d`` on, as the stability bound of RK4 on ``y' = -y / tau``
(``h / tau`` < 2.785) says; MuJoCo's ``implicitfast`` integrates the damping and the servos'
``kv`` implicitly, and is stable at any step for them, but not for ``K`` (explicit). A step also
costs accuracy when it is not small against a time scale: the computed-torque error of a
velocity servo (``kv`` = 500 on the thesis's 2R arm, ``tau_d`` = 3 ms) is 1.1e-4 rad under RK4
at 0.5 ms and falls as the square of the step, so a time scale is resolved when it spans
:data:`STEPS_PER_TIME_SCALE` steps. Hence, with ``h0`` = :data:`DEFAULT_DT`:

* RK4 at ``h_rk4 = min(h0, tau_d / 20, tau_k / 20)``, when that is ``h0`` (no damping or servo
  faster than 10 ms): the thesis's arms, every motor-driven MJCF;
* otherwise ``implicitfast`` at ``h_if = min(h0, tau_k / 20)`` (damping stiff for RK4: URDFs
  with joint damping, Menagerie's position servos), or RK4 at ``h_rk4`` if the stiffness makes
  both steps the same (RK4 is then the more accurate).

The choice and the numbers behind it are recorded (:class:`IntegratorChoice`); an integrator or
a step asked for wins, the reason then saying what the model would have needed.

**Run time** (:class:`Clock`): a replay is a Python loop (some 20 to 60 us per step); after
:data:`WARMUP_STEPS` steps the run time is predicted from the measured cost per step, and a
replay predicted beyond its bound stops with one line saying how to shorten it; a replay of more
than :data:`PROGRESS_AFTER` seconds reports its progress every few seconds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from pipeline.errors import InputError
from pipeline.model.robot import Robot
from pipeline.sim.actuators import DEFAULT_DT, ActuatorMap

INTEGRATORS = {
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
STEPS_PER_TIME_SCALE = 20  # a servo's or a spring's time scale is resolved when it spans this many steps
STEPS_PER_PASSIVE_DAMPING = 2  # a joint's own damping needs only this many under RK4 (see the docstring)
RK4_STABILITY = 2.785  # RK4 is stable on y' = -y / tau for h / tau below this (measured 2.8 above)
WARMUP_STEPS = 100  # steps timed before the run time is predicted
DEFAULT_TIME_LIMIT = 600.0  # s: a replay predicted to take longer stops (settable)
PROGRESS_AFTER = 2.0  # s: a replay predicted to take longer than this reports its progress
PROGRESS_EVERY = 2.0  # s between progress lines (at least)


def integrator_name(value: int) -> str:
    return mujoco.mjtIntegrator(int(value)).name.removeprefix("mjINT_").lower()


@dataclass(frozen=True)
class TimeScales:
    """The model's shortest time scales (s; ``inf`` where there is none): ``damping`` of all its
    damping, ``1 / max eig(M^-1 D)``, and of its parts, the joints' own (``passive``) and the
    servos' (``servo``); ``stiffness``, ``1 / sqrt(max eig(M^-1 K))``; and the joints that
    dominate the fastest damped and the stiffest mode."""

    damping: float
    passive: float
    servo: float
    stiffness: float
    damping_joint: str
    stiffness_joint: str


def _fastest(A: np.ndarray, L: np.ndarray) -> tuple[float, np.ndarray]:
    """The largest eigenvalue of ``M^-1 A`` (``M = L L^T``) and its mode, in joint coordinates."""
    Li = np.linalg.inv(L)
    w, V = np.linalg.eigh(Li @ A @ Li.T)  # symmetric: the same eigenvalues as M^-1 A
    return float(w[-1]), Li.T @ V[:, -1]


def time_scales(robot: Robot, acts: ActuatorMap) -> TimeScales:
    """The shortest damping and stiffness time scales of the model over its home configuration
    and four random ones within the joint ranges (the inertia changes with the configuration)."""
    m = robot.model
    d = mujoco.MjData(m)
    servo = np.zeros(m.nv)
    K = np.array([float(m.jnt_stiffness[int(m.dof_jntid[i])]) for i in range(m.nv)])
    np.add.at(servo, acts.dof, np.abs(acts.gear**2 * acts.bias[2]))
    np.add.at(K, acts.dof, np.abs(acts.gear**2 * acts.bias[1]))
    parts = {
        "damping": np.diag(m.dof_damping + servo),
        "passive": np.diag(m.dof_damping),
        "servo": np.diag(servo),
        "stiffness": np.diag(K),
    }
    rng = np.random.default_rng(0)
    lo = np.where(m.jnt_limited, m.jnt_range[:, 0], -np.pi)
    hi = np.where(m.jnt_limited, m.jnt_range[:, 1], np.pi)
    M = np.zeros((m.nv, m.nv))
    rates = dict.fromkeys(parts, (0.0, 0))
    for q in [m.qpos0, *rng.uniform(lo, hi, (4, m.nq))]:
        d.qpos[:] = q
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fullM(m, d, M)
        L = np.linalg.cholesky(M)
        for key, A in parts.items():
            if np.any(A):
                rate, mode = _fastest(A, L)
                if rate > rates[key][0]:
                    rates[key] = (rate, int(np.argmax(np.abs(mode))))

    def scale(key: str) -> float:
        rate = rates[key][0]
        return math.inf if rate <= 0 else 1.0 / (math.sqrt(rate) if key == "stiffness" else rate)

    return TimeScales(
        damping=scale("damping"),
        passive=scale("passive"),
        servo=scale("servo"),
        stiffness=scale("stiffness"),
        damping_joint=robot.joint_names[rates["damping"][1]],
        stiffness_joint=robot.joint_names[rates["stiffness"][1]],
    )


@dataclass(frozen=True)
class IntegratorChoice:
    """The replay's integrator and step (before the step is shortened to end at ``T``) and why."""

    integrator: str
    dt: float
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return {"integrator": self.integrator, "dt": self.dt, "reason": self.reason}


def step_for(integrator: str, s: TimeScales) -> float:
    """The longest step, at most :data:`DEFAULT_DT`, that resolves every time scale the
    integrator treats explicitly: the stiffness, and under RK4 the damping (the joints' own to
    :data:`STEPS_PER_PASSIVE_DAMPING` steps, the servos' to :data:`STEPS_PER_TIME_SCALE`), under
    Euler the servos' damping (it integrates the joints' implicitly); implicit and implicitfast
    integrate all damping implicitly."""
    explicit = [s.stiffness / STEPS_PER_TIME_SCALE]
    if integrator == "rk4":
        explicit += [s.passive / STEPS_PER_PASSIVE_DAMPING, s.servo / STEPS_PER_TIME_SCALE]
    elif integrator == "euler":
        explicit.append(s.servo / STEPS_PER_TIME_SCALE)
    return min(DEFAULT_DT, *explicit)


def _fmt(seconds: float, joint: str) -> str:
    return "none" if math.isinf(seconds) else f"{seconds:.2g} s ({joint})"


def choose_integrator(
    robot: Robot, acts: ActuatorMap, integrator: str | None = None, dt: float | None = None
) -> IntegratorChoice:
    """The replay's integrator and step (see the module docstring); ``integrator`` (a name of
    :data:`INTEGRATORS`, or ``"model"``: the model's own) and ``dt`` win when given. The reason
    is one line: what was chosen from, or what the model would have needed."""
    s = time_scales(robot, acts)
    scales = (
        f"damping time constant {_fmt(s.damping, s.damping_joint)}, "
        f"stiffness time scale {_fmt(s.stiffness, s.stiffness_joint)}"
    )
    h_rk4, h_if = step_for("rk4", s), step_for("implicitfast", s)
    if integrator == "model":
        integrator = integrator_name(robot.model.opt.integrator)
    if integrator is not None:
        h = step_for(integrator, s)
        reason = f"{integrator} asked for; {scales}"
    elif h_rk4 >= h_if:  # nothing RK4 cannot step as well as implicitfast would
        integrator, h = "rk4", h_rk4
        span = "span" if h == DEFAULT_DT else "set the step to"
        reason = f"chosen from the model: {scales}: both {span} {STEPS_PER_TIME_SCALE} steps or more"
    else:
        integrator, h = "implicitfast", h_if
        reason = (
            f"chosen from the model: {scales}: rk4 would need a step of {h_rk4:.2g} s (it is unstable "
            f"beyond {RK4_STABILITY * s.damping:.2g} s); implicitfast integrates damping and servo kv implicitly"
            + (f", and the stiffness sets the step to {STEPS_PER_TIME_SCALE} per time scale" if h < DEFAULT_DT else "")
        )
    if dt is not None:
        if integrator == "rk4" and dt > RK4_STABILITY * s.damping:
            reason += f"; dt = {dt:g} s asked for (rk4 is unstable beyond {RK4_STABILITY * s.damping:.2g} s here)"
        else:
            reason += f"; dt = {dt:g} s asked for (the model's time scales give {h:.2g} s)"
        h = dt
    return IntegratorChoice(integrator, float(h), reason)


class ReplayTooLongError(InputError):
    """The replay's predicted run time exceeds its bound (exit 2, one line on how to shorten it)."""


class Clock:
    """Times a replay's loop: predicts its run time after :data:`WARMUP_STEPS` steps, stops it
    beyond ``limit`` seconds, and reports progress through ``say`` on long replays. Call
    :meth:`tick` with the step number every step (it reads the clock every 64 steps)."""

    def __init__(
        self,
        steps: int,
        T: float,
        choice: IntegratorChoice,
        limit: float | None = DEFAULT_TIME_LIMIT,
        say: Callable[[str], None] | None = None,
    ):
        self.steps, self.T, self.choice, self.limit, self.say = steps, T, choice, limit, say
        self.start = time.perf_counter()
        self.predicted: float | None = None
        self.next_report = self.start + PROGRESS_AFTER
        self.seconds = 0.0

    def tick(self, k: int) -> None:
        if k & 63 and k != WARMUP_STEPS:
            return
        now = time.perf_counter()
        elapsed = now - self.start
        if self.predicted is None and k >= WARMUP_STEPS:
            self.predicted = elapsed / k * self.steps
            if self.limit is not None and self.predicted > self.limit:
                raise ReplayTooLongError(self._too_long(elapsed / k))
        if self.say is not None and now >= self.next_report and k:
            left = elapsed / k * (self.steps - k)
            self.say(
                f"simulate: {100 * k / self.steps:.0f} % ({k / self.steps * self.T:.3g} of {self.T:.3g} s), "
                f"{elapsed:.0f} s so far, about {left:.0f} s left"
            )
            self.next_report = now + max(PROGRESS_EVERY, 0.1 * (elapsed + left))

    def _too_long(self, per_step: float) -> str:
        c = self.choice
        return (
            f"the replay would take about {_duration(self.predicted)} ({self.steps} steps of {c.dt:.3g} s, "
            f"{per_step * 1e3:.2g} ms each; the bound is {_duration(self.limit)}): shorten it with a longer "
            f"--dt, another --integrator (now {c.integrator}), a shorter motion, or raise --time-limit"
        )

    def stop(self) -> float:
        self.seconds = time.perf_counter() - self.start
        return self.seconds


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    if seconds >= 3600:
        return f"{seconds / 3600:.1f} h"
    if seconds >= 120:
        return f"{seconds / 60:.0f} min"
    return f"{seconds:.0f} s"
