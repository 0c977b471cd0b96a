"""README.md cannot rot: its tested Python block runs, its task-file example loads against the
model, and every task-file key and command-line flag the code accepts is documented in it."""

import argparse
import re
from dataclasses import replace

import numpy as np
import pytest
from conftest import ROOT

README = (ROOT / "README.md").read_text(encoding="utf-8")
MARKER = "<!-- readme-test -->"


def _fenced(text: str, lang: str) -> list[tuple[int, str]]:
    """Every ```lang block: (offset of its opening fence, body)."""
    return [(m.start(), m.group(1)) for m in re.finditer(rf"^```{lang}\n(.*?)^```$", text, re.S | re.M)]


def _tested_blocks() -> list[str]:
    """The ```python blocks directly after the marker line."""
    return [body for at, body in _fenced(README, "python") if README[:at].rstrip().endswith(MARKER)]


def _task_example() -> str:
    """The ```toml block of the "Task files" section."""
    section = README[README.index("## Task files") :]
    section = section[: section.index("\n## ", 1)]
    blocks = _fenced(section, "toml")
    assert len(blocks) == 1, "the Task files section has one TOML example"
    return blocks[0][1]


def _section_example(heading: str) -> str:
    """The one ```toml block of the README's section ``heading``."""
    section = README[README.index(f"## {heading}\n") :]
    section = section[: section.index("\n## ", 1)]
    (block,) = _fenced(section, "toml")
    return block[1]


def _cycle_example() -> str:
    return _section_example("Work cycles")


def test_the_cycle_example_is_a_cycle(tmp_path):
    from pipeline.tasks.cycle import read_cycle

    path = tmp_path / "cycle.toml"
    path.write_text(_cycle_example().replace('"../models/arm2r.xml"', f'"{ROOT / "models" / "arm2r.xml"}"'))
    _task, stations, legs = read_cycle(path)
    assert len(stations) == 3 and [leg["T"] for leg in legs] == [0.6, 0.5] and legs[0]["payload"].mass == 1.0


def test_the_marked_python_blocks_run(monkeypatch):
    blocks = _tested_blocks()
    assert blocks, f"no ```python block follows {MARKER} in README.md"
    monkeypatch.chdir(ROOT)  # the README's paths are relative to the repository
    for body in blocks:
        exec(compile(body, "README.md", "exec"), {"__name__": "__readme__"})


def test_the_task_file_example_loads_and_binds_to_its_model(tmp_path):
    from pipeline.layout.study import layout_table
    from pipeline.tasks.experiment import prepare
    from pipeline.tasks.schema import load_task

    text = _task_example()
    model = re.search(r'^model = "([^"]+)"', text, re.M).group(1)
    path = tmp_path / "example.toml"
    path.write_text(text.replace(f'"{model}"', f'"{(ROOT / "tasks" / model).resolve()}"'), encoding="utf-8")
    # the example names a MoveIt joint_limits.yaml beside it
    (tmp_path / "joint_limits.yaml").write_text(
        "joint_limits:\n  joint3:\n    has_velocity_limits: true\n    max_velocity: 2.5\n"
        "    has_jerk_limits: false\n    max_jerk: 0.0\n  joint2:\n    has_velocity_limits: true\n"
        "    max_velocity: 9.0\n  gripper_finger:\n    has_velocity_limits: true\n"
        "    max_velocity: 0.1\n",
        encoding="utf-8",
    )
    task = load_task(path)
    assert task.frozen and task.limits and task.actuators and task.end_effector
    assert task.limits_file == tmp_path / "joint_limits.yaml"
    assert layout_table(path).axes
    # the joints, frozen values, end effector, limits and drives against the model (MuJoCo's
    # dynamics: nothing to compile)
    exp = prepare(replace(task, dynamics="mujoco"))
    assert exp.robot.joint_names == task.joints
    # the file's joint3 (its placeholder max_jerk ignored), the task's own joint2 over the file's
    j2, j3 = (exp.robot.joint_names.index(j) for j in ("joint2", "joint3"))
    assert exp.limits.hi["velocity"][j3] == 2.5 and exp.limits.source["velocity"][j3] == "joint_limits.yaml"
    assert exp.limits.hi["velocity"][j2] == pytest.approx(np.pi / 2) and exp.limits.source["velocity"][j2] == "task"
    assert not exp.limits.limited("jerk")[j3]
    assert exp.robot.end_effector.name == task.end_effector


def test_every_task_file_key_is_in_the_example():
    from pipeline.layout.study import LAYOUT_SCHEMA
    from pipeline.problem.actuators import FIELDS
    from pipeline.tasks.obstacles import CARTESIAN_KEYS, CLEARANCE_KEYS, OBSTACLE_KEYS
    from pipeline.tasks.schema import FREE_TABLES, LIMIT_KINDS, SCHEMA

    text = _task_example() + "\n" + _cycle_example() + "\n" + _section_example("Obstacles")
    lines = text.splitlines()
    tables = {None: []}
    current = None
    for line in lines:
        head = re.match(r"^\[\[?(\w+)\]\]?", line)  # [table] and [[array of tables]]
        if head:
            current = head.group(1)
            tables.setdefault(current, [])
        else:
            tables.setdefault(current, []).append(line)
    keys = {t: {m.group(1) for m in (re.match(r"^(\w+) =", ln) for ln in rows) if m} for t, rows in tables.items()}
    for table, schema in SCHEMA.items():
        assert table in keys, f"[{table}] is not in the README's example"
        missing = set(schema) - keys[table]
        assert not missing, f"[{table}] keys missing from the README's example: {sorted(missing)}"
    for table in FREE_TABLES:
        assert table in keys, f"[{table}] is not in the README's example"
    assert set(LIMIT_KINDS) | {"enforce"} <= keys["limits"]
    assert set(LAYOUT_SCHEMA) <= keys["layout"]
    assert set(OBSTACLE_KEYS) <= keys["obstacles"] and set(CLEARANCE_KEYS) <= keys["clearance"]
    assert {k for kind in CARTESIAN_KEYS.values() for k in kind} <= keys["cartesian"]
    actuators = "\n".join(tables["actuators"])
    missing = [f for f in FIELDS if not re.search(rf"\b{f}\b", actuators)]
    assert not missing, f"[actuators] fields missing from the README: {missing}"


def _commands() -> dict[str, argparse.ArgumentParser]:
    from pipeline.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_command_and_flag_is_documented(name):
    assert f"**`{name}" in README, f"command {name} has no entry in the README's Commands section"
    for action in _commands()[name]._actions:
        if action.help == argparse.SUPPRESS:
            continue
        for flag in action.option_strings:
            if flag in ("-h", "--help"):
                continue
            assert re.search(rf"(?<![\w-]){re.escape(flag)}(?![\w-])", README), f"{name} {flag} is not in README.md"
