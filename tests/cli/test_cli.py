"""The command line: JSON output, and bad input refused with one line and exit status 2."""

import ast
import json
import os
import re
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import pytest
from conftest import ROOT, TASKS

from pipeline.cli import main

GOOD = (TASKS / "task_a_prime.toml").read_text()


def _write(tmp_path: Path, text: str, name: str = "task.toml") -> Path:
    p = tmp_path / name
    # keep the model reference valid from the temporary folder
    p.write_text(text.replace('"../models/arm2r.xml"', f'"{ROOT / "models" / "arm2r.xml"}"'))
    return p


def test_solve_json_has_the_documented_fields(capsys):
    assert main(["solve", str(TASKS / "task_a_prime.toml"), "--n-terms", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "objective_value",
        "objective",
        "T",
        "weights",
        "n_terms",
        "terms",
        "base",
        "converged",
        "iterations",
        "solve_seconds",
        "peak_torque",
    ):
        assert key in out
    assert out["n_terms"] == 1 and len(out["weights"]) == 2 and len(out["weights"][0]) == 1
    assert abs(out["objective_value"] - 1605.0) / 1605.0 < 0.02
    assert out["converged"] is True and out["objective"] == "effort"


def test_flags_override_the_task_file(capsys):
    args = [
        "solve",
        str(TASKS / "task_a_prime.toml"),
        "--free-T",
        "--T-start",
        "0.5",
        "1.0",
        "--n-terms",
        "1",
        "--objective",
        "effort",
        "--json",
    ]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["free_T"] is True and len(out["starts"]) == 2
    assert abs(out["T"] - 0.69) < 0.015


CASES = [
    # (what to change in the good task file, words the one-line message must contain)
    (lambda s: s.replace("qT = [70.0, 335.0]\n", ""), ["[boundary] qT", "missing key"]),
    (lambda s: s.replace("q0 = [70.0, 245.0]", "q0 = [70.0, 245.0, 3.0]"), ["[boundary] qT", "expected 3"]),
    (
        lambda s: (
            s.replace("q0 = [70.0, 245.0]", "q0 = [70.0, 245.0, 3.0]")
            .replace("qT = [70.0, 335.0]", "qT = [70.0, 335.0, 1.0]")
            .replace("qd0 = [0.0, 0.0]", "qd0 = [0.0, 0.0, 0.0]")
            .replace("qdT = [0.0, 0.0]", "qdT = [0.0, 0.0, 0.0]")
        ),
        ["[boundary] q0", "expected 2 values", "joint1"],
    ),
    (lambda s: s.replace("T = 0.69", "T = -0.5"), ["[program] T", "must be > 0"]),
    (lambda s: s.replace("T = 0.69", "T = 0"), ["[program] T", "must be > 0"]),
    (lambda s: s.replace("T = 0.69", 'T = "fast"'), ["[program] T", "expected a number"]),
    (lambda s: s.replace("q0 = [70.0, 245.0]", 'q0 = [70.0, "x"]'), ["[boundary] q0", "expected numbers"]),
    (lambda s: s.replace('objective = "effort"', 'objective = "speed"'), ["[program] objective", "speed"]),
    (lambda s: s.replace('terms = "trig"', 'terms = "wavelet"'), ["[program] terms", "wavelet"]),
    (
        lambda s: s.replace('model = "../models/arm2r.xml"', 'model = "nowhere.xml"'),
        ["model", "does not exist"],
    ),
    (lambda s: s.replace("qd0 = [0.0, 0.0]", "qd0 = [10.0, 0.0]"), ["[program] base", "half-cosine", "qd0"]),
    (lambda s: s.replace("n_terms = 2", "n_terms = 1.5"), ["[program] n_terms", "integer"]),
    (lambda s: s.replace("free_T = false", "free_T = false\nfree_t = true"), ["free_t", "unknown key"]),
    (lambda s: s + "\n[[[not toml", ["not valid TOML"]),
    (lambda s: s.replace('dynamics = "analytic"', 'dynamics = "exact"'), ["dynamics", "exact"]),
]


@pytest.mark.parametrize(("edit", "words"), CASES)
def test_bad_task_files_are_refused_with_one_line(tmp_path, capsys, edit, words):
    path = _write(tmp_path, edit(GOOD))
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["solve", str(path), "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert str(path) in lines[0] or "model" in words
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


@pytest.mark.parametrize(
    ("flags", "words"),
    [
        (["--T", "0"], ["--T", "positive"]),
        (["--objective", "fastest"], ["--objective", "fastest"]),
        (["--terms", "chebyshev-wrong"], ["--terms"]),
        (["--n-terms", "-1"], ["--n-terms", ">= 0"]),
        (["--T", "abc"], ["--T", "not a number"]),
        (["--T-start", "0.5"], ["--T-start", "--free-T"]),
        (["--free-T", "--T-start", "-1"], ["--T-start"]),
    ],
)
def test_bad_flags_are_refused_with_one_line(capsys, flags, words):
    assert main(["solve", str(TASKS / "task_a_prime.toml"), *flags]) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert cap.out == "" and len(lines) == 1
    for w in words:
        assert w in lines[0]


def test_a_real_process_prints_no_traceback(tmp_path):
    path = _write(tmp_path, GOOD.replace("T = 0.69", "T = -1"))
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline", "solve", str(path)], capture_output=True, text=True, cwd=ROOT
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1
    assert "[program] T" in proc.stderr


def test_standard_and_simulate_commands(capsys, tmp_path):
    assert main(["standard", str(TASKS / "task_a.toml"), "--sweep", "0.5", "0.55", "0.6", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["best_T"] == 0.55 and len(out["sweep"]) == 3
    for key in ("law", "T", "objective_value", "abs_objective", "peak_torque"):
        assert key in out and key in out["sweep"][0]
    assert main(["solve", str(TASKS / "task_a_prime.toml"), "--n-terms", "1", "--json"]) == 0
    saved = tmp_path / "result.json"
    saved.write_text(capsys.readouterr().out)
    assert main(["simulate", str(TASKS / "task_a_prime.toml"), "--result", str(saved), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    for key in (
        "max_torque_error",
        "max_tracking_error",
        "rms_tracking_error",
        "end_position_error",
        "end_velocity_error",
        "controller",
        "dt",
    ):
        assert key in sim
    assert max(sim["max_torque_error"]) < 1e-6 and sim["controller"] == "feedforward"


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["simulate", str(TASKS / "task_a.toml"), "--dt", "-1"], ["--dt", "> 0"]),
        (
            ["simulate", str(TASKS / "task_a.toml"), "--result", "missing.json"],
            ["missing.json", "does not exist"],
        ),
        (["standard", str(TASKS / "task_a.toml"), "--T", "0"], ["--T", "at least 1e-06 s"]),
        (["standard", str(TASKS / "task_a.toml"), "--law", "cubic"], ["--law", "cubic"]),
        (["standard", str(ROOT / "tests" / "data" / "task_other_elbow.toml")], ["another branch"]),
    ],
)
def test_bad_simulate_and_standard_input(capsys, args, words):
    assert main(args) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert cap.out == "" and len(lines) == 1
    for w in words:
        assert w in lines[0]


def test_simulate_and_standard_write_an_experiments_files(tmp_path, capsys):
    out = tmp_path / "sim"
    args = ["simulate", str(TASKS / "task_a_prime.toml"), "--n-terms", "1", "--out", str(out), "--json"]
    assert main(args) == 0
    files = json.loads(capsys.readouterr().out)["files"]
    names = sorted(Path(f).name for f in files)
    assert "task_a_prime.mcap" in names and "task_a_prime.rrd" in names
    assert sum(n.endswith(".png") for n in names) == 5  # 2 joints x (q, tau) + the path
    assert sorted(p.name for p in out.iterdir()) == names  # nothing else, no temporary file
    assert main(["standard", str(TASKS / "task_a.toml"), "--out", str(tmp_path / "std"), "--json"]) == 0
    std = json.loads(capsys.readouterr().out)
    assert any(f.endswith("task_a_standard.rrd") for f in std["files"])


@pytest.mark.parametrize("command", ["solve", "collocate"])
def test_the_energy_with_free_T_is_refused_not_minimised_into_nonsense(command, capsys):
    # objective 4 falls toward the change of potential energy as T grows: no minimum to find
    assert main([command, str(TASKS / "task_a.toml"), "--objective", "energy", "--free-T"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "objective energy with free T" in err[0] and "--free-T" in err[0]


@pytest.mark.parametrize("command", ["simulate", "export"])
def test_a_multistart_with_no_converged_start_exits_1_in_one_line(command, capsys, monkeypatch):
    from pipeline.tasks import bindings

    monkeypatch.setattr(bindings, "solve_experiment", lambda exp, multistart=False, log=None: (None, []))
    args = [command, str(TASKS / "task_a.toml"), "--free-T", "--multistart"]
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no start of the multi-start converged" in err[0]


def test_collocate_starts_from_a_saved_solve(tmp_path, capsys):
    task = str(TASKS / "task_cd.toml")
    # automatic terms: the task's own two trig terms lie in the basin of another collocation
    # optimum (36334 against 14672: measured), which a start must be free to find
    assert main(["solve", task, "--json", "--n-terms", "auto", "--terms", "legendre", "--base", "cubic"]) == 0
    saved = tmp_path / "ritz.json"
    saved.write_text(capsys.readouterr().out)
    ritz = json.loads(saved.read_text())
    assert main(["collocate", task, "--json"]) == 0
    cold = json.loads(capsys.readouterr().out)
    assert main(["collocate", task, "--json", "--start", str(saved)]) == 0
    warm = json.loads(capsys.readouterr().out)
    assert (cold["start"], warm["start"]) == ("base motion", str(saved))
    # the same optimum, reached in fewer IPOPT iterations from the Ritz motion: the start is used
    assert warm["objective_value"] == pytest.approx(cold["objective_value"], rel=1e-7)
    assert warm["objective_value"] == pytest.approx(ritz["objective_value"], rel=1e-3)
    assert warm["iterations"] < cold["iterations"], (warm["iterations"], cold["iterations"])


@pytest.mark.parametrize(
    "saved_from, flags, words",
    [
        ("task_a.toml", [], "joints"),  # another arm's result
        ("task_cd.toml", ["--T", "0.9"], "T: the saved motion takes"),
    ],
)
def test_collocate_refuses_a_start_that_is_not_the_tasks(saved_from, flags, words, tmp_path, capsys):
    assert main(["solve", str(TASKS / saved_from), "--json"]) == 0
    saved = tmp_path / "ritz.json"
    saved.write_text(capsys.readouterr().out)
    assert main(["collocate", str(TASKS / "task_cd.toml"), "--start", str(saved), *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: ") and words in err, err


# ---------------------------------------------------------------------------------------------
# a thin command line: commands load lazily, applications plug in through entry points
# ---------------------------------------------------------------------------------------------

# what the command line must not import to print its version or a command's help (and a solve
# of the library's own dynamics must not import the application or the benchmark)
HEAVY = ("pipeline.bench", "pipeline.thesis", "scipy.interpolate", "casadi", "mujoco", "pipeline.solvers.collocation")

_IMPORTED = """
import contextlib, io, json, sys
from pipeline.cli import main
with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
    main(sys.argv[1:])
print(json.dumps(sorted(sys.modules)))
"""


def _imported(*argv: str) -> set[str]:
    """The modules a fresh interpreter has imported after ``pipeline ARGV``."""
    proc = subprocess.run(
        [sys.executable, "-c", _IMPORTED, *argv], capture_output=True, text=True, cwd=ROOT, check=True
    )
    return set(json.loads(proc.stdout.splitlines()[-1]))


def _loaded(modules: set[str], names: Sequence[str]) -> list[str]:
    return [n for n in names if any(m == n or m.startswith(n + ".") for m in modules)]


@pytest.mark.parametrize("argv", [["--version"], ["simulate", "--help"], ["solve", "--help"]])
def test_the_version_and_a_commands_help_import_nothing_heavy(argv):
    modules = _imported(*argv)
    assert _loaded(modules, HEAVY) == []
    # and no other command's module: each command's module loads only when it is the one run
    others = [f"pipeline.cli.{c}" for c in ("bench", "collocate", "export", "layout", "standard")]
    assert _loaded(modules, others) == []


def test_a_solve_imports_the_application_only_for_its_dynamics():
    task = str(TASKS / "task_a_prime.toml")  # a thesis task: its file asks for the analytic dynamics
    plain = _imported("solve", task, "--n-terms", "1", "--dynamics", "rnea", "--json")
    assert "pipeline.solvers.driver" in plain  # it solved
    assert _loaded(plain, ("pipeline.bench", "pipeline.thesis")) == []
    analytic = _imported("solve", task, "--n-terms", "1", "--json")
    assert "pipeline.thesis.dynamics" in analytic and _loaded(analytic, ("pipeline.bench",)) == []


def test_help_lists_every_command_with_its_line_the_plugins_included(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for name, line in (("solve", "optimise a task's motion program"), ("reproduce", "run the thesis's experiments")):
        assert re.search(rf"^\s+{name}\s+{re.escape(line)}", out, re.M), out


def _package_names(tree: ast.Module) -> set[str]:
    """The names a module binds to the package's modules and objects (``import pipeline.x as y``,
    ``from pipeline.x import y``)."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.asname or a.name.split(".")[0] for a in node.names if a.name.startswith("pipeline")}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("pipeline"):
            names |= {a.asname or a.name for a in node.names}
    return names


def _patches(tree: ast.Module, names: set[str]) -> list[int]:
    """Lines that assign into, or mutate, a name of another module: ``module.NAME[...] = ``,
    ``module.NAME = ``, ``module.NAME.append(...)`` and the like."""

    def of_another(expr: ast.expr | None) -> bool:
        while isinstance(expr, ast.Subscript):
            expr = expr.value
        return isinstance(expr, ast.Attribute) and isinstance(expr.value, ast.Name) and expr.value.id in names

    mutators = {"append", "extend", "insert", "update", "setdefault", "add", "__setitem__"}
    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, ast.AugAssign | ast.AnnAssign):
            targets = [node.target]
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in mutators:
            targets = [node.func.value]
        else:
            continue
        if any(of_another(t) for t in targets):
            lines.append(node.lineno)
    return lines


def test_no_module_patches_another_modules_registry():
    # a plug-in registers through an entry point (pyproject.toml), never by a module of the
    # package assigning into, or appending to, another module's registry
    found = []
    for path in sorted((ROOT / "pipeline").rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        found += [f"{path.relative_to(ROOT)}:{line}" for line in _patches(tree, _package_names(tree))]
    assert found == []
    cli = (ROOT / "pipeline" / "cli" / "__init__.py").read_text()
    assert "KINEMATICS" not in cli and "CASE_PROVIDERS" not in cli and "pipeline.thesis" not in cli


def test_the_thesiss_plugins_are_found_through_entry_points(capsys):
    from pipeline.bench import cases

    assert main(["standard", str(TASKS / "task_cd.toml"), "--kinematics", "thesis", "--json"]) == 0
    thesis = json.loads(capsys.readouterr().out)
    assert main(["standard", str(TASKS / "task_cd.toml"), "--json"]) == 0
    mujoco = json.loads(capsys.readouterr().out)
    # Eq. 18 as printed has wrong signs: the thesis's kinematics give other torques than MuJoCo's
    assert thesis["peak_torque"] != pytest.approx(mujoco["peak_torque"], rel=1e-6)
    assert "thesis" in cases.case_providers()
    names = [c.name for c in cases.default_cases()]
    assert {"task_a", "task_a_prime", "task_cd"} <= set(names) and len(names) == 5  # and the 6R, 7R arms


def test_bench_refuses_scaling_with_no_scaling_in_one_line(capsys):
    assert main(["bench", "--task", str(TASKS / "task_a.toml"), "--scaling", "--no-scaling"]) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert cap.out == "" and len(lines) == 1
    assert "--no-scaling" in lines[0] and "--scaling" in lines[0]


# ---------------------------------------------------------------------------------------------
# every non-zero exit says why in exactly one `error:` line; the result is still printed
# ---------------------------------------------------------------------------------------------


def _errors(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("error:")]


def _one_iteration(monkeypatch):
    """SUMT (and the compiled Newton loop) stopped after one Newton step of one stage."""
    import functools

    from pipeline.solvers import sumt

    monkeypatch.setattr(sumt, "Options", functools.partial(sumt.Options, max_newton=1, max_outer=1))


@pytest.mark.parametrize("json_flag", [["--json"], []])
def test_a_solve_stopped_by_its_iteration_limit_says_where(json_flag, capsys, monkeypatch):
    _one_iteration(monkeypatch)
    assert main(["solve", str(TASKS / "task_cd.toml"), *json_flag]) == 1
    cap = capsys.readouterr()
    if json_flag:
        assert json.loads(cap.out)["status"] == "max_iterations"
    else:
        assert "solver    max_iterations" in cap.out
    (line,) = _errors(cap.err)
    for words in ("max_iterations", "1 SUMT stage(s)", "1 Newton iterations", "2 trig term(s) per joint"):
        assert words in line, line


def test_automatic_terms_that_do_not_settle_say_at_which_count(capsys, monkeypatch):
    from pipeline.solvers import auto_terms

    monkeypatch.setattr(auto_terms, "AUTO_TERMS_MAX", 2)  # the first count (8) is already past it
    assert main(["solve", str(TASKS / "task_cd.toml"), "--n-terms", "auto", "--json"]) == 1
    cap = capsys.readouterr()
    assert json.loads(cap.out)["status"] == "terms_not_settled"
    (line,) = _errors(cap.err)
    assert "8 trig term(s) per joint (automatic; tried 8)" in line and "does not settle" in line, line


def test_automatic_terms_stop_within_the_time_allowed_and_say_so(capsys):
    """A doubling predicted to end past --terms-seconds is not started: the last count's optimum
    is the result, with its estimate, status terms_not_settled and one error line (exit 1)."""
    args = ["solve", str(TASKS / "task_cd.toml"), "--n-terms", "auto", "--terms-seconds", "1e-6", "--json"]
    assert main(args) == 1
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["status"] == "terms_not_settled" and out["n_terms"] == 8
    assert [h["n_terms"] for h in out["terms_history"]] == [8] and out["terms_history"][0]["seconds"] > 0
    (line,) = _errors(cap.err)
    assert "automatic terms stopped at 8 per joint" in line and "past the 1e-06 s allowed" in line, line
    assert main(["solve", str(TASKS / "task_cd.toml"), "--terms-seconds", "0"]) == 2
    assert "--terms-seconds: must be a positive number" in capsys.readouterr().err


def test_a_replay_of_a_plan_that_did_not_converge_says_so(capsys):
    """The replay itself is within its tolerance; the plan it replays is not an optimum: exit 1
    and one error line saying where the plan's solve stopped."""
    args = ["simulate", str(TASKS / "task_cd.toml"), "--n-terms", "auto", "--terms-seconds", "1e-6", "--json"]
    assert main(args) == 1
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["plan"]["status"] == "terms_not_settled" and out["within_tolerance"] is True
    (line,) = _errors(cap.err)
    assert line.startswith("error: the plan did not converge: terms_not_settled"), line


def test_an_infeasible_solve_says_so_in_json_too(capsys):
    # the PUMA's least time within its torque limits is 0.39 s: in 0.05 s no motion keeps within them
    assert main(["solve", str(TASKS / "task_puma560.toml"), "--T", "0.05", "--n-terms", "0", "--json"]) == 1
    cap = capsys.readouterr()
    assert json.loads(cap.out)["status"] == "infeasible"
    (line,) = _errors(cap.err)
    assert "no motion of this program keeps within the limits at T = 0.05 s" in line, line


def test_collocation_stopped_by_its_iteration_limit_says_where(capsys, monkeypatch):
    from pipeline.solvers import collocation

    monkeypatch.setitem(collocation.IPOPT_OPTIONS, "ipopt.max_iter", 2)
    # a mesh no other test uses: no NLP built with the usual options is reused
    assert main(["collocate", str(TASKS / "task_cd.toml"), "--mesh", "13", "--json"]) == 1
    cap = capsys.readouterr()
    assert json.loads(cap.out)["status"] == "max_iterations"
    (line,) = _errors(cap.err)
    assert "13 mesh points" in line and "Maximum_Iterations_Exceeded" in line and "2 iterations" in line, line


def test_a_mesh_refinement_that_does_not_settle_says_by_how_much(capsys, monkeypatch):
    from pipeline.solvers import refinement

    monkeypatch.setattr(refinement, "REFINE_NODES", (5, 9))  # coarse meshes: 7 and 9 points differ
    assert main(["collocate", str(TASKS / "task_cd.toml"), "--mesh", "7", "--refine"]) == 1
    cap = capsys.readouterr()
    assert "mesh        N=5" in cap.out and "converged   False" in cap.out
    (line,) = _errors(cap.err)
    assert re.search(
        r"between N = 7 and 9 the value changes by [0-9.e-]+ \(relative\), an estimated error of [0-9.e-]+ by the "
        r"order the meshes show, [0-9.]+, above the tolerance 1e-05",
        line,
    ), line


def test_an_export_of_a_motion_that_did_not_converge_says_why(tmp_path, capsys, monkeypatch):
    out = tmp_path / "plan.csv"
    with monkeypatch.context() as m:
        _one_iteration(m)
        assert main(["export", str(TASKS / "task_cd.toml"), "--out", str(out)]) == 1
        cap = capsys.readouterr()
        (line,) = _errors(cap.err)
        assert "max_iterations" in line and line.endswith("the motion is still exported"), line
        assert out.exists()
        assert main(["solve", str(TASKS / "task_cd.toml"), "--json"]) == 1
    saved = tmp_path / "result.json"
    saved.write_text(capsys.readouterr().out)
    assert main(["export", str(saved), "--task", str(TASKS / "task_cd.toml"), "--out", str(out)]) == 1
    (line,) = _errors(capsys.readouterr().err)
    assert "the saved result did not converge (status max_iterations)" in line, line


# ---------------------------------------------------------------------------------------------
# a library's first compile says so, once, from the command line only
# ---------------------------------------------------------------------------------------------


def test_a_first_compile_prints_one_line_and_a_cached_one_none(tmp_path):
    env = {**os.environ, "PIPELINE_CACHE": str(tmp_path)}
    cmd = [sys.executable, "-m", "pipeline", "solve", str(TASKS / "task_a_prime.toml"), "--dynamics", "rnea"]
    cmd += ["--n-terms", "1", "--json"]
    first = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert first.returncode == 0, first.stderr
    kernels = [line for line in first.stderr.splitlines() if line.startswith("compiling the dynamics kernels")]
    assert len(kernels) == 1, first.stderr
    assert re.fullmatch(
        rf"compiling the dynamics kernels of arm2r\.xml \(first use; cached for later runs in "
        rf"{re.escape(str(tmp_path))}\): about \d+ s",
        kernels[0],
    ), kernels[0]
    assert first.stderr.index(kernels[0]) < first.stderr.index("compiling the SUMT stage for 2 joints")
    second = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert second.returncode == 0 and "compiling" not in second.stderr, second.stderr
    assert json.loads(second.stdout)["objective_value"] == json.loads(first.stdout)["objective_value"]


def test_the_library_compiles_in_silence_unless_asked(tmp_path, monkeypatch, capsys):
    from pipeline.cli import common
    from pipeline.util import native

    monkeypatch.setenv("PIPELINE_CACHE", str(tmp_path))
    source = 'const char pipeline_library_key[] = "pipeline-library-key:" PIPELINE_LIBRARY_KEY;\n'
    quiet = native.Recipe.of("quiet", generated={"quiet.c": source})
    assert native.build(quiet, "the test library", "nothing") is not None
    assert capsys.readouterr().err == ""
    told = native.Recipe.of("told", generated={"told.c": source})
    with common.compile_notices():
        assert native.build(told, "the test library", "nothing") is not None
        assert native.build(told, "the test library", "nothing") is not None  # cached: no line
    (line,) = capsys.readouterr().err.splitlines()
    assert line == f"compiling the test library (first use; cached for later runs in {tmp_path}): about 1 s"
