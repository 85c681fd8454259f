"""The ``ridegym`` command line: package functions only, one-line errors with exit status 2,
``--version``, defaults in every command's help."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from ridegym import __version__
from ridegym.cli import COMMANDS, main

ROOT = Path(__file__).resolve().parent.parent


def _available(command: str) -> bool:
    """Whether the command's module is part of this tree (not found elsewhere on the path)."""
    try:
        spec = importlib.util.find_spec(COMMANDS[command][0])
    except ModuleNotFoundError:
        return False
    return spec is not None and spec.origin is not None and Path(spec.origin).resolve().is_relative_to(ROOT)


def _one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert "Traceback" not in captured.err
    return lines[0]


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"ridegym {__version__}"


def test_usage_lists_every_command(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in COMMANDS)
    assert main([]) == 2


def test_unknown_command(capsys):
    assert "unknown command 'benchmarkk'" in _one_line_error(capsys, ["benchmarkk"])


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_shows_defaults(capsys, command):
    if not _available(command):
        pytest.skip(f"{COMMANDS[command][0]} is not in this build")
    assert main([command, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: ridegym ") or "usage:" in out
    assert "(default:" in out


def test_bad_flag(capsys):
    assert "unrecognized arguments: --no-such-flag" in _one_line_error(capsys, ["benchmark", "--no-such-flag"])


def test_bad_value(capsys):
    assert "--workers" in _one_line_error(capsys, ["benchmark", "--workers", "two"])


def test_unknown_controller(capsys):
    line = _one_line_error(capsys, ["benchmark", "--quick", "--controllers", "skyhok"])
    assert "unknown controller(s) skyhok" in line and "skyhook" in line


def test_missing_policy_dir(capsys, tmp_path):
    line = _one_line_error(capsys, ["benchmark", "--quick", "--policy-dir", str(tmp_path / "nope")])
    assert "no such folder" in line


def test_policy_dir_without_policies(capsys, tmp_path):
    line = _one_line_error(capsys, ["benchmark", "--quick", "--policy-dir", str(tmp_path)])
    assert "holds no policy" in line


def test_bad_scenario(capsys):
    line = _one_line_error(capsys, ["simulate", "brakinng"])
    assert "unknown scenario 'brakinng'" in line


def test_bad_simulate_value(capsys):
    assert "ridegym simulate" in _one_line_error(capsys, ["simulate", "step", "--physics-hz", "-5"])


def test_simulate_prints_metrics(capsys):
    assert main(["simulate", "step"]) == 0
    assert "average_grip_index" in json.loads(capsys.readouterr().out)


def test_docs_flag_needs_a_checkout(capsys, monkeypatch, tmp_path):
    import ridegym.agents.outputs

    monkeypatch.setattr(ridegym.agents.outputs, "SOURCE_ROOT", tmp_path)
    assert "source checkout" in _one_line_error(capsys, ["validate", "--docs"])


def test_argparse_is_restored(capsys):
    import argparse

    before = argparse.ArgumentParser.error
    _one_line_error(capsys, ["benchmark", "--no-such-flag"])
    assert argparse.ArgumentParser.error is before


def test_output_folders(tmp_path, monkeypatch):
    from ridegym.agents.outputs import output_dir

    monkeypatch.chdir(tmp_path)
    assert output_dir("benchmark") == tmp_path.joinpath("results", "benchmark").relative_to(tmp_path)
    assert output_dir("benchmark", quick=True).as_posix() == "results/benchmark/quick"
    assert output_dir("validate", out_dir=tmp_path / "x") == tmp_path / "x"
    assert (tmp_path / "results" / "benchmark" / "quick").is_dir()


@pytest.fixture
def short_simulate(monkeypatch):
    """``ridegym simulate NAME`` over the first 0.1 s of the scenario (the real run, shortened)."""
    import ridegym

    real = ridegym.simulate
    monkeypatch.setattr(ridegym, "simulate", lambda name, **kw: real(ridegym.make_scenario(name, duration_s=0.1), **kw))


def test_a_folder_given_as_an_output_file(capsys, tmp_path, short_simulate):
    line = _one_line_error(capsys, ["simulate", "step", "--trace-csv", str(tmp_path)])
    assert line.startswith("ridegym simulate:") and str(tmp_path) in line


def test_an_output_under_a_file(capsys, tmp_path, short_simulate):
    (tmp_path / "a_file").write_text("")
    line = _one_line_error(capsys, ["simulate", "step", "--trace-csv", str(tmp_path / "a_file" / "trace.csv")])
    assert "a_file" in line
    if _available("benchmark"):
        line = _one_line_error(capsys, ["benchmark", "--quick", "--out-dir", str(tmp_path / "a_file" / "sub")])
        assert "a_file" in line


@pytest.mark.filterwarnings("ignore:Argument ``heartbeat_interval`` is an experimental feature")
def test_a_bad_tune_storage_url(capsys):
    if not _available("tune") or importlib.util.find_spec("optuna") is None:
        pytest.skip("ridegym tune needs optuna")
    line = _one_line_error(capsys, ["tune", "--storage", "nosuchdb://x/y", "--n-trials", "0"])
    assert line.startswith("ridegym tune: --storage nosuchdb://x/y: cannot open it")


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_flag_has_help_text(capsys, monkeypatch, command):
    """Every flag of every command (each add_argument of its parser, sub-commands included) says
    what it does: no missing, empty or blank help."""
    import argparse

    if not _available(command):
        pytest.skip(f"{COMMANDS[command][0]} is not in this build")
    seen: list[tuple[str, object]] = []
    parsers: list[argparse.ArgumentParser] = []
    real = argparse._ActionsContainer.add_argument

    def recording(self, *args, **kwargs):
        action = real(self, *args, **kwargs)
        if isinstance(self, argparse.ArgumentParser):
            parsers.append(self)
        if not isinstance(action, argparse._HelpAction):
            seen.append(("/".join(action.option_strings) or action.dest, action.help))
        return action

    monkeypatch.setattr(argparse._ActionsContainer, "add_argument", recording)
    assert main([command, "--help"]) == 0
    assert "(default:" in capsys.readouterr().out
    assert seen, "no flag recorded"
    bare = [flag for flag, text in seen if not isinstance(text, str) or not text.strip()]
    assert not bare, f"flags without help: {bare}"
    assert all(issubclass(p.formatter_class, argparse.ArgumentDefaultsHelpFormatter) for p in parsers)


def test_every_parser_in_the_tree_documents_its_flags():
    """Every ``add_argument`` of the package and of scripts/ passes ``help=``, and every parser
    shows defaults (an ``ArgumentDefaultsHelpFormatter``, or a class built on it)."""
    import ast

    bare, plain = [], []
    for path in sorted([*ROOT.glob("ridegym/*.py"), *ROOT.glob("agents/*.py"), *ROOT.glob("scripts/*.py")]):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        showing = {"argparse.ArgumentDefaultsHelpFormatter"} | {
            c.name for c in ast.walk(tree) if isinstance(c, ast.ClassDef)
            and any("ArgumentDefaultsHelpFormatter" in ast.unparse(b) for b in c.bases)}
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Attribute):
                continue
            keywords = {k.arg: k.value for k in node.keywords}
            where = f"{path.relative_to(ROOT)}:{node.lineno}"
            if node.func.attr == "add_argument" and "help" not in keywords:
                bare.append(where)
            if node.func.attr == "ArgumentParser" and (
                    "formatter_class" not in keywords or ast.unparse(keywords["formatter_class"]) not in showing):
                plain.append(where)
    assert not bare, f"add_argument without help: {bare}"
    assert not plain, f"ArgumentParser without a defaults formatter: {plain}"


@pytest.mark.slow  # loads a policy (onnxruntime) and rides a whole scenario twice
def test_simulate_runs_a_policy_folder_as_trained(capsys):
    """``simulate --policy``: the verified loader, the policy's own control rate, delay and delay
    model; the same metrics as ridegym.simulate with the loaded policy."""
    from ridegym.agents.benchmark_runs import POLICY_DIR

    import ridegym
    from ridegym.controllers.policy import PolicyController

    folder = POLICY_DIR / "ppo_delay3ms_command_seed0"
    assert main(["simulate", "braking", "--policy", str(folder)]) == 0
    printed = json.loads(capsys.readouterr().out)
    expected = ridegym.simulate("braking", controller=PolicyController.load(folder), record_trace=False).metrics
    assert printed["average_grip_index"] == pytest.approx(expected["average_grip_index"], rel=1e-12)
    fixed = ridegym.simulate("braking", damping=[2500.0, 3000.0, 2500.0, 3000.0], record_trace=False).metrics
    assert printed["average_grip_index"] != pytest.approx(fixed["average_grip_index"], rel=1e-6)


def test_simulate_refuses_damping_with_a_policy_and_a_bad_folder(capsys, tmp_path):
    from ridegym.agents.benchmark_runs import POLICY_DIR

    line = _one_line_error(capsys, ["simulate", "braking", "--policy", str(POLICY_DIR / "ppo_delay0ms_seed0"),
                                    "--damping-nsmm", "1", "1", "1", "1"])
    assert "not both" in line
    assert "has no card.json" in _one_line_error(capsys, ["simulate", "braking", "--policy", str(tmp_path)])
