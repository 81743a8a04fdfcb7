"""The command lines' names and help (issue 22, items 4 and 6): each says the name it was
invoked by, and --change-at's help says the numbering it takes. Pure parsing: no mujoco."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import tomllib

import pytest

from pso_mujoco import cli, commands
from pso_mujoco.cliargs import UsageError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _console_scripts() -> dict[str, str]:
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as file:
        return tomllib.load(file)["project"]["scripts"]


def _entry(target: str):
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


@pytest.mark.parametrize("script", ["pso-grip", "pso-rig"])
def test_console_script_help_says_its_own_name(script, monkeypatch, capsys):
    # The entry point pyproject.toml installs, called as the console script calls it.
    monkeypatch.setattr(sys, "argv", [script, "--help"])
    with pytest.raises(SystemExit) as done:
        _entry(_console_scripts()[script])()
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: {script} "), out.splitlines()[0]
    assert "grip.py" not in out.splitlines()[0] and "rig.py" not in out.splitlines()[0]


def test_console_script_errors_say_its_own_name(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["pso-grip", "--particles", "0"])
    assert _entry(_console_scripts()["pso-grip"])() == 2
    err = capsys.readouterr().err
    assert err.startswith("pso-grip: error: argument --particles: ") and err.count("\n") == 1


def test_python_m_help_says_python_m():
    done = subprocess.run([sys.executable, "-m", "pso_mujoco", "--help"], capture_output=True,
                          text=True, cwd=ROOT, check=False, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: python -m pso_mujoco "), done.stdout.splitlines()[0]


def test_change_at_help_says_one_to_n():
    text = " ".join(cli.build_parser().format_help().split())  # argparse wraps lines
    assert "0-based" not in text
    assert "--change-at ITERATION the iteration, 1..--iterations (1 is the first)" in text


def test_change_at_takes_one_to_n():
    base = ["--object", "nominal", "--change-to", "soft", "--iterations", "3"]
    for at in ("1", "3"):  # JobConfig checks it, the command line names the flag
        assert cli._job_config(cli.parse([*base, "--change-at", at])).change_at == int(at)
    for at in ("0", "4"):
        with pytest.raises(UsageError, match=rf"--change-at: expected an iteration in 1\.\.3 "
                                             rf"\(the first is 1\), got {at}$"):
            cli._job_config(cli.parse([*base, "--change-at", at]))


# --- pso-mujoco: one command line with subcommands --------------------------------------------
SUBCOMMANDS = ("grip", "study", "identify", "record", "realism", "reproduce", "bench", "rig",
               "plant", "firmware")


def test_pso_mujoco_is_the_installed_console_script(monkeypatch, capsys):
    assert _console_scripts()["pso-mujoco"] == "pso_mujoco.commands:main"
    monkeypatch.setattr(sys, "argv", ["pso-mujoco", "--help"])
    with pytest.raises(SystemExit) as done:
        _entry(_console_scripts()["pso-mujoco"])()
    assert done.value.code == 0
    assert capsys.readouterr().out.startswith("usage: pso-mujoco ")


def test_help_lists_every_subcommand_on_one_line(capsys):
    with pytest.raises(SystemExit) as done:
        commands.main(["--help"])
    assert done.value.code == 0
    lines = capsys.readouterr().out.splitlines()
    listed = [line.split()[0] for line in lines if line.startswith("  ") and
              line.split()[0] in SUBCOMMANDS]
    assert listed == list(SUBCOMMANDS)
    for name in SUBCOMMANDS:
        (line,) = [line for line in lines if line.split()[:1] == [name]]
        index = lines.index(line)
        assert len(line.split()) > 3 and len(line) <= 80, line  # one line, with its summary
        following = lines[index + 1]
        assert not following.startswith(" " * 6), f"{line!r} wraps onto {following!r}"


def test_grip_subcommand_is_the_job_under_its_name(capsys):
    with pytest.raises(SystemExit) as done:
        commands.main(["grip", "--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: pso-mujoco grip ") and "--change-at" in out
    assert commands.main(["grip", "--iterations", "0"]) == 2
    assert capsys.readouterr().err == ("pso-mujoco grip: error: argument --iterations: "
                                       "expected an integer >= 1, got 0\n")


def test_rig_subcommand_is_the_rig_cli_under_its_name(capsys):
    assert commands.main(["rig", "tune"]) == 2  # neither --port nor --virtual
    assert capsys.readouterr().err.startswith("pso-mujoco rig: error: give the rig: ")


@pytest.mark.parametrize(("typed", "meant"), [("grp", "grip"), ("stdy", "study"),
                                              ("reproduce_paper", "reproduce")])
def test_an_unknown_subcommand_is_one_line_with_did_you_mean(typed, meant, capsys):
    assert commands.main([typed, "--object", "soft"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"pso-mujoco: error: unknown command "
                                                   f"{typed!r}: expected one of grip, ")
    assert err.endswith(f"; did you mean {meant!r}?\n")


def test_no_subcommand_or_an_option_first_is_one_line(capsys):
    for argv in ([], ["--object", "soft"]):
        assert commands.main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("pso-mujoco: error: ")


def test_a_repository_subcommand_runs_its_scripts_main(tmp_path, capsys):
    # scripts/plant.py's main, with the rest of the line: the same output as the script.
    plant = os.path.join(ROOT, "examples", "paper.toml")
    assert commands.main(["plant", "check", plant]) == 0
    via = capsys.readouterr().out
    done = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "plant.py"), "check",
                           plant], capture_output=True, text=True, check=False, timeout=120)
    assert done.returncode == 0 and via == done.stdout and "force limit" in via
    assert commands.main(["identify", str(tmp_path / "missing.csv"), "--no-figure"]) == 2
    assert capsys.readouterr().err.startswith("identify.py: error: ")  # the script's own line


def test_from_a_wheel_a_repository_subcommand_says_it_needs_the_repository(monkeypatch,
                                                                            capsys):
    monkeypatch.setattr(commands, "repository", lambda: None)
    assert commands.main(["study", "--list"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("pso-mujoco: error: 'study' runs the repository's scripts/study.py, "
                          "which this installation (")
    assert "grip and rig need no repository" in err
