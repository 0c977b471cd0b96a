"""What turns the benchmark's numbers into text: the growth of the solve time with the joints, the
table ``bench`` prints, the layout study's line."""

from __future__ import annotations

import math
from collections.abc import Sequence

from pipeline.bench.limits import LIMITS_FAMILY


def joints_growth(cases: Sequence[dict]) -> list[dict]:
    """Median solve time per number of joints (the first case of each count), relative to the
    fewest joints."""
    by_joints: dict[int, dict] = {}
    for c in cases:
        by_joints.setdefault(c["joints"], c)
    if not by_joints:
        return []
    first = by_joints[min(by_joints)]
    out = []
    for n in sorted(by_joints):
        c = by_joints[n]
        row = {"joints": n, "task": c["task"], "ritz_seconds": c["ritz"]["seconds"]}
        row["ritz_growth"] = c["ritz"]["seconds"] / first["ritz"]["seconds"]
        if "seconds" in c["collocation"] and "seconds" in first["collocation"]:
            row["collocation_seconds"] = c["collocation"]["seconds"]
            row["collocation_growth"] = c["collocation"]["seconds"] / first["collocation"]["seconds"]
        if "fddp" in c and "seconds" in c["fddp"] and "fddp" in first and "seconds" in first["fddp"]:
            row["fddp_seconds"] = c["fddp"]["seconds"]
            row["fddp_growth"] = c["fddp"]["seconds"] / first["fddp"]["seconds"]
        out.append(row)
    return out


def _ms(d: dict | None, key: str = "seconds") -> str:
    return "-" if not d or key not in d else f"{1e3 * d[key]:.2f}"


def _err(x) -> str:
    return "-" if x is None else f"{x:.1e}"


def format_table(result: dict) -> str:
    """The text ``bench`` prints: both comparisons per case, the growth with joints and terms, the
    solves within limits, the machine and the verdict (:func:`pipeline.bench.compare.target_met`)."""
    peers = any("fddp" in c for c in result["cases"])
    head = (
        "task                         n  Ritz terms  error    ms (CPU ms)     | colloc. N  error    ms (CPU ms)      "
        "| speed-up (CPU)"
    )
    if peers:
        head += " | FDDP horizon error    resid.   ms (CPU ms)"
    lines = ["At equal accuracy: Ritz with automatic terms; collocation (and FDDP) as close to the reference:", head]

    def row(name, n, r, col, c, fddp):
        rt, rc = _ms(r), _ms(r, "cpu_seconds")
        ct, cc = _ms(col), _ms(col, "cpu_seconds")
        N = col.get("nodes") or "-"
        up, up_cpu = c.get("speedup", math.nan), c.get("speedup_cpu", math.nan)
        line = (
            f"{name[:28]:<28} {n:2d} {r['terms']:10d}  {_err(r['relative_error'])}  {rt:>7} ({rc:>7}) | "
            f"{N:>9}  {_err(col.get('relative_error'))}  {ct:>7} ({cc:>7}) | {up:6.1f} ({up_cpu:5.1f})"
        )
        if fddp is not None:
            line += (
                f" | {fddp.get('horizon') or '-':>12} {_err(fddp.get('relative_error'))}  "
                f"{_err(fddp.get('terminal_residual'))}  {_ms(fddp):>7} ({_ms(fddp, 'cpu_seconds'):>7})"
            )
        return line

    for c in result["cases"]:
        lines.append(row(c["task"], c["joints"], c["ritz"], c["collocation"], c, c.get("fddp") if peers else None))
    lines.append(
        f"At the target accuracy {result['settings']['accuracy']:g}: fewest terms, smallest mesh, smallest horizon:"
    )
    lines.append(head)
    for c in result["cases"]:
        a = c.get("at_target")
        if a:
            lines.append(row(c["task"], c["joints"], a["ritz"], a["collocation"], a, a.get("fddp") if peers else None))
    if result.get("joints_growth"):
        lines.append("growth of the solve time with joints (median wall time, relative to the fewest joints):")
        for g in result["joints_growth"]:
            line = f"  {g['joints']} joints ({g['task'][:24]}): Ritz x{g['ritz_growth']:.1f}"
            if "collocation_growth" in g:
                line += f", collocation x{g['collocation_growth']:.1f}"
            if "fddp_growth" in g:
                line += f", FDDP x{g['fddp_growth']:.1f}"
            lines.append(line)
    if result.get("scaling"):
        lines.append("solve time against terms per joint (objective 1, fixed T; median wall ms / CPU ms):")
        for r in result["scaling"]:
            lines.append(
                f"  {r['task'][:24]:<24} {r['family']:<9} {r['terms']:4d} terms  {r['variables']:5d} weights  "
                f"{1e3 * r['seconds']:9.2f} / {1e3 * r['cpu_seconds']:9.2f}  ({r['iterations']} iterations)"
            )
    for lc in result.get("limits", []):
        lines.append(
            f"within limits ({lc['task']}, every torque limited to {lc['limit']['fraction_of_peak']:g} of its "
            f"unconstrained peak; Ritz {LIMITS_FAMILY} terms) against collocation with the same limits:"
        )
        for kind, row in lc["problems"].items():
            r, col, up = row["ritz"], row["collocation"], row.get("speedup")
            lines.append(
                f"  {kind:<7} Ritz ({r['terms']} terms) {r['objective']:.8g} "
                f"error {_err(r['relative_error'])} {_ms(r):>9} ms "
                f"({r['status']}, within limits: {r['within_limits']}) | collocation N={col.get('nodes') or '-'} "
                f"error {_err(col.get('relative_error'))} {_ms(col):>9} ms | speed-up "
                + ("-" if up is None else f"{up:.1f}")
                + (f" ({col['reason']})" if col.get("reason") else "")
            )
    if result.get("kinematic"):
        from pipeline.bench.kinematic import kinematic_lines

        lines.extend(kinematic_lines(result["kinematic"]))
    if result.get("fresh_process"):
        from pipeline.bench.fresh import fresh_line

        lines.append(fresh_line(result["fresh_process"]))
    m = result["machine"]
    lines.append(
        f"machine: {m['cpu']}, {m['cores']} cores, load {m['load_average']}, {m['system']}, Python {m['python']}, "
        f"compiled kernels: {result['backend']}; every target met (at the accuracy "
        f"{result['settings']['accuracy']:g}): {result['all_targets_met']}"
    )
    return "\n".join(lines)


def layout_line(rates: dict) -> str:
    """One line of a layout study's rates (:func:`pipeline.bench.layout.layout_rates`)."""
    runs = ", ".join(f"{r['workers']} worker(s) {r['placements_per_second']:.3g}/s" for r in rates["dask"])
    ratio, overhead = rates.get("ratio_2_to_1"), rates.get("dask_overhead")
    return (
        f"layout study ({rates['task']}, {rates['placements']} placements): serial "
        f"{rates['serial']['placements_per_second']:.3g}/s, {runs}; 2 workers / 1 worker: "
        + ("-" if ratio is None else f"{ratio:.2f}")
        + "; Dask's overhead per placement: "
        + ("-" if overhead is None else f"{100 * overhead:.1f} % of the serial time")
    )
