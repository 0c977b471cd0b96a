"""The gallery's work cycle (``tasks/cycle_crx5ia.toml``: three stations on the CRX-5iA, a 2 kg
part carried on the first leg, a fixture in the straight line of that leg) as a user runs it:
``cycle --collocate --record``. Every motion converges, collocation from it agrees within 1e-3,
its replay in MuJoCo with contacts on touches nothing and stays within tolerance, MuJoCo's
distances keep the clearance, the recordings draw the stations, the payload and the fixture, and
the standard motion of the first leg is refused naming the fixture."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import ROOT, TASKS

from pipeline.motion.line import StandardMotionError
from pipeline.tasks import bindings
from pipeline.tasks.cycle import prepare_cycle

pytestmark = pytest.mark.slow  # about 3 minutes: the payload leg's 32 terms per joint on the NumPy engine

GALLERY = TASKS / "cycle_crx5ia.toml"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("gallery_cycle")
    argv = [sys.executable, "-m", "pipeline", "cycle", str(GALLERY), "--collocate", "100", "--record", str(out)]
    proc = subprocess.run([*argv, "--json"], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout)


def test_every_motion_converges_and_collocation_agrees(run):
    _, record = run
    assert record["converged"] and len(record["legs"]) == 2
    for leg in record["legs"]:
        assert leg["status"] == "converged"
        assert leg["collocation"]["status"] == "converged"
        assert abs(leg["collocation"]["relative_difference"]) < 1e-3, leg["collocation"]


def test_the_replays_touch_nothing_and_keep_the_clearance(run):
    _, record = run
    assert record["within_tolerance"]
    for leg in record["legs"]:
        assert leg["simulation"]["contacts"] == {"on": True, "steps": 0, "first": None}
        assert leg["simulation"]["within_tolerance"]
        assert leg["clearance"]["kept"] and leg["clearance"]["least"]["distance"] >= 0.01 - 2e-5


def test_the_recordings_draw_the_stations_the_payload_and_the_fixture(run):
    out, _ = run
    first, second = ((out / f"cycle_crx5ia_motion{k}.rrd").read_bytes() for k in (1, 2))
    for data in (first, second):
        assert b"/base/obstacle\\:fixture" in data and b"stations" in data
    assert b"pipeline_payload" in first and b"pipeline_payload" not in second
    assert (out / "cycle_crx5ia_motion1.mcap").is_file() and (out / "cycle_crx5ia_motion2.mcap").is_file()


def test_the_standard_motion_of_the_payload_leg_is_refused_naming_the_fixture():
    leg = prepare_cycle(GALLERY).legs[0]
    with pytest.raises(StandardMotionError, match="runs into obstacle 'fixture'"):
        bindings.plan_standard(leg.experiment)
