"""Part of the report section "Beyond the thesis: within the limits" (:mod:`~pipeline.thesis.report.limits`):
the electrical energy of a gallery arm's drives, from its model's own drive data.

The task (:data:`TASK`, the PUMA 560 with the drive model of ``models/README.md``, "Electrical
drive data") names the objective ``electrical-energy``; its optimum is set beside the effort
optimum of the same task (the same space, T, limits and drives, the objective switched), and
each motion's electrical energy is split into what the drives' model adds up
(:mod:`pipeline.problem.actuators`): per joint ``P = R i^2 + tau_m w``, so

* the copper losses ``R i^2`` (``R / Kt^2`` times the motor torque squared),
* the mechanical work at the motor shafts ``tau_m w``, which is the arm's own joint work
  ``tau qd`` (the change of potential energy plus what the model's joint damping and friction
  absorb) plus the work of the motors' friction (``Tc tanh(w / W) w + B w^2``).

With drives that recover braking energy the two add up to the electrical energy. Every energy
here is integrated on one composite Gauss-Legendre rule (:data:`PANELS` panels of :data:`NODES`
nodes) from :meth:`Drives.power` (with the resistance set to zero for the shaft work), checked
against the same rule on :data:`CHECK` times the panels: the motors' Coulomb friction is smoothed
over 1 rad/s at the motor, a few hundredths of a rad/s at the joint, so the integrand turns
sharply where a joint starts or stops, which one Gauss panel over ``[0, T]`` (what
:func:`result.objective_value` uses for a global family) resolves only to about 1e-5 of the energy
(measured on this task). Every number and the verdict are computed here.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from pipeline.problem import limits as lim
from pipeline.problem.actuators import Drives
from pipeline.solvers import driver, result
from pipeline.tasks.experiment import Experiment, prepare
from pipeline.thesis.experiments import TASKS
from pipeline.thesis.report.base import Context, md_table, num, pct, rel_diff

TASK = TASKS / "task_puma560_electrical.toml"
ROWS = ("effort", "electrical energy")  # the two optima, by their objective
LABELS = {"effort": "effort (objective 1)", "electrical energy": "electrical energy (the task's objective)"}
PANELS, NODES = 64, 24  # the energies' rule: Gauss-Legendre on PANELS equal panels of [0, T]
CHECK = 4  # the rule is checked against CHECK times the panels


def _memo(ctx: Context, key: tuple, make):
    """Kept out of :meth:`Context.solve`'s cache (keys start with "electrical"): the validation
    replays every program in that cache, and these are this part's."""
    key = ("electrical", *key)
    if key not in ctx.cache:
        ctx.cache[key] = make()
    return ctx.cache[key]


def viscous_counted_once(d: Drives, robot) -> Drives:
    """The drives without their motor-side viscous friction ``B`` on the joints whose model damping
    is already ``B G^2`` (the PUMA's, models/README.md): the inverse dynamics carry it there, and
    :meth:`Drives.power` would add it a second time."""
    damping = np.array([float(robot.model.dof_damping[robot.model.jnt_dofadr[j]]) for j in range(robot.n)])
    inside = np.isclose(damping, d.viscous * d.gear**2, rtol=1e-6, atol=0.0) & (d.viscous > 0)
    if not inside.any():
        return d
    return replace(d, viscous=np.where(inside, 0.0, d.viscous))


def energy_split(exp: Experiment, r: result.ProgramResult, panels: int = PANELS, drives: Drives | None = None) -> dict:
    """Per joint (lists, SI units): the electrical energy, copper losses, shaft work, the arm's
    joint work and the motors' friction work of motion ``r`` with ``drives`` (default the task's),
    on ``panels`` x :data:`NODES`."""
    d = exp.spec.drives if drives is None else drives
    x, w = np.polynomial.legendre.leggauss(NODES)
    edges = np.linspace(0.0, r.T, panels + 1)
    lo, hi = edges[:-1, None], edges[1:, None]
    t = (lo + 0.5 * (hi - lo) * (x + 1.0)).ravel()
    wt = (0.5 * (hi - lo) * w).ravel()
    z = r.states(t)
    tau, qd = exp.dynamics.torque(z[0], z[1], z[2]), z[1]
    n = exp.robot.n
    shaft_drives = replace(d, resistance=np.zeros(n), regenerative=np.ones(n, dtype=bool))
    shaft = shaft_drives.power(tau, qd, np) @ wt
    total = d.power(tau, qd, np) @ wt
    copper = replace(d, regenerative=np.ones(n, dtype=bool)).power(tau, qd, np) @ wt - shaft
    joint = (tau * qd) @ wt
    return {
        "energy": total.tolist(),
        "copper": copper.tolist(),
        "shaft_work": shaft.tolist(),
        "joint_work": joint.tolist(),
        "motor_friction": (shaft - joint).tolist(),
    }


def _measure(exp: Experiment, r: result.ProgramResult) -> dict:
    spec = exp.spec

    def value(objective: str) -> float:
        return result.objective_value(spec, exp.dynamics, r.weights, r.T, objective)

    split = energy_split(exp, r)
    finer = float(np.sum(energy_split(exp, r, CHECK * PANELS)["energy"]))
    energy = float(np.sum(split["energy"]))
    use = lim.usage(exp.limits, r.states, exp.dynamics, r.T)
    b = use.binding()
    return {
        "status": r.status.value,
        "T": r.T,
        "electrical_energy": energy,
        "rule_change": abs(finer - energy) / abs(finer),
        "solver_value": r.objective_value if r.spec.objective == "electrical-energy" else None,
        "effort": value("effort"),
        "joint_work": value("energy"),
        "peak_torque": r.peak_torque.tolist(),
        "copper": float(np.sum(split["copper"])),
        "shaft_work": float(np.sum(split["shaft_work"])),
        "motor_friction": float(np.sum(split["motor_friction"])),
        "per_joint": split,
        "within_limits": use.within_limits,
        "binding": None if b is None else {"kind": b[0], "joint": b[1], "use": b[2], "at": b[3]},
        "solve_seconds": r.solve_seconds,
        "iterations": r.iterations,
        "n_terms": r.spec.n_terms,
    }


HEADER = [
    "minimum of",
    "E electrical [J]",
    "copper losses [J]",
    "work at the motor shafts [J]",
    "of it motor friction [J]",
    "effort [N^2 m^2 s]",
    "peak abs(torque) per joint [N m]",
    "most used limit",
    "status",
]


def _row(name: str, m: dict) -> list[str]:
    b = m["binding"]
    return [
        name,
        num(m["electrical_energy"], 2),
        num(m["copper"], 2),
        num(m["shaft_work"], 2),
        num(m["motor_friction"], 2),
        num(m["effort"], 1),
        " / ".join(num(v, 1) for v in m["peak_torque"]),
        "-" if b is None else f"{100 * b['use']:.1f} % ({b['kind']}, {b['joint']})",
        m["status"],
    ]


def _verdict(eff: dict, el: dict, joints, torque_limit: np.ndarray) -> str:
    """The sentence of the table, from its numbers: how much the energy optimum saves, where (copper
    or shaft work, the arm's joint work or the motors' friction, which joint) and what it costs."""
    saved = eff["electrical_energy"] - el["electrical_energy"]
    d_copper = eff["copper"] - el["copper"]
    d_shaft = eff["shaft_work"] - el["shaft_work"]
    d_friction = eff["motor_friction"] - el["motor_friction"]
    d_joint = d_shaft - d_friction
    per = np.asarray(eff["per_joint"]["energy"]) - np.asarray(el["per_joint"]["energy"])
    k = int(np.argmax(per))
    lo, hi = np.asarray(eff["peak_torque"]), np.asarray(el["peak_torque"])
    j = int(np.argmax(hi - lo))
    higher = int(np.sum(hi > lo))
    return (
        f"The electrical-energy optimum needs {num(el['electrical_energy'], 2)} J, {num(saved, 2)} J "
        f"({pct(-saved / eff['electrical_energy'])}) less than the effort optimum's "
        f"{num(eff['electrical_energy'], 2)} J: {num(d_shaft, 2)} J less work at the motor shafts "
        f"({num(d_joint, 2)} J of the arm's joint work, {num(d_friction, 2)} J of the motors' friction) "
        f"and {num(d_copper, 2)} J less copper loss, {num(per[k], 2)} J of it at {joints[k]}. "
        f"The copper losses are {100 * eff['copper'] / eff['electrical_energy']:.1f} % of the effort "
        f"optimum's electrical energy and {100 * el['copper'] / el['electrical_energy']:.1f} % of the energy "
        f"optimum's, the rest is mechanical work at the shafts: the saving is mostly "
        + ("work, not copper" if abs(d_shaft) >= abs(d_copper) else "copper, not work")
        + f". In exchange it costs {pct(rel_diff(el['effort'], eff['effort']))} effort, and its peak torques "
        f"are higher at {higher} of {len(joints)} joints, most at {joints[j]} ({num(lo[j], 1)} -> "
        f"{num(hi[j], 1)} N m, {100 * hi[j] / torque_limit[j]:.1f} % of its {num(torque_limit[j], 1)} N m limit)"
    )


def _drives_text(d: Drives) -> str:
    cells = " / ".join(
        f"{d.joints[j]} G {d.gear[j]:g}, Kt {d.torque_constant[j]:g} N m/A, R {d.resistance[j]:g} ohm, "
        f"Tc {d.coulomb[j]:.3g} N m, B {d.viscous[j]:g}"
        for j in range(len(d.joints))
    )
    regen = "recover braking energy" if d.regenerative.all() else "do not all recover braking energy"
    return f"{cells} (motor side; the drives {regen})"


def electrical_comparison(ctx: Context, path: Path = TASK) -> tuple[str, dict]:
    """The table and the verdict of the task ``path`` (objective ``electrical-energy``) against
    the effort optimum of the same task."""
    t0 = time.perf_counter()
    exp = _memo(ctx, ("prepare", str(path)), lambda: prepare(path))
    if exp.spec.objective != "electrical-energy":
        raise ValueError(f"{path}: the task's objective is {exp.spec.objective!r}, not 'electrical-energy'")
    exp.spec.drives.require(str(path))
    el = _memo(ctx, ("solve", str(path), "electrical-energy"), lambda: driver.solve(exp.spec, exp.dynamics))
    effort_spec = replace(exp.spec, objective="effort")
    eff = _memo(ctx, ("solve", str(path), "effort"), lambda: driver.solve(effort_spec, exp.dynamics))
    m = {ROWS[0]: _measure(exp, eff), ROWS[1]: _measure(exp, el)}
    regen = bool(exp.spec.drives.regenerative.all())
    # the split adds up (recovering drives); the rule is checked on CHECK times the panels, and
    # against the solver's own value of its objective
    adds_up = max(
        abs(r["copper"] + r["shaft_work"] - r["electrical_energy"]) / r["electrical_energy"] for r in m.values()
    )
    rule = max(row["rule_change"] for row in m.values())
    solver = abs(m[ROWS[1]]["solver_value"] - m[ROWS[1]]["electrical_energy"]) / m[ROWS[1]]["electrical_energy"]
    joints = exp.robot.joint_names
    verdict = _verdict(m[ROWS[0]], m[ROWS[1]], joints, np.abs(exp.limits.hi["torque"]))
    per_joint = [
        [
            name,
            *(
                f"{num(m[row]['per_joint']['energy'][j], 2)} ({num(m[row]['per_joint']['copper'][j], 2)} + "
                f"{num(m[row]['per_joint']['shaft_work'][j], 2)})"
                for row in ROWS
            ),
        ]
        for j, name in enumerate(joints)
    ]
    data = {
        "task": path.name,
        "drives": exp.spec.drives.to_dict(),
        "rows": m,
        "saving": m[ROWS[0]]["electrical_energy"] - m[ROWS[1]]["electrical_energy"],
        "split_adds_up": adds_up if regen else None,
        "rule_change": rule,
        "solver_difference": solver,
        "seconds": time.perf_counter() - t0,
    }
    spec = exp.spec
    md = (
        f"#### {exp.task.name}: the electrical-energy optimum against the effort optimum\n\n"
        f"The task `{path.name}` (objective `electrical-energy`) and the same task with the objective "
        f"switched to effort: {spec.n_terms} `{spec.terms}` terms per joint on the `{spec.base}` base, "
        f"T = {spec.T:g} s, the task's limits. Its drives are the model's data (models/README.md, "
        f'"Electrical drive data": published, estimated and assumed values labelled there): '
        f"{_drives_text(spec.drives)}. The motors' viscous friction is in the model's joint damping "
        f"(B G^2) and counted there only. Each motion's electrical energy is split into the copper "
        f"losses R i^2 and the work at the motor shafts tau_m w, which is the arm's joint work plus the "
        f"motors' own friction.\n\n"
        + md_table(HEADER, [_row(LABELS[row], m[row]) for row in ROWS])
        + "\n\nPer joint, the electrical energy [J] (copper losses + shaft work):\n\n"
        + md_table(["joint", "effort optimum", "electrical-energy optimum"], per_joint)
        + f"\n\n{verdict}. The energies are integrated with Gauss-Legendre on {PANELS} panels of {NODES} "
        f"nodes: with {CHECK} times the panels they change by at most {rule:.1e} of their value"
        + (f", copper losses plus shaft work equal the energy within {adds_up:.1e} of it" if regen else "")
        + f", and the optimum's energy differs from the solver's value of its objective by {solver:.1e} of it."
    )
    return md, data
