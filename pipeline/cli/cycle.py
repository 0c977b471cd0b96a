"""``cycle``: a work cycle through a task's stations, each leg's optimal motion, and the whole
cycle sampled as one trajectory (:mod:`pipeline.tasks.cycle`)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from pipeline.cli import common
from pipeline.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "cycle",
        help="solve a work cycle through a task's [[stations]] (each leg at rest at its stations)",
        description="Solve every leg of a task's cycle ([[stations]], [[legs]] with T and payload) for the "
        "task's objective, report the cycle's objective (the legs' sum) and time (the legs' and the dwells'), "
        "and with --out write the whole cycle as one trajectory (csv, npz or json, SI units).",
    )
    p.add_argument("task", help="task file (TOML) with [[stations]]")
    p.add_argument("--out", metavar="FILE", help="write the cycle's trajectory (.csv, .npz or .json)")
    p.add_argument("--rate", type=common.finite_float, metavar="HZ", help="samples per second of --out (default 1000)")
    p.add_argument(
        "--collocate",
        type=int,
        metavar="N",
        help="also solve each motion by collocation on N mesh points, started from the Ritz motion, and report both",
    )
    p.add_argument(
        "--simulate",
        action="store_true",
        help="also replay each motion in MuJoCo (the task's [simulation]; contacts on where it has obstacles)",
    )
    p.add_argument("--record", metavar="DIR", help="replay each motion and write its .mcap, .rrd and figures into DIR")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.cli.solve import result_record
    from pipeline.io.export import DEFAULT_RATE, resolve_format, write_samples
    from pipeline.tasks import bindings
    from pipeline.tasks.cycle import prepare_cycle

    out = common.check_out_file("--out", args.out)
    if out is not None and resolve_format(out, None) == "joint-trajectory":
        raise InputError("--out: a cycle is written as csv, npz or json")
    rate = DEFAULT_RATE if args.rate is None else args.rate
    if not rate > 0:
        raise InputError(f"--rate: must be > 0, got {rate}")
    if args.collocate is not None and args.collocate < 2:
        raise InputError(f"--collocate: needs at least 2 mesh points, got {args.collocate}")
    record_dir = common.check_out_dir("--record", args.record)
    cycle = prepare_cycle(Path(args.task))
    results, legs, legs_col, replays = [], [], [], []
    for leg in cycle.legs:
        common.say(f"cycle: {leg.name}, motion {len(results) + 1} of {len(cycle.legs)} (T = {leg.T:g} s)")
        r, _ = bindings.solve_experiment(leg.experiment, log=common.say)
        if r is None:
            raise InputError(f"[[legs]] {leg.index}: no start of its multi-start converged")
        results.append(r)
        if args.collocate is not None:
            legs_col.append(_collocated(leg, r, args.collocate))
        legs.append(
            {"leg": leg.index, "legs": list(leg.spans), "passed": leg.passed(r.T), **result_record(leg.experiment, r)}
        )
        if args.simulate or record_dir is not None:
            replays.append(_replayed(cycle, leg, r, record_dir))
            legs[-1]["simulation"] = replays[-1][0]
    failed = [(leg, r) for leg, r in zip(cycle.legs, results, strict=True) if not r.converged]
    beyond = [(leg, said) for leg, (_, said) in zip(cycle.legs, replays, strict=False) if said]
    total = sum(r.objective_value for r in results)
    cycle_time = sum(r.T for r in results) + cycle.dwell
    record = {
        "task": cycle.task.name,
        "objective": cycle.task.program.objective,
        "objective_value": total if math.isfinite(total) else None,
        "cycle_time": cycle_time,
        "dwell": [s.dwell for s in cycle.stations],
        "converged": not failed,
        "legs": legs,
    }
    if replays:
        record["within_tolerance"] = not beyond
        record["files"] = [f for rec, _ in replays for f in rec.get("files", [])]
    if legs_col:
        for leg_record, col in zip(legs, legs_col, strict=True):
            leg_record["collocation"] = col
        record["collocation_objective_value"] = sum(c["objective_value"] for c in legs_col)
    if out is not None:
        samples, bounds = cycle_samples(cycle, results, rate)
        record["files"] = [str(write_samples(out, samples, None, {"cycle": record["task"], "legs": bounds}))]
        record["leg_times"] = bounds
    if args.json:
        common.print_json(record)
    else:
        motions = (
            f", {len(cycle.legs)} motion{'s' * (len(cycle.legs) > 1)} from rest to rest"
            if len(cycle.legs) < len(cycle.stations) - 1
            else ""
        )
        counts = f"{len(cycle.stations)} stations, {len(cycle.stations) - 1} legs{motions}"
        print(f"cycle     {cycle.task.name} ({args.task}): {counts}")
        for leg, r in zip(cycle.legs, results, strict=True):
            load = f", payload {leg.payload.describe()}" if leg.payload is not None else ""
            print(
                f"  {leg.name}: T {r.T:.5f} s, {r.spec.objective} {r.objective_value:.6f}, {r.status.value}"
                f" ({r.spec.n_terms} terms){load}"
            )
        print(f"objective {record['objective']}: {total:.6f} (the legs' sum)")
        if legs_col:
            worst = max(abs(c["relative_difference"]) for c in legs_col)
            print(
                f"collocation {record['collocation_objective_value']:.6f} on {args.collocate} points "
                f"(largest relative difference of a motion: {worst:.2e})"
            )
        print(f"time      {cycle_time:.5f} s (the legs' {sum(r.T for r in results):.5f} s and dwells)")
        for f in record.get("files", []):
            print(f"wrote     {f}")
    if beyond:
        leg, said = beyond[0]
        print(f"error: {leg.name}: {said}", file=sys.stderr)
    if failed:
        leg, r = failed[0]
        print(f"error: {leg.name} did not converge: {r.status.value}; {r.message}".rstrip("; "), file=sys.stderr)
        return common.EXIT_NOT_CONVERGED
    return common.EXIT_NOT_CONVERGED if beyond else common.EXIT_OK


def _replayed(cycle, leg, r, record_dir) -> tuple[dict, str]:
    """One motion replayed in MuJoCo and judged (and, with ``record_dir``, its recordings and
    figures written there as ``STEM_motionK``): its record, and the verdict's line if it failed."""
    from pipeline.sim import judging
    from pipeline.tasks import bindings

    exp = leg.experiment
    sim = bindings.simulate_experiment(exp, r, progress=common.say)
    verdict = judging.judge(sim, exp.task.simulation.tolerance, "[simulation] tolerance")
    out = {**sim.to_dict(), **verdict.to_dict()}
    if record_dir is not None:
        from pipeline.io.outputs import SAMPLES, write_experiment_files
        from pipeline.trajectory import from_program

        stem = f"{cycle.task.path.stem}_motion{leg.index}"
        plan = from_program("optimal", exp.robot, r, SAMPLES)
        meta = {"task": str(cycle.task.path), "motion": leg.name, "legs": list(leg.spans), "simulation": out}
        written = write_experiment_files(record_dir, stem, exp.robot, [plan, sim.to_trajectory(exp.robot)], meta)
        out["files"] = [str(p) for p in written]
    return out, "" if verdict.within else verdict.message()


def _collocated(leg, r, nodes: int) -> dict:
    """One motion of the cycle by collocation, started from its Ritz motion (one local optimum)."""
    from pipeline.solvers import collocation

    exp = leg.experiment
    col = collocation.collocate(exp.spec, exp.robot, nodes, initial=collocation.guess_from_program(r))
    return {
        "nodes": nodes,
        "objective_value": col.objective_value,
        "T": col.T,
        "status": col.status.value,
        "relative_difference": (r.objective_value - col.objective_value) / abs(col.objective_value),
        "solve_seconds": col.solve_seconds,
    }


def cycle_samples(cycle, results: list, rate: float):
    """The whole cycle at ``rate``: each leg's motion with its own dynamics (its payload), and at
    each station its dwell held at rest (the torques that hold it, the payload of the leg that
    leaves, or arrives at the last); one time axis, each station's time once."""
    import numpy as np

    from pipeline.io.export import Samples, sample_motion, sample_times

    robot = cycle.legs[0].experiment.robot
    parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    bounds: list[dict] = []
    t0 = 0.0

    def held(exp, q: np.ndarray, dwell: float) -> None:
        """A dwell at ``q`` from t0: at rest, the torques that hold it on ``exp``'s model."""
        t = sample_times(dwell, rate)
        z = np.zeros((3, exp.robot.n, t.size))
        z[0] = q[:, None]
        tau = np.asarray(exp.dynamics.torque(z[0], z[1], z[2]), dtype=float)
        parts.append((t0 + t, z[0].T, z[1].T, z[2].T, tau.T))

    for leg, r in zip(cycle.legs, results, strict=True):
        exp = leg.experiment
        start = cycle.stations[leg.index - 1]
        if start.dwell > 0:
            held(exp, exp.spec.boundary.q0, start.dwell)
            t0 += start.dwell
        s = sample_motion(r.states, exp.dynamics, r.T, exp.robot, rate)
        parts.append((t0 + s.time, s.position, s.velocity, s.acceleration, s.effort))
        bounds.append(
            {"leg": leg.index, "legs": list(leg.spans), "t_start": t0, "t_end": t0 + r.T, "passed": leg.passed(r.T, t0)}
        )
        t0 += r.T
    last, exp = cycle.stations[-1], cycle.legs[-1].experiment
    if last.dwell > 0:
        held(exp, exp.spec.boundary.qT, last.dwell)
    # each segment's first sample is the previous one's last time: kept once (the later one)
    keep = [np.ones(p[0].size, dtype=bool) for p in parts]
    for k in range(1, len(parts)):
        keep[k - 1][-1] = not math.isclose(parts[k - 1][0][-1], parts[k][0][0], abs_tol=1e-12)
    cols = [np.concatenate([p[c][m] for p, m in zip(parts, keep, strict=True)]) for c in range(5)]
    samples = Samples(
        time=cols[0],
        position=cols[1],
        velocity=cols[2],
        acceleration=cols[3],
        effort=cols[4],
        joint_names=robot.joint_names,
        joint_kinds=robot.joint_kinds,
        rate_hz=rate,
    )
    return samples, bounds
