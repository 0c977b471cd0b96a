"""Issue 20's list of arms, each through every command as a user runs them: example-robot-data's
Unitree Z1, UFactory xArm7, TALOS left arm and TIAGo arm as shipped (their URDFs' joint friction
and damping, TIAGo's antenna inertias), the UR10, the Kinova (Jaco 2, j2s6s200), the SO-101 and
the double pendulum; the project's three Menagerie-style MJCF arms (models/fr3.xml, sawyer.xml,
crx5ia.xml: position servos with kp, forcerange, frictionloss, armature, damping); dm_control's
reacher. Each gets a small rest-to-rest task (boundary configurations well inside the joint
ranges, T = 1.5 s, 6 Legendre terms per joint, effort, the default quintic base with zero end
accelerations) and goes through the command line in a worker process (``pipeline.cli.main``: the
exit statuses and the ``error:`` lines are the command's own, without a process start per step):
``solve`` (converged), ``collocate`` on 16 points from the Ritz motion (converged, no worse than
it), ``standard`` (a plan, or one ``error:`` line giving the reason this arm cannot have one),
``simulate`` with the default controller and with computed torque (exit 0: within the stated
tolerance), ``export`` as csv and as a JointTrajectory (read back: the boundary conditions, at
rest with zero acceleration at both ends), and a layout study on 2 placements (every one ``ok``).
The acrobot (one motor for two joints) is refused by ``solve`` in one line, as a process.

Where an arm fails a step the test stays strict; the causes found when it was written are in the
docstrings of the tests that fail (the layout study, TIAGo's hand, the layout of a singular
station) and, for the open-loop replay, in ``_KNOWN`` below.

The arms run in two worker processes (:data:`WORKERS`). Measured on the project's 2-core machine,
shared with other jobs: 5 min 12 s with a cold cache of compiled kernels (a library per arm, 10
of them for 6 or 7 joints: 431 s of CPU, most of it the C compiler's), 2 min 35 s warm (189 s of
CPU; the layout studies and the friction arms' solves are most of it); marked slow.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import subprocess
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS, ROOT

pytestmark = pytest.mark.slow

ERD = "package://example-robot-data/robots"
PROGRAM = '[program]\nT = {T}\nn_terms = 6\nobjective = "effort"\n'
REDUNDANT = "does not determine the joint motion (a redundant arm)"
DEFICIENT = "is not a motion it can make (fewer joints than the pose's dimensions)"
MESH = 16  # collocation points: 30 took 92 s of the file's run time, 16 takes 33 s (IPOPT, exact Hessians)


@dataclass(frozen=True)
class Arm:
    """One arm of the list: its task (without ``[program]``), what the loader should find, and
    what the standard motion should do."""

    id: str
    task: str
    end_effector: str  # how the end effector found starts (EndEffector.describe())
    standard: str | None  # None: a plan; else what the one-line refusal says
    layout: tuple[str, ...] = ("--x", "-0.01", "0.01", "2")  # a 2 x 1 grid along an axis the arm can move
    notes: tuple[str, ...] = ()  # among the load notes
    T: float = 1.5


ARMS = [
    Arm(
        "z1",
        f"""model = "{ERD}/z1_description/urdf/z1.urdf"
joints = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"]   # the gripper frozen
[boundary]
q0 = [-30.0, 60.0, -60.0, 0.0, 0.0, 0.0]
qT = [30.0, 90.0, -90.0, 20.0, 20.0, 30.0]
""",
        "body 'gripperMover' (the most distal body of the chain",
        None,
        notes=("converted to STL",),
    ),
    Arm(
        "xarm7",
        f"""model = "{ERD}/xarm_description/urdf/xarm7.urdf"
[boundary]
q0 = [0.0, 10.0, 0.0, 30.0, 0.0, 20.0, 0.0]
qT = [30.0, 30.0, 20.0, 60.0, 10.0, 40.0, 20.0]
""",
        "body 'link_eef' (found by its name)",
        REDUNDANT,
    ),
    Arm(
        "talos_left_arm",
        # arm_left_2 at most 40 degrees: at 60 its static torque (24 N m) exceeds the URDF's 22.3;
        # arm_left_6 away from 0, where the wrist's joints 5 and 7 align (the pose Jacobian's
        # condition number 15 and 33 here, 49 with the wrist at 10-20 degrees, where a 1 cm
        # layout offset is out of reach)
        f"""model = "{ERD}/talos_data/robots/talos_left_arm.urdf"
joints = ["arm_left_2_joint", "arm_left_3_joint", "arm_left_4_joint", "arm_left_5_joint", "arm_left_6_joint",
          "arm_left_7_joint"]   # the gripper frozen
[boundary]
q0 = [30.0, 30.0, -60.0, 45.0, -45.0, 25.0]
qT = [40.0, 30.0, -40.0, 60.0, -50.0, -20.0]
""",
        "body 'wrist_left_ft_tool_link' (found by its name)",
        None,
    ),
    Arm(
        "tiago_arm",
        # tiago.urdf as shipped: its hand's 40 frozen joints a rigid load on the wrist
        # (test_tiago_s_frozen_hand_... below)
        f"""model = "{ERD}/tiago_description/robots/tiago.urdf"
joints = ["arm_1_joint", "arm_2_joint", "arm_3_joint", "arm_4_joint", "arm_5_joint", "arm_6_joint", "arm_7_joint"]
[boundary]
q0 = [60.0, -30.0, -60.0, 60.0, 20.0, -30.0, 20.0]
qT = [90.0, 0.0, -30.0, 90.0, 40.0, -50.0, 40.0]
""",
        "body 'arm_tool_link' (found by its name)",
        REDUNDANT,
        notes=(
            "inertias of 2 link(s) ('base_antenna_left_link', 'base_antenna_right_link') made those of a rigid body",
        ),
    ),
    Arm(
        "ur10",
        f"""model = "{ERD}/ur_description/urdf/ur10_robot.urdf"
[boundary]
q0 = [-30.0, -120.0, 100.0, -70.0, -90.0, 0.0]
qT = [30.0, -90.0, 60.0, -60.0, -80.0, 30.0]
""",
        "body 'tool0' (found by its name)",
        None,
    ),
    Arm(
        "kinova",
        f"""model = "{ERD}/kinova_description/robots/kinova.urdf"
[boundary]
q0 = [0.0, 150.0, 60.0, 0.0, 120.0, 0.0]
qT = [30.0, 180.0, 90.0, 20.0, 140.0, 30.0]
""",
        "body 'j2s6s200_end_effector' (found by its name)",
        None,
    ),
    Arm(
        "so101",
        f"""model = "{ERD}/so_arm_description/urdf/so101.urdf"
joints = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"]   # the gripper frozen
[boundary]
q0 = [-30.0, -20.0, 30.0, 20.0, 0.0]
qT = [30.0, 20.0, -10.0, -20.0, 30.0]
""",
        "body 'gripper_link' (found by its name)",
        DEFICIENT,  # 5 joints for a 6-dimensional pose
        layout=("--z", "-0.01", "0.01", "2"),  # up and down: a 5-joint arm keeps its tool's orientation
    ),
    Arm(
        "double_pendulum",
        f"""model = "{ERD}/double_pendulum_description/urdf/double_pendulum.urdf"
[boundary]
q0 = [0.0, 60.0]
qT = [60.0, 90.0]
""",
        "body 'link2' at",  # its centre of mass: the link's origin is on joint2's axis
        None,
        layout=("--z", "-0.01", "0.01", "2"),  # it swings in the y-z plane
    ),
    # the project's Menagerie-style arms, with the margins of their task files (tasks/): a servo's
    # set-point leads its joint by kv / kp = 0.1 s of travel, so a motion that rides a range end
    # asks for set-points beyond the ctrlrange (the joint range)
    Arm(
        "fr3",
        f"""model = "{MODELS / "fr3.xml"}"
[boundary]
q0 = [-20.0, -20.0, 10.0, -130.0, -10.0, 110.0, 20.0]
qT = [20.0, 10.0, 20.0, -100.0, 10.0, 120.0, -10.0]
[limits]
position = {{ fr3_joint4 = [-160.0, -17.0], fr3_joint6 = [55.0, 250.0] }}
""",
        "site 'attachment_site' (found by its name)",
        REDUNDANT,
    ),
    Arm(
        "sawyer",
        f"""model = "{MODELS / "sawyer.xml"}"
[boundary]
q0 = [-30.0, -40.0, -10.0, 100.0, -10.0, 30.0, 200.0]
qT = [20.0, -25.0, 10.0, 90.0, 15.0, 25.0, 170.0]
[limits]
position = {{ right_j3 = [-170.0, 170.0] }}
""",
        "site 'attachment_site' (found by its name)",
        REDUNDANT,
    ),
    Arm(
        "crx5ia",
        f"""model = "{MODELS / "crx5ia.xml"}"
[boundary]
q0 = [-30.0, 30.0, 20.0, -10.0, -100.0, 30.0]
qT = [30.0, 10.0, 0.0, 10.0, -80.0, -30.0]
[limits]
position = {{ J3 = [-58.0, 238.0] }}
""",
        "site 'attachment_site' (found by its name)",
        None,
    ),
    Arm(
        "reacher",
        """model = "package://dm_control/suite/reacher.xml"
[boundary]
q0 = [0.0, 60.0]
qT = [90.0, 100.0]
""",
        "body 'finger' (found by its name)",
        None,
        notes=("computed from their geometry",),
    ),
]

# Why a step fails where it does today (the assertion messages say it; the report has the fixes)
_KNOWN = {
    "feedforward": "open loop, nothing pulls a motor-driven arm back: light links held against gravity "
    "amplify the step's error (Kinova: by e^12 per second), and the plan's smooth Coulomb torque is not MuJoCo's "
    "friction loss (Z1, xArm7, TALOS, TIAGo)",
}


# ---------------------------------------------------------------------------------------------
# Running the commands
# ---------------------------------------------------------------------------------------------


@dataclass
class Run:
    """One command: its exit status (None: it raised, ``stderr`` holds the traceback), its
    output, and its run time."""

    argv: list[str]
    code: int | None
    stdout: str
    stderr: str
    seconds: float

    @property
    def json(self) -> dict:
        return json.loads(self.stdout)

    @property
    def errors(self) -> list[str]:
        return [line for line in self.stderr.splitlines() if line.startswith("error:")]

    def describe(self) -> str:
        return (
            f"pipeline {' '.join(self.argv)} -> exit {self.code} in {self.seconds:.1f} s; stderr: {self.stderr[-2000:]}"
        )


def _cli(argv: list[str]) -> Run:
    from pipeline.cli import main

    out, err = io.StringIO(), io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's --help and the like
            code = exc.code if isinstance(exc.code, int) else 2
        except Exception:
            traceback.print_exc(file=err)
            code = None
    return Run(argv, code, out.getvalue(), err.getvalue(), time.perf_counter() - start)


@dataclass
class Session:
    """An arm's task file and the commands run on it, each once, in the order the tests ask."""

    arm: Arm
    folder: Path
    runs: dict[str, Run] = field(default_factory=dict)

    @property
    def task(self) -> Path:
        return self.folder / "task.toml"

    @property
    def result(self) -> Path:
        return self.folder / "result.json"

    def run(self, step: str) -> Run:
        """The step's run (run now, and once, unless a worker ran it: :func:`run_arm`)."""
        if step not in self.runs:
            self.runs[step] = _cli(self._argv(step))
            if step == "solve":
                self.result.write_text(self.runs[step].stdout)
        return self.runs[step]

    def _argv(self, step: str) -> list[str]:
        task, result, out = str(self.task), str(self.result), self.folder
        if step != "solve":
            self.run("solve")
        return {
            "solve": ["solve", task, "--json"],
            "collocate": ["collocate", task, "--mesh", str(MESH), "--start", result, "--json"],
            "standard": ["standard", task, "--json"],
            "simulate": ["simulate", task, "--result", result, "--json"],
            "computed-torque": ["simulate", task, "--result", result, "--controller", "computed-torque", "--json"],
            "csv": ["export", result, "--task", task, "--out", str(out / "motion.csv")],
            "joint-trajectory": [
                "export",
                result,
                "--task",
                task,
                "--format",
                "joint-trajectory",
                "--out",
                str(out / "motion.json"),
            ],
            "layout": ["layout", task, *self.arm.layout, "--workers", "0", "--out", str(out / "layout"), "--json"],
        }[step]

    def boundary(self) -> tuple[np.ndarray, np.ndarray]:
        """q0 and qT in SI units (the task's degrees; every joint of the list is a hinge)."""
        import tomllib

        b = tomllib.loads(self.task.read_text())["boundary"]
        return np.radians(b["q0"]), np.radians(b["qT"])


STEPS = ("solve", "collocate", "standard", "simulate", "computed-torque", "csv", "joint-trajectory", "layout")
# the slowest first (measured: the friction arms' solves and layouts), so that two workers finish together
ORDER = ("talos_left_arm", "tiago_arm", "z1", "kinova", "xarm7", "fr3", "so101", "ur10", "sawyer", "crx5ia")
WORKERS = 2  # CI's cores


def run_arm(arm_id: str, folder: str) -> dict[str, Run]:
    """Every step of one arm, in a worker process (its own compiled kernels, its own imports)."""
    session = Session(next(a for a in ARMS if a.id == arm_id), Path(folder))
    session.task.write_text(session.arm.task + PROGRAM.format(T=session.arm.T))
    for step in STEPS:
        session.run(step)
    return session.runs


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    """Every arm's steps, run by a pool of :data:`WORKERS` processes while the tests wait for
    the arm they check: the file's run time is about half the sum of the arms'."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    rank = {a: i for i, a in enumerate(ORDER)}
    arms = sorted(ARMS, key=lambda a: rank.get(a.id, len(ORDER)))
    folders = {a.id: tmp_path_factory.mktemp(a.id) for a in arms}
    with ProcessPoolExecutor(WORKERS, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {a.id: pool.submit(run_arm, a.id, str(folders[a.id])) for a in arms}
        yield {a.id: (a, folders[a.id], futures[a.id]) for a in arms}


@pytest.fixture(params=ARMS, ids=lambda a: a.id)
def arm(request, sessions) -> Session:
    a, folder, future = sessions[request.param.id]
    return Session(a, folder, future.result())


def _succeeded(run: Run) -> None:
    assert run.code == 0, run.describe()
    assert not run.errors, run.describe()


# ---------------------------------------------------------------------------------------------
# The steps
# ---------------------------------------------------------------------------------------------


def test_solve_converges(arm):
    run = arm.run("solve")
    _succeeded(run)
    out = run.json
    assert out["converged"] is True and out["status"] == "converged"
    assert (out["objective"], out["n_terms"], out["base"], out["T"]) == ("effort", 6, "quintic", arm.arm.T)
    assert math.isfinite(out["objective_value"]) and out["objective_value"] > 0
    assert out["end_effector"].startswith(arm.arm.end_effector), out["end_effector"]
    for note in arm.arm.notes:
        assert any(note in n for n in out["notes"]), (note, out["notes"])
    assert out["limits"]["within_limits"] is True


def test_collocation_converges_no_worse_than_the_ritz_motion_it_starts_from(arm):
    run = arm.run("collocate")
    _succeeded(run)
    out, ritz = run.json, arm.run("solve").json
    assert out["converged"] is True and out["status"] == "converged" and out["nodes"] == MESH
    # the collocation optimum nearest the Ritz motion: the same objective, and no more than the
    # Ritz optimum in its smaller space (1 % for the coarse mesh's own error: measured 0.62 to
    # 1.0014 times the Ritz value on the list)
    assert 0 < out["objective_value"] <= 1.01 * ritz["objective_value"], (
        out["objective_value"],
        ritz["objective_value"],
    )


def test_the_standard_motion_is_planned_or_refused_in_one_line_with_its_reason(arm):
    run = arm.run("standard")
    if arm.arm.standard is None:
        _succeeded(run)
        out = run.json
        assert out["law"] == "modified-trapezoid" and out["T"] == arm.arm.T
        assert math.isfinite(out["objective_value"]) and out["objective_value"] > 0
        return
    assert run.code == 2, run.describe()
    assert run.stdout == "" and run.stderr.count("\n") == 1 and len(run.errors) == 1, run.describe()
    assert arm.arm.standard in run.errors[0], run.errors[0]


def test_the_computed_torque_replay_is_within_its_stated_tolerance(arm):
    run = arm.run("computed-torque")
    assert run.code == 0, run.describe()
    out = run.json
    assert out["controller"] == "computed-torque"
    assert out["within_tolerance"] is True and not out["saturated"], run.describe()
    tolerance = out["tolerance"]
    assert max(out["max_tracking_error"]) <= tolerance and max(out["end_position_error"]) <= tolerance
    assert max(out["end_velocity_error"]) <= out["velocity_tolerance"]
    assert out["integrator_choice"]["reason"]  # the choice and why, in the JSON


def test_the_open_loop_replay_applies_the_models_torques_and_is_judged_by_its_tolerance(arm):
    """The default controller, feedforward, holds the plan's torques open loop: they are the
    model's inverse dynamics, and the replay is judged against its tolerance. Where the arm drifts
    beyond it (the issue's Kinova ended 4.5 rad away and exited 0) the command says so: exit 1,
    one error line naming the joint, the result still printed. Measured drifting: the arms of
    _KNOWN["feedforward"]."""
    run = arm.run("simulate")
    assert run.code in (0, 1), run.describe()
    out = run.json
    assert out["controller"] == "feedforward" and not out["saturated"], run.describe()
    # applied minus the task's dynamics of the plan: round-off (every arm's torques here are below
    # 300 N m, so 1e-4 N m is 3e-7 of them or more)
    assert max(abs(x) for x in out["max_torque_error"]) <= 1e-4, run.describe()
    beyond = max(out["max_tracking_error"]) > out["tolerance"] or max(out["end_position_error"]) > out["tolerance"]
    beyond = beyond or max(out["end_velocity_error"]) > out["velocity_tolerance"]
    assert out["within_tolerance"] is (not beyond)
    if beyond:
        assert run.code == 1 and len(run.errors) == 1 and "beyond its tolerance: joint '" in run.errors[0], (
            run.describe()
        )
    else:
        assert run.code == 0 and not run.errors, run.describe()


def _rows(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        return header, np.array([[float(x) for x in row] for row in reader])


def test_the_csv_export_starts_and_ends_at_rest_at_the_stations(arm):
    run = arm.run("csv")
    _succeeded(run)
    header, rows = _rows(arm.folder / "motion.csv")
    q0, qT = arm.boundary()
    n = len(q0)
    assert header[0] == "time [s]" and len(header) == 1 + 4 * n
    assert rows.shape[0] == round(1000 * arm.arm.T) + 1 and rows[0, 0] == 0 and rows[-1, 0] == arm.arm.T
    np.testing.assert_allclose(rows[0, 1 : 1 + n], q0, atol=1e-12)
    np.testing.assert_allclose(rows[-1, 1 : 1 + n], qT, atol=1e-10)
    # the quintic base: zero velocity and zero acceleration at both ends, on the export itself
    for end in (rows[0], rows[-1]):
        np.testing.assert_array_equal(end[1 + n : 1 + 3 * n], 0.0)


def test_the_joint_trajectory_export_starts_and_ends_at_rest_within_its_tolerance(arm):
    run = arm.run("joint-trajectory")
    _succeeded(run)
    msg = json.loads((arm.folder / "motion.json").read_text())
    points, sampling = msg["points"], msg["meta"]["sampling"]
    q0, qT = arm.boundary()
    assert sampling["kind"] == "waypoints" and sampling["within_tolerance"] is True
    assert len(points) == sampling["count"] >= 3
    last = points[-1]["time_from_start"]
    assert last["sec"] + 1e-9 * last["nanosec"] == pytest.approx(arm.arm.T, abs=1e-9)
    np.testing.assert_allclose(points[0]["positions"], q0, atol=1e-12)
    np.testing.assert_allclose(points[-1]["positions"], qT, atol=1e-10)
    for end in (points[0], points[-1]):
        assert end["velocities"] == [0.0] * len(q0) and end["accelerations"] == [0.0] * len(q0)


def test_a_small_layout_study_reaches_every_placement(arm):
    """Every arm's two placements converge within its limits. Fixed on the way: the FR3's placement
    that converged with joint 4 at a use of 1.00011 (the exchange measured a position's excess
    against |bound|, the usage against the range's half-span; both use the half-span now,
    pipeline/problem/terms/limits.py); SO-101's, every one singular (a five-joint arm got the
    six-row pose task; it holds the position and the nearest orientation now,
    pipeline/layout/stations.py)."""
    import pyarrow.parquet as pq

    run = arm.run("layout")
    _succeeded(run)
    out = run.json
    rows = pq.read_table(arm.folder / "layout" / "layout.parquet").to_pylist()
    seen = [(r["outcome"], r["status"], r["within_limits"], r["binding"], r["max_use"], r["note"]) for r in rows]
    assert out["placements"] == 2 and out["outcomes"]["ok"] == 2 and out["feasible"] == 2, seen
    for r in rows:  # each placement reached, solved, and within the limits (feasible)
        assert r["outcome"] == "ok" and r["status"] == "converged" and r["feasible"], seen
        assert math.isfinite(r["objective_value"])
        if arm.arm.standard is None:  # the standard motion beside it, where the arm has one
            assert math.isfinite(r["standard_value"]) and not r["standard_note"], r["standard_note"]
        else:
            assert arm.arm.standard in r["standard_note"]


# ---------------------------------------------------------------------------------------------
# Refusals, and what keeps an arm out of the list as shipped
# ---------------------------------------------------------------------------------------------


def test_the_acrobot_is_refused_by_solve_in_one_line(tmp_path):
    """dm_control's acrobot: one motor (the elbow's) for two joints. As a process: exit 2, one
    ``error:`` line on stderr naming the model and why, nothing on stdout."""
    task = tmp_path / "acrobot.toml"
    task.write_text(
        'model = "package://dm_control/suite/acrobot.xml"\n[boundary]\nq0 = [0.0, 20.0]\nqT = [90.0, 60.0]\n'
        + PROGRAM.format(T=1.5)
    )
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline", "solve", str(task), "--json"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stdout == "", proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "acrobot.xml" in lines[0] and "1 independent actuator(s) for 2 joints" in lines[0]
    assert "underactuated" in lines[0]


def test_tiago_s_frozen_hand_costs_its_kernels_no_more_than_a_rigid_load():
    """tiago.urdf as shipped, its arm optimised and everything else frozen: the hand's 40 frozen
    bodies are one rigid load on the wrist (model/rnea.py merges static bodies into the moving
    one that carries them). Before, each was its own body in the symbolic RNEA: 4871 instructions
    against 1587 without the hand, 4.4 MB of generated C whose first compile exceeded the
    compiler's 120 s, and a solve in CasADi's virtual machine. Measured now: 1384 and 1382."""
    from pipeline.model.rnea import inverse_dynamics
    from pipeline.model.robot import load_robot
    from pipeline.util.packages import resolve_package

    joints = [f"arm_{i}_joint" for i in range(1, 8)]
    count = {}
    for name in ("tiago.urdf", "tiago_no_hand.urdf"):
        path = resolve_package(f"{ERD}/tiago_description/robots/{name}", None, "test")
        count[name] = inverse_dynamics(load_robot(path, joints=joints)).n_instructions()
    assert count["tiago.urdf"] <= 1.25 * count["tiago_no_hand.urdf"], count


def test_a_layout_of_a_redundant_arm_whose_station_is_singular_is_a_row_not_a_crash(tmp_path):
    """TIAGo's arm with its wrist straight at the first station (arm_5, arm_6 and arm_7 at 0:
    joints 5 and 7 aligned): a layout's placement there is a row of its table (README), never an
    exception: solved (the redundant arm's least-norm steps may pass the aligned wrist; CI's
    machine did), or a stall classified with its note (here: ``singular``)."""
    import pyarrow.parquet as pq

    task = tmp_path / "tiago.toml"
    body = next(a for a in ARMS if a.id == "tiago_arm").task
    body = body.replace(
        "q0 = [60.0, -30.0, -60.0, 60.0, 20.0, -30.0, 20.0]", "q0 = [60.0, -30.0, -60.0, 60.0, 0.0, 0.0, 0.0]"
    )
    task.write_text(body + PROGRAM.format(T=1.5))
    out = tmp_path / "layout"
    run = _cli(
        [
            "layout",
            str(task),
            "--x",
            "0.01",
            "0.01",
            "1",
            "--workers",
            "0",
            "--no-standard",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert run.code == 0, run.describe()
    (row,) = pq.read_table(out / "layout.parquet").to_pylist()
    assert row["outcome"] in ("ok", "singular", "unreachable"), row
    if row["outcome"] == "ok":
        assert row["feasible"] and row["status"] == "converged", row
    else:
        said = "condition number" if row["outcome"] == "singular" else "out of reach"
        assert row["note"].startswith("station q0") and said in row["note"], row  # the stall, classified
