"""Freezing the joints a task does not optimise: each one's displacement baked into its body's
pose (MjSpec), the actuators, equality constraints and tendons on it removed with it, the
per-joint custom numerics kept for the joints that stay, and one note per frozen joint (one for
all of a hand's)."""

from __future__ import annotations

import mujoco
import numpy as np

from pipeline.errors import InputError


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    return out


def _local_quat(spec: mujoco.MjSpec, body: mujoco.MjsBody) -> np.ndarray:
    """A body's orientation in its parent (or frame) as a unit quaternion, whatever form it was given in."""
    if body.alt.type == mujoco.mjtOrientation.mjORIENTATION_QUAT:
        q = np.asarray(body.quat, dtype=float)
    else:
        q = np.asarray(mujoco.MjSpec.resolve_orientation(spec.compiler.degree, spec.compiler.eulerseq, body.alt))
    return q / np.linalg.norm(q)


def freeze(spec: mujoco.MjSpec, model: mujoco.MjModel, frozen: dict[str, float], where: str) -> list[str]:
    """Delete the joints in ``frozen`` (name -> value, SI), baking each one's displacement into its
    body's pose; actuators and equality constraints on them go with them. Returns notes (one per
    frozen joint, or one for all when there are more than :data:`FROZEN_NOTES`: a hand's 40)."""
    notes = []
    held: list[tuple[str, str]] = []  # (the joint as a note names it, where it is held)
    for body in spec.bodies[1:]:
        joints = list(body.joints)
        names = [j.name for j in joints]
        drop = [i for i, name in enumerate(names) if name in frozen]
        if not drop:
            continue
        keep = [i for i in range(len(joints)) if i not in drop]
        if keep and min(keep) < max(drop):
            raise InputError(
                f"{where}: joint {names[max(drop)]!r} of body {body.name!r} follows the optimised joint "
                f"{names[min(keep)]!r} in the same body, so it cannot be frozen; optimise it too"
            )
        q_body = _local_quat(spec, body)
        pos = np.asarray(body.pos, dtype=float).copy()
        for i in drop:  # in the order MuJoCo applies them
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, names[i])
            kind = int(model.jnt_type[jid])
            value = frozen[names[i]]
            if kind in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                d = value - float(model.qpos0[model.jnt_qposadr[jid]])
                axis, anchor = model.jnt_axis[jid].copy(), model.jnt_pos[jid].copy()
                R = np.zeros(9)
                mujoco.mju_quat2Mat(R, q_body)
                if kind == int(mujoco.mjtJoint.mjJNT_HINGE):
                    qj = np.zeros(4)
                    mujoco.mju_axisAngle2Quat(qj, axis, d)
                    Rj = np.zeros(9)
                    mujoco.mju_quat2Mat(Rj, qj)
                    pos = pos + R.reshape(3, 3) @ (anchor - Rj.reshape(3, 3) @ anchor)
                    q_body = _quat_mul(q_body, qj)
                else:
                    pos = pos + R.reshape(3, 3) @ (axis * d)
                shown = f"{np.degrees(value):.6g} deg" if kind == int(mujoco.mjtJoint.mjJNT_HINGE) else f"{value:.6g} m"
                held.append((repr(names[i]), shown))
            else:  # ball and free joints stay at their reference (the body's own pose)
                kind_name = mujoco.mjtJoint(kind).name.removeprefix("mjJNT_").lower()
                held.append((f"{names[i]!r} ({kind_name})", "its reference"))
        body.pos = pos
        body.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
        body.quat = q_body
        for i in drop:
            spec.delete(joints[i])
    for act in list(spec.actuators):
        if act.trntype in (mujoco.mjtTrn.mjTRN_JOINT, mujoco.mjtTrn.mjTRN_JOINTINPARENT) and act.target in frozen:
            spec.delete(act)
    for eq in list(spec.equalities):
        if eq.type == mujoco.mjtEq.mjEQ_JOINT and (eq.name1 in frozen or eq.name2 in frozen):
            spec.delete(eq)
    notes += _frozen_notes(held)
    notes += _drop_tendons_of(spec, model, frozen, where)
    # per-joint numerics (drive_*, joint_*_limit) keep the values of the joints that stay, in order
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    kept = [j for j, name in enumerate(names) if name not in frozen]
    for num in spec.numerics:
        data = list(num.data)
        if num.name.startswith(PER_JOINT_NUMERICS) and len(data) == model.njnt:
            num.data = [data[j] for j in kept]
            num.size = len(kept)
    return notes


FROZEN_NOTES = 4  # frozen joints named one note each; more share one note


def _frozen_notes(held: list[tuple[str, str]]) -> list[str]:
    """``joint 'a' frozen at 0 deg`` per joint, or, for many, one note naming the first few."""
    if len(held) <= FROZEN_NOTES:
        return [f"joint {name} frozen at {at}" for name, at in held]
    values = {at for _, at in held}
    shown = ", ".join(name for name, _ in held[:FROZEN_NOTES])
    where = f"every one at {values.pop()}" if len(values) == 1 else "each at its value in the task or its reference"
    return [f"{len(held)} joints frozen, {where}: {shown} and {len(held) - FROZEN_NOTES} more"]


PER_JOINT_NUMERICS = ("drive_", "joint_")  # custom numerics with one value per joint


def _drop_tendons_of(spec: mujoco.MjSpec, model: mujoco.MjModel, frozen: dict[str, float], where: str) -> list[str]:
    """Delete the tendons that wrap frozen joints only (a hand's coupling, once the hand is
    frozen), with the actuators and equalities that use them; refuse (one line, naming it) a
    tendon that couples a frozen joint with one that moves: deleting it would change the moving
    joints' dynamics, keeping it would reference a joint that is gone."""
    notes = []
    joint_wrap = int(mujoco.mjtWrap.mjWRAP_JOINT)
    gone = []
    for t, tendon in enumerate(list(spec.tendons)):
        wraps = range(int(model.tendon_adr[t]), int(model.tendon_adr[t]) + int(model.tendon_num[t]))
        joints = [
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(model.wrap_objid[w]))
            for w in wraps
            if int(model.wrap_type[w]) == joint_wrap
        ]
        held = [j for j in joints if j in frozen]
        if not held:
            continue
        moving = [j for j in joints if j not in frozen]
        name = tendon.name or f"tendon {t}"
        if moving or len(joints) < len(wraps):
            raise InputError(
                f"{where}: tendon {name!r} couples the frozen joint {held[0]!r} with "
                f"{('the optimised joint ' + repr(moving[0])) if moving else 'the moving bodies'}: "
                "optimise that joint too, or leave the tendon's joints all out"
            )
        gone.append(name)
        spec.delete(tendon)
    for act in list(spec.actuators):
        if act.trntype == mujoco.mjtTrn.mjTRN_TENDON and act.target in gone:
            notes.append(f"actuator {act.name!r} removed: its tendon {act.target!r} wrapped frozen joints only")
            spec.delete(act)
    for eq in list(spec.equalities):
        if eq.type == mujoco.mjtEq.mjEQ_TENDON and (eq.name1 in gone or eq.name2 in gone):
            spec.delete(eq)
    if gone:
        notes.append(f"tendon(s) {', '.join(map(repr, gone))} removed: they wrapped frozen joints only")
    return notes
