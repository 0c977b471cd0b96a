"""The reproduction report: the thesis's data, and the quick (reproducible tables) run."""

import json

import pytest

from pipeline import reproduce


def test_thesis_tables_are_complete():
    th = reproduce.thesis_tables()
    for key in (
        "table_I",
        "table_II",
        "table_III",
        "table_IV",
        "table_V",
        "table_VI",
        "table_VII",
        "table_VIII",
        "table_IX",
    ):
        assert th[key]["rows"], key
    # weights have one list per joint
    assert all(len(r["weights"]) == 3 for r in th["table_IX"]["rows"])
    assert th["table_VI"]["rows"][1]["value"] == 1605.0


def test_quick_report_reproduces_tables_vi_and_vii(tmp_path):
    assert reproduce.main(out_dir=tmp_path, quick=True) == 0
    md = (tmp_path / "report.md").read_text()
    data = json.loads((tmp_path / "report.json").read_text())
    assert "Table VI" in md and "Table VII" in md
    effort = [r for r in data["table_VII"]["rows"] if r["objective"] == "effort"]
    assert len(effort) == 4 and all(r["status"] == "reproduced" for r in effort)
    assert data["table_VI"]["best_T"] == pytest.approx(0.69, abs=0.015)
    # no temporary files left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json", "report.md"]


def test_status_rule():
    assert reproduce.status(1605.0 * 1.019, 1605.0) == "reproduced"
    assert reproduce.status(1605.0 * 1.021, 1605.0) == "differs"
    assert reproduce.rel_diff(110.0, 100.0) == pytest.approx(0.10)
