"""``simulate``: solve a task (or take a saved result) and replay it in MuJoCo."""

from __future__ import annotations

import argparse
import sys

from pipeline.cli import common
from pipeline.errors import InputError, NotConvergedError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="solve a task (or take a saved result) and replay it in MuJoCo",
        description="Replay a motion program in MuJoCo under inverse-dynamics torque control, compare the "
        "applied torques with the task's own dynamics of the plan, and judge the replay against a tolerance.",
    )
    common.add_task_flags(p)
    common.add_ritz_flags(p)
    p.add_argument(
        "--controller",
        choices=("feedforward", "computed-torque"),
        help="feedforward: mj_inverse of the plan, open loop (default); computed-torque: "
        "M(q)(qdd + Kd e' + Kp e) + bias",
    )
    p.add_argument(
        "--integrator",
        choices=("rk4", "euler", "implicit", "implicitfast", "model"),
        help="the replay's integrator (default: chosen from the model's damping, servo gains and inertia: "
        "rk4, or implicitfast where damping is too stiff for it; the output says which and why); "
        "model: the model's own",
    )
    p.add_argument(
        "--dt",
        type=common.finite_float,
        metavar="SECONDS",
        help="time step (default: chosen with the integrator, 0.0005 s unless the model's stiffness needs less); "
        "shortened if needed so that whole steps end at T (the output says so)",
    )
    p.add_argument(
        "--tolerance",
        type=common.finite_float,
        metavar="RAD",
        help="the largest tracking and end error (rad, m for slides; the end velocity error 100 times it per "
        "second) of a successful replay (default 1e-3 computed torque, 1e-2 feedforward): beyond it, exit 1",
    )
    p.add_argument(
        "--time-limit",
        type=common.finite_float,
        metavar="SECONDS",
        help="stop a replay predicted (after its first 100 steps) to take longer than this (default 600)",
    )
    p.add_argument("--kp", type=common.finite_float, help="computed-torque position gain, 1/s^2 (default 1e4)")
    p.add_argument("--kd", type=common.finite_float, help="computed-torque velocity gain, 1/s (default 200)")
    p.add_argument("--result", metavar="FILE", help="a saved `solve --json` output instead of a fresh solve")
    p.add_argument("--out", metavar="DIR", help="write the experiment's .mcap, .rrd and figures into DIR")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.sim import actuators, judging, simulate, stepping
    from pipeline.tasks import bindings

    out_dir = common.check_out_dir("--out", args.out)
    if args.result:
        for attr, flag in common.FIXED_BY_A_RESULT:
            if getattr(args, attr, None) not in (None, False):
                raise InputError(
                    f"--result: replays a saved program; {flag} does not apply to it (its program is fixed)"
                )
    exp = common.experiment(args)
    settings = exp.task.simulation
    controller = args.controller or settings.controller or "feedforward"
    dt = args.dt if args.dt is not None else settings.dt  # None: chosen from the model
    kp = args.kp if args.kp is not None else (settings.kp or simulate.DEFAULT_KP)
    kd = args.kd if args.kd is not None else (settings.kd or simulate.DEFAULT_KD)
    tolerance, tolerance_source = _setting(args.tolerance, "--tolerance", settings.tolerance, exp, "tolerance")
    time_limit = args.time_limit if args.time_limit is not None else settings.time_limit
    time_limit = stepping.DEFAULT_TIME_LIMIT if time_limit is None else time_limit
    checks = (("--dt", dt), ("--kp", kp), ("--kd", kd), ("--tolerance", tolerance), ("--time-limit", time_limit))
    for flag, value in checks:
        if value is not None and not value > 0:
            raise InputError(f"{flag}: must be > 0, got {value}")
    actuators.check_simulatable(exp.robot)
    if out_dir is not None:  # a FIFO or a folder where a file goes: refused now, not after the replay
        from pipeline.io.outputs import check_targets

        check_targets(out_dir, exp.task.path.stem, exp.robot)
    if args.result:
        from pipeline.tasks.results import load_result, saved_program

        saved = load_result(args.result, exp.task.model, exp.robot.joint_names)
        program = saved_program(saved, exp)
        plan_info = {
            "source": str(saved.path),
            "T": program.T,
            "weights": program.weights.tolist(),
            "converged": program.converged,
            "status": program.status.value,
        }
    else:
        program, _ = bindings.solve_experiment(exp, args.multistart, log=common.say)
        if program is None:
            raise NotConvergedError("no start of the multi-start converged: nothing to simulate")
        plan_info = {
            "objective": program.objective,
            "objective_value": program.objective_value,
            "T": program.T,
            "weights": program.weights.tolist(),
            "converged": program.converged,
            "status": program.status.value,
        }
    T, converged = program.T, program.converged
    integrator = args.integrator or settings.integrator  # None: chosen from the model
    sim = bindings.simulate_experiment(
        exp, program, controller, dt, kp, kd, integrator, time_limit=time_limit, progress=common.say
    )
    if tolerance_source is None:
        tolerance_source = f"the default for {controller}"
    verdict = judging.judge(sim, tolerance, tolerance_source)
    written = []
    if out_dir is not None:
        from pipeline.io.outputs import SAMPLES, write_experiment_files
        from pipeline.trajectory import from_program

        plan = from_program("optimal", exp.robot, program, SAMPLES)
        metadata = {"task": str(exp.task.path), "plan": plan_info, "simulation": {**sim.to_dict(), **verdict.to_dict()}}
        written = write_experiment_files(
            out_dir, exp.task.path.stem, exp.robot, [plan, sim.to_trajectory(exp.robot)], metadata
        )
    out = {
        "task": exp.task.name,
        "joints": list(exp.robot.joint_names),
        **sim.to_dict(),
        **verdict.to_dict(),
        "time_limit": time_limit,
        "dt_requested": dt,
        "kp": kp,
        "kd": kd,
        "analytic": sim.analytic_name,
        "plan": plan_info,
        "files": [str(p) for p in written],
    }
    if args.json:
        common.print_json(out)
    else:
        _print_text(args, exp, sim, verdict, controller, dt, kp, kd, T, converged)
    if not verdict.within:
        # the result is printed and its files written: the replay itself is what failed
        raise NotConvergedError(verdict.message())
    if not converged:  # the replay is within its tolerance; the plan it replayed is not an optimum
        print(f"error: the plan {common.not_converged(program).removeprefix('the solve ')}", file=sys.stderr)
        return common.EXIT_NOT_CONVERGED
    return common.EXIT_OK


def _setting(flag_value, flag: str, task_value, exp, key: str) -> tuple[float | None, str | None]:
    """A value from the command line, else the task's ``[simulation]`` table, and where it came from."""
    if flag_value is not None:
        return flag_value, flag
    if task_value is not None:
        return task_value, exp.task.where("simulation", key)
    return None, None


def _print_text(args, exp, sim, verdict, controller: str, dt, kp: float, kd: float, T: float, converged: bool) -> None:
    import numpy as np

    unit = ["rad" if k == "hinge" else "m" for k in exp.robot.joint_kinds]
    step = f"dt = {sim.dt:g} s" + (
        "" if dt is None or sim.dt == dt else f" (asked {dt:g} s: shortened so that whole steps end at T)"
    )
    print(f"task       {exp.task.name}  ({exp.task.path})")
    print(
        f"plan       T = {T:.5f} s, weights from {args.result or 'a fresh solve'}"
        + ("" if converged else " (did not converge)")
    )
    over = f" (the model says {sim.model_integrator})" if sim.integrator_overridden else ""
    print(f"controller {controller}, {sim.integrator}{over}, {step} (kp = {kp:g}, kd = {kd:g})")
    print(f"integrator {sim.integrator_choice.reason}")
    for e in sim.saturation:
        print(
            f"saturated  actuator {e.actuator}: beyond its {e.limit} by up to {e.worst_excess:.4g} "
            f"(at t = {e.worst_time:.4g} s; first at {e.first_time:.4g} s, {e.steps} steps)"
        )
    print(f"torques    applied vs {sim.analytic_name} of the plan")
    print("              joint  max |torque diff|  max |q err|   rms |q err|   end q err    end qd err")
    for i, name in enumerate(exp.robot.joint_names):
        print(
            f"  {name:>17}  {sim.max_torque_error[i]:15.3e}  {sim.max_tracking_error[i]:11.3e}  "
            f"{sim.rms_tracking_error[i]:11.3e}  {sim.end_position_error[i]:11.3e}  "
            f"{sim.end_velocity_error[i]:11.3e}  ({unit[i]})"
        )
    fr = sim.friction
    if fr is not None:
        band = f"|qd| < {fr.rest_band:g}, or decelerating within 2/b of rest"
        print(f"friction   the plan's smooth Coulomb torque vs MuJoCo's friction loss (N m or N); rest: {band}")
        print("              joint        f_c   max |diff|     at t   moving: max |diff|     at t   saturates beyond")
        speed = np.max(np.abs(sim.qd_plan), axis=1)
        for i, name in enumerate(exp.robot.joint_names):
            if not fr.coulomb[i]:
                continue
            light = "  (never at the plan's speeds)" if fr.saturation_speed[i] > speed[i] else ""
            print(
                f"  {name:>17}  {fr.coulomb[i]:9.3g}  {fr.max_difference[i]:11.3e}  {fr.at[i]:7.4f}  "
                f"{fr.max_difference_moving[i]:18.3e}  {fr.at_moving[i]:7.4f}   {fr.saturation_speed[i]:.3g}{light}"
            )
        print(
            f"           outside the rest band within {fr.tolerance:g} f_c: {'yes' if fr.within else 'no'} "
            "(where MuJoCo's friction saturates it is f_c; see the README)"
        )
    state = "within" if verdict.within else "BEYOND"
    print(
        f"tolerance  {verdict.tolerance:g} rad or m (end velocity {verdict.velocity_tolerance:g} per s), "
        f"from {verdict.source}: {state}"
    )
