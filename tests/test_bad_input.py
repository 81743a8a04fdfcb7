"""Every rejected argument combination of every command line, in one bad-input table.

The command lines: ``scripts/*.py`` (``grip.py`` is :mod:`pso_mujoco.cli`, also ``pso-grip``
and ``python -m pso_mujoco``). For each row of :data:`TABLE` the tool's ``main`` runs in
this process and must give exactly one line on stderr, ``PROG: error: ...``, naming the
argument and saying what is wrong, exit 2, no traceback, and write nothing. The run itself
is replaced by a tripwire (a rejection that is not made fails the row at once, rather than
starting a study).

**The table covers every rejection site.** :func:`rejection_sites` finds them by an AST scan
of the command lines' code (the scripts, ``cli.py``, ``cliargs.py``, and the study modules
whose StudyError the study scripts turn into their one line): every ``raise`` of
UsageError, ArgumentTypeError, StudyError or SystemExit(2), every ``parser.error(...)`` and
every ``print(...: error: ...)``. The meta-test runs the whole table under a line tracer and
asserts that every site is executed by some row, or is listed in :data:`UNREACHABLE` with
the reason no command line can reach it (and that no listed site is in fact reached).
Messages raised below these files (a plant file's hundred checks, a fault spec's) are their
modules' own tests'; here each reaches the command line through its site.
"""

from __future__ import annotations

import ast
import contextlib
import importlib.util
import io
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
PROGS = {"grip": "grip.py", "study": "study.py", "realism": "realism.py",
         "reproduce_paper": "reproduce_paper.py", "record": "record.py",
         "identify": "identify.py", "bench": "bench.py",
         "reference_optimum": "reference_optimum.py", "rig": "rig.py", "plant": "plant.py",
         "firmware": "firmware.py", "contact_band": "contact_band.py",
         "pso-mujoco": "pso-mujoco"}
#: The command lines that are no script: pso-mujoco (pso_mujoco.commands).
MODULES = {"pso-mujoco": "pso_mujoco.commands"}


@dataclass(frozen=True)
class Bad:
    """One bad command line: ``script``'s argv (``{name}`` fills in :func:`_files`), the
    argument its one line must name, a piece of what it says, and a setup."""

    script: str
    argv: tuple[str, ...]
    names: str
    says: str
    setup: str = ""  # "gl=bogus", "no-gl", "no-ray"

    @property
    def id(self) -> str:
        return f"{self.script}:{' '.join(self.argv)}{f' [{self.setup}]' if self.setup else ''}"


G = ("--out", "{tmp}/out", "--no-video")  # grip.py: nothing rendered, out under tmp
S = ("--out", "{tmp}/out")  # study.py
T = (*S, "--plant", "toy")  # study.py on the toy plant
R = ("--quick", "--out", "{tmp}/out")  # realism.py
Q = ("--quick", "--runs", "{tmp}/runs")  # reproduce_paper.py
NOMINAL_TO_SOFT = ("--object", "nominal", "--change-to", "soft", "--change-at", "2")

TABLE = [
    # --- grip.py: argparse and the value types -------------------------------------------
    Bad("grip", (*G, "--bogus"), "--bogus", "unrecognized arguments"),
    Bad("grip", (*G, "--force", "ten"), "--force", "expected a number of newtons, got 'ten'"),
    Bad("grip", (*G, "--force", "0"), "--force", "expected a force > 0 N"),
    Bad("grip", (*G, "--force", "inf"), "--force", "expected a force > 0 N, got inf"),
    Bad("grip", (*G, "--force", "200"), "--force", "below the load-cell rating"),
    Bad("grip", (*G, "--iterations", "0"), "--iterations", "expected an integer >= 1, got 0"),
    Bad("grip", (*G, "--iterations", "x"), "--iterations", "expected an integer >= 1, got 'x'"),
    Bad("grip", (*G, "--particles", "0"), "--particles", "expected an integer >= 1"),
    Bad("grip", (*G, "--threads", "0"), "--threads", "expected an integer >= 1"),
    Bad("grip", (*G, "--fps", "0"), "--fps", "expected an integer >= 1"),
    Bad("grip", (*G, "--seed", "-1"), "--seed", "expected an integer >= 0, got -1"),
    Bad("grip", (*G, "--controller", "hybird"), "--controller", "did you mean 'hybrid'?"),
    # a user's law, FILE.py:Class or module:Class (pso_mujoco.control.userlaw)
    Bad("grip", (*G, "--controller", "{ROOT}/examples/p_law.py:PLow"), "--controller",
        "has no class 'PLow': did you mean 'PLaw'?"),
    Bad("grip", (*G, "--controller", "{tmp}/none.py:PLaw"), "--controller", "no file"),
    Bad("grip", (*G, "--controller", "no_such_module_x:Law"), "--controller",
        "cannot import module 'no_such_module_x'"),
    Bad("grip", (*G, "--controller", "pso_mujoco.control.types:ParameterSpace"),
        "--controller", "ParameterSpace() raised TypeError"),
    Bad("grip", (*G, "--controller", "{ROOT}/examples/p_law.py:PLaw", "--mode", "batch"),
        "--controller", "needs the law's vector form"),
    Bad("grip", (*G, "--motor", "natve"), "--motor", "did you mean 'native'?"),
    Bad("grip", (*G, "--motor-code", "cc"), "--motor-code", "unknown motor code 'cc'"),
    Bad("grip", (*G, "--control-code", "pyton"), "--control-code", "did you mean 'python'?"),
    Bad("grip", (*G, "--mode", "bach"), "--mode", "did you mean 'batch'?"),
    Bad("grip", (*G, "--tuner", "psoo"), "--tuner", "unknown tuner 'psoo': expected one of "
        "pso, cma, de, tpe, random; did you mean 'pso'?"),
    Bad("grip", (*G, "--tuner", "de", "--particles", "3"), "--particles",
        "the de tuner needs particles >= 4, got 3"),
    Bad("grip", (*G, "--impedance", "1", "2"), "--impedance", "expected 3 arguments"),
    Bad("grip", (*G, "--controller", "fixed", "--impedance", "a", "1", "1"), "--impedance",
        "invalid float value: 'a'"),
    Bad("grip", (*G, "--width", "333"), "--width", "expected an even number of pixels"),
    Bad("grip", (*G, "--width", "wide"), "--width", "expected an even integer, got 'wide'"),
    Bad("grip", (*G, "--height", "1000"), "--height", "in 64..720, got 1000"),
    Bad("grip", (*G, "--change-at", "x"), "--change-at", "invalid int value: 'x'"),
    Bad("grip", (*G, "--fault", "spiek:load_cell:size=3"), "--fault",
        "unknown fault kind 'spiek'"),
    Bad("grip", (*G, "--fault", "spike"), "--fault", "expected KIND:TARGET"),
    # --- grip.py: the combinations parse checks ------------------------------------------
    Bad("grip", (*G, "--object", "sofft"), "--object", "did you mean 'soft'?"),
    Bad("grip", (*G, "--object", "nominal", "--change-to", "sofft", "--change-at", "2"),
        "--change-to", "unknown object 'sofft'"),
    Bad("grip", (*G, "--change-to", "soft"), "--change-to/--change-at", "give both or neither"),
    Bad("grip", (*G, "--change-at", "2"), "--change-to/--change-at", "give both or neither"),
    Bad("grip", (*G, "--threads", "2"), "--threads", "only with mode='batch', got threads=2"),
    Bad("grip", (*G, "--mode", "batch", "--fault", "sag:supply:size=6"), "--fault",
        "online mode only"),
    Bad("grip", (*G, "--plant", "{limit_heating}", "--motor", "native"), "--motor",
        "runs on the callback motor only"),
    Bad("grip", (*G, "--plant", "{limit_heating}", "--mode", "batch"), "--mode",
        "runs on the callback motor only"),
    Bad("grip", (*G, *NOMINAL_TO_SOFT[:-1], "13"), "--change-at",
        "expected an iteration in 1..12 (the first is 1), got 13"),
    Bad("grip", (*G, *NOMINAL_TO_SOFT[:-1], "0"), "--change-at", "expected an iteration"),
    Bad("grip", (*G, "--controller", "fixed", *NOMINAL_TO_SOFT), "--change-to",
        "the fixed controller runs no tuning"),
    Bad("grip", (*G, "--impedance", "0.1", "10", "1"), "--impedance",
        "only with --controller fixed"),
    Bad("grip", (*G, "--controller", "fixed", "--impedance", "-1", "10", "1"), "--impedance",
        "ImpedanceParams.m must be finite and > 0, got -1.0"),
    Bad("grip", (*G, "--controller", "fixed", "--impedance", "0.1", "nan", "1"), "--impedance",
        "ImpedanceParams.b must be finite and > 0, got nan"),
    Bad("grip", (*G, "--object", "hard", "--compare"), "--compare",
        "the default change is to hard, which --object already is"),
    Bad("grip", (*G, "--compare", "--controller", "fixed"), "--compare",
        "not with --controller fixed"),
    Bad("grip", (*G, "--compare", *NOMINAL_TO_SOFT, "--summary", "{tmp}/s.json"), "--summary",
        "not with --compare"),
    Bad("grip", (*G, "--object", "sponge", "--change-to", "soft", "--change-at", "1"),
        "--change-to", "'sponge' is a flex object"),
    Bad("grip", (*G, "--camera", "front"), "--camera", "unknown camera 'front'"),
    Bad("grip", (*G, "--fault", "sag:supply:size=30"), "--fault",
        "a sag of 30 V must be below the 24 V supply"),
    Bad("grip", (*G, "--plant", "{tmp}/missing.toml"), "--plant", "cannot read it"),
    Bad("grip", (*G, "--plant", "{bad_plant}"), "--plant", "bogus"),
    Bad("grip", (*G, "--plant", "{bad_servo}"), "--plant",
        "servo: a bandwidth of 5000 rad/s is more than the 1000 Hz control rate supports"),
    Bad("grip", (*G, "--plant", "{sensors_plant}", "--realistic-sensors"),
        "--realistic-sensors", "sets [sensors]; give sensors there or here, not both"),
    # --- grip.py: after parse (the GL choice, a user object, the outputs) -----------------
    Bad("grip", G, "MUJOCO_GL", "unknown backend 'bogus'", setup="gl=bogus"),
    Bad("grip", ("--out", "{tmp}/out"), "--no-video", "no off-screen GL backend works",
        setup="no-gl"),
    Bad("grip", (*G, "--object", "{ROOT}/tests/data/objects/bad_numeric.xml"), "--object",
        "must hold one finite number > 0"),
    Bad("grip", (*G, "--object", "{tmp}/missing.xml"), "--object", "cannot read it"),
    Bad("grip", (*G, "--object", "{ROOT}/tests/data/objects/foam_block.xml", "--change-to",
                 "soft", "--change-at", "1"), "--change-to", "is a user object"),
    Bad("grip", (*G, "--object", "{ROOT}/tests/data/objects/foam_block.xml", "--fault",
                 "stiffness:object:size=900"), "--fault", "a stiffness change needs"),
    Bad("grip", ("--out", "{file}/out", "--no-video"), "--out", "cannot write to"),
    Bad("grip", (*G, "--summary", "{file}/s.json"), "--summary", "cannot write to"),
    # --- study.py ------------------------------------------------------------------------
    Bad("study", (*T, "--bogus"), "--bogus", "unrecognized arguments"),
    Bad("study", (*T, "--seeds", "-1"), "--seeds", "must be >= 0, got -1"),
    Bad("study", (*T, "--seeds", "x"), "--seeds", "invalid _count value: 'x'"),
    Bad("study", (*T, "--first-seed", "-2"), "--first-seed", "must be >= 0"),
    Bad("study", (*T, "--iterations", "x"), "--iterations", "invalid int value: 'x'"),
    Bad("study", (*T, "--workers", "x"), "--workers", "invalid int value: 'x'"),
    Bad("study", (*S, "--suite", "benchmrk"), "suite", "did you mean 'benchmark'"),
    Bad("study", (*S, "--suite", "quick", "--docs", "{tmp}/d.md"), "--docs",
        "has no docs page"),
    Bad("study", (*T, "--scenarios", "nominal,hardd"), "scenario", "did you mean 'hard'"),
    Bad("study", (*T, "--controllers", "hybrd"), "controller", "did you mean 'hybrid'"),
    Bad("study", (*S, "--controllers", "hybrid,{ROOT}/examples/p_law.py:Nope"), "controller",
        "has no class 'Nope'"),
    Bad("study", (*S, "--controllers", "{ROOT}/examples/p_law.py:PLaw", "--mode", "batch"),
        "controller", "needs the law's vector form"),
    Bad("study", (*T, "--tuners", "pso,cmaes"), "tuner", "unknown tuner 'cmaes'"),
    Bad("study", (*S, "--plant", "paper"), "plant", "the paper plant runs in the paper's "
        "reproduction"),
    Bad("study", (*T, "--scenarios", ""), "scenarios", "empty grid: grid 1 has no scenarios"),
    Bad("study", (*T, "--controllers", ","), "controllers", "has no controllers"),
    Bad("study", (*T, "--seeds", "0"), "seeds", "empty grid: grid 1 has no seeds"),
    Bad("study", (*T, "--tuners", ""), "tuners", "has tuned controllers but no tuners"),
    Bad("study", (*T, "--iterations", "0"), "iterations", "must be an int >= 1, got 0"),
    Bad("study", (*T, "--particles", "0"), "particles", "must be an int >= 1, got 0"),
    Bad("study", (*S, "--plant", "bogus"), "plant", "unknown plant 'bogus'"),
    Bad("study", (*T, "--mode", "bach"), "mode", "did you mean 'batch'"),
    Bad("study", (*T, "--tuners", "de", "--particles", "3"), "particles",
        "the de tuner needs particles >= 4"),
    Bad("study", (*T, "--tuners", "cma", "--particles", "1"), "particles",
        "the cma tuner needs particles >= 2"),
    Bad("study", (*T, "--scenarios", "nominal-sensors"), "plant",
        "the toy plant has no sensor model and no faults"),
    Bad("study", (*S, "--mode", "batch", "--scenarios", "nominal-spike"), "batch",
        "faults are injected online only"),
    Bad("study", (*S, "--plant", "{tmp}/missing.toml"), "plant file", "cannot read it"),
    Bad("study", (*S, "--plant", "{bad_plant}"), "plant file", "bogus"),
    Bad("study", (*T, "--backend", "rya"), "backend", "did you mean 'ray'"),
    Bad("study", (*T, "--workers", "0"), "workers", "must be an int >= 1, got 0"),
    Bad("study", (*T, "--address", "127.0.0.1:1"), "address",
        "an address is for the ray backend"),
    Bad("study", (*T, "--backend", "ray", "--address", "127.0.0.1:1"), "Ray cluster",
        "cannot reach the Ray cluster at '127.0.0.1:1'"),
    Bad("study", (*T, "--backend", "ray"), "ray backend", "needs Ray", setup="no-ray"),
    Bad("study", ("--plant", "toy", "--out", "{file}/out"), "results folder", "cannot write"),
    Bad("study", (*T, "--report-only"), "--report-only", "runs have no result"),
    # --- study.py: a plant file's own objects as scenarios ---------------------------------
    Bad("study", (*T, "--scenarios", "{ROOT}/examples/gearmotor.toml:foam"), "scenario",
        "a plant file's object is for the MuJoCo plant, not the toy plant"),
    Bad("study", (*S, "--scenarios", "{ROOT}/examples/gearmotor.toml:foam", "--plant",
                  "{ROOT}/examples/paper.toml"), "scenario", "the grid's plant file is"),
    Bad("study", (*S, "--scenarios", "{ROOT}/examples/gearmotor.toml:bogus"), "scenario",
        "unknown object of"),
    # --- realism.py ----------------------------------------------------------------------
    Bad("realism", (*R, "--bogus"), "--bogus", "unrecognized arguments"),
    Bad("realism", (*R, "--seeds", "0"), "--seeds", "expected an integer >= 1, got 0"),
    Bad("realism", (*R, "--particles", "x"), "--particles", "expected an integer >= 1"),
    Bad("realism", (*R, "--workers", "0"), "--workers", "expected an integer >= 1"),
    Bad("realism", (*R, "--backend", "rya"), "backend", "did you mean 'ray'"),
    Bad("realism", (*R, "--address", "127.0.0.1:1"), "address",
        "an address is for the ray backend"),
    Bad("realism", (*R, "--backend", "ray", "--address", "127.0.0.1:1"), "Ray cluster",
        "cannot reach"),
    Bad("realism", ("--quick", "--out", "{file}/out"), "results folder", "cannot write"),
    Bad("realism", (*R, "--report-only"), "--report-only", "runs have no result"),
    # --- reproduce_paper.py --------------------------------------------------------------
    Bad("reproduce_paper", (*Q, "--bogus"), "--bogus", "unrecognized arguments"),
    Bad("reproduce_paper", (*Q, "--seeds", "0"), "--seeds", "expected an integer >= 1"),
    Bad("reproduce_paper", (*Q, "--processes", "0"), "--processes", "expected an integer >= 1"),
    Bad("reproduce_paper", (*Q, "--backend", "rya"), "--backend", "invalid choice: 'rya'"),
    Bad("reproduce_paper", (*Q, "--address", "127.0.0.1:1"), "address",
        "an address is for the ray backend"),
    Bad("reproduce_paper", (*Q, "--backend", "ray", "--address", "127.0.0.1:1"),
        "Ray cluster", "cannot reach"),
    Bad("reproduce_paper", ("--quick", "--runs", "{file}/runs"), "results folder",
        "cannot write"),
    Bad("reproduce_paper", ("--report-only", "{tmp}/missing.json"), "--report-only",
        "cannot read"),
    Bad("reproduce_paper", ("--report-only", "{not_json}"), "--report-only",
        "is not a --results file"),
    # --- record.py -----------------------------------------------------------------------
    Bad("record", (), "LOG.csv", "the following arguments are required: LOG.csv"),
    Bad("record", ("{tmp}/log.csv", "--bogus"), "--bogus", "unrecognized arguments"),
    Bad("record", ("{tmp}/log.csv", "--seed", "-1"), "--seed", "expected an integer >= 0"),
    Bad("record", ("{tmp}/log.csv", "--plant", "{tmp}/missing.toml"), "--plant",
        "cannot read it"),
    Bad("record", ("{tmp}/log.csv", "--plant", "{sensors_plant}"), "--plant",
        "sets [sensors]; the log's noise is --noise's"),
    Bad("record", ("{tmp}/log.csv", "--object", "sponge"), "--object",
        "unknown spring object 'sponge'"),
    Bad("record", ("{file}/log.csv",), "LOG.csv", "cannot write to"),
    Bad("record", ("{tmp}/log.csv", "--plant", "{bad_servo}"), "--plant",
        "servo: a bandwidth of 5000 rad/s is more than the 1000 Hz control rate supports"),
    # --- identify.py ---------------------------------------------------------------------
    Bad("identify", (), "LOG.csv", "the following arguments are required: LOG.csv"),
    Bad("identify", ("{log}", "--bogus"), "--bogus", "unrecognized arguments"),
    Bad("identify", ("{log}", "--moving-mass", "x"), "--moving-mass",
        "expected a number of kg, got 'x'"),
    Bad("identify", ("{log}", "--pad-mass", "0"), "--pad-mass", "expected a number of kg > 0"),
    Bad("identify", ("{log}", "--max-compression", "-1"), "--max-compression",
        "expected a number of m > 0"),
    Bad("identify", ("{log}", "--plant", "{tmp}/missing.toml"), "--plant", "cannot read it"),
    Bad("identify", ("{tmp}/missing.csv",), "log", "cannot read it"),
    Bad("identify", ("{not_log}",), "log", "missing columns"),
    Bad("identify", ("{log}", "--fix", "bogus=1"), "--fix", "unknown motor key 'bogus'"),
    Bad("identify", ("{log}", "--fix", "rotor_inertia=abc"), "--fix", "rotor_inertia"),
    Bad("identify", ("{log}", "--km-equals-kb", "--fix", "torque_constant=0.1 N*m/A"), "--fix",
        "torque_constant with --km-equals-kb: give one"),
    Bad("identify", ("{log}", "--out", "{file}/plant.toml"), "--out", "cannot write to"),
    Bad("identify", ("{log}", "--figure", "{file}/fit.png"), "--figure", "cannot write to"),
    # --- rig.py (pso_mujoco.rigcli) ------------------------------------------------------
    Bad("rig", ("tune", "--out", "{tmp}/out"), "--port", "or --virtual"),
    Bad("rig", ("--virtual", "--bogus", "flash-info"), "--bogus", "unrecognized arguments"),
    Bad("rig", ("--virtual",), "COMMAND", "the following arguments are required: COMMAND"),
    # --- plant.py ---------------------------------------------------------------------------
    Bad("plant", ("bogus",), "command", "invalid choice: 'bogus'"),
    Bad("plant", ("check", "{tmp}/missing.toml"), "FILE", "cannot read it"),
    Bad("plant", ("check", "{bad_servo}"), "FILE",
        "servo: a bandwidth of 5000 rad/s is more than the 1000 Hz control rate supports"),
    Bad("plant", ("export", "{ROOT}/examples/paper.toml", "--object", "bogus", "--out",
                  "{tmp}/out"), "--object", "unknown object 'bogus'"),
    Bad("plant", ("export", "{ROOT}/examples/paper.toml", "--object", "soft", "--out",
                  "{file}/out"), "--out", "cannot write to"),
    # --- contact_band.py --------------------------------------------------------------------
    Bad("contact_band", ("--objects", "bogus"), "--objects", "invalid choice: 'bogus'"),
    Bad("contact_band", ("--frequencies", "-1"), "--frequencies", "a frequency must be in"),
    Bad("contact_band", ("--current-update", "x"), "--current-update", "invalid choice: 'x'"),
    # --- firmware.py ------------------------------------------------------------------------
    Bad("firmware", ("--target", "m9"), "--target", "invalid choice: 'm9'"),
    Bad("firmware", ("--out", "{file}"), "--out", "is not a folder"),
    Bad("firmware", (), "firmware tools", "arm-none-eabi-gcc is missing", setup="no-fw-tools"),
    Bad("rig", ("--virtual", "tnue"), "COMMAND", "invalid choice: 'tnue'"),
    Bad("rig", ("--virtual", "--port", "/dev/ttyACM9", "flash-info"), "--port",
        "not allowed with argument --virtual"),
    Bad("rig", ("--port", "{tmp}/no-such-port", "flash-info"), "--port",
        "cannot open the rig's port"),
    Bad("rig", ("--port", "{tmp}/no-such-port", "tune", "--link-fault", "corrupt:0.1",
                "--out", "{tmp}/out"), "--link-fault", "the virtual rig's only"),
    Bad("rig", ("--port", "{tmp}/no-such-port", "--realtime", "flash-info"), "--realtime",
        "the virtual rig's only"),
    Bad("rig", ("--virtual", "--link-fault", "bogus:1", "flash-info"), "--link-fault",
        "is not corrupt:SHARE"),
    Bad("rig", ("--virtual", "--object", "sofft", "flash-info"), "--object",
        "did you mean 'soft'?"),
    Bad("rig", ("--virtual", "tune", "--out", "{tmp}/out", "--iterations", "0"), "--iterations",
        "expected an integer >= 1, got 0"),
    Bad("rig", ("--virtual", "tune", "--out", "{tmp}/out", "--force", "0"), "--force",
        "expected a force > 0 N"),
    Bad("rig", ("--virtual", "tune", "--out", "{tmp}/out", "--controller", "fixed"),
        "--controller", "unknown controller 'fixed'"),
    Bad("rig", ("--virtual", "tune", "--out", "{file}/out"), "--out", "cannot write to"),
    Bad("rig", ("--virtual", "tune", "--out", "{tmp}/out", "--summary", "{file}/s.json"),
        "--summary", "cannot write to"),
    Bad("rig", ("--virtual", "grip"), "--impedance", "one of the arguments --impedance --from"),
    Bad("rig", ("--virtual", "grip", "--impedance", "1", "-2", "3"), "--impedance",
        "must be finite and > 0"),
    Bad("rig", ("--virtual", "grip", "--impedance", "1", "1", "1", "--hold", "0"), "--hold",
        "expected a time > 0 s"),
    Bad("rig", ("--virtual", "grip", "--from", "{tmp}/missing.json"), "--from", "cannot read"),
    Bad("rig", ("--virtual", "grip", "--from", "{not_json}"), "--from", "is not a summary"),
    Bad("rig", ("--virtual", "grip", "--from", "{bad_summary}"), "--from",
        "best m, b, k must be finite and > 0"),
    Bad("rig", ("--virtual", "grip", "--impedance", "1", "1", "1", "--csv", "{file}/t.csv"),
        "--csv", "cannot write to"),
    Bad("rig", ("--virtual", "record", "{tmp}/out/log.csv", "--sample-period", "0"),
        "--sample-period", "expected 0 < s <= 0.01"),
    Bad("rig", ("--virtual", "record", "{file}/log.csv"), "LOG.csv", "cannot write to"),
    # --- bench.py, reference_optimum.py (argparse only) ----------------------------------
    Bad("bench", ("--bogus",), "--bogus", "unrecognized arguments"),
    Bad("bench", ("--out",), "--out", "expected one argument"),
    Bad("reference_optimum", ("--seed", "x"), "--seed", "invalid int value: 'x'"),
    Bad("reference_optimum", ("--bogus",), "--bogus", "unrecognized arguments"),
    # --- pso-mujoco: the subcommand (the rest of the line is the tool's, rows above) ------
    Bad("pso-mujoco", ("grp", "--object", "soft"), "command 'grp'", "did you mean 'grip'?"),
    Bad("pso-mujoco", (), "command", "give a command: one of grip, study"),
    Bad("pso-mujoco", ("--object", "soft"), "--object", "give a command first"),
    Bad("pso-mujoco", ("study", *S), "'study'", "runs the repository's scripts/study.py",
        setup="no-repo"),
]

#: Rejection sites no command line reaches, by key (:func:`rejection_sites`), and why.
UNREACHABLE = {
    'pso_mujoco/rigcli.py:main: UsageError: str(error)':
        "rig.py's argparse types check every field JobConfig checks (object, force, "
        'iterations, particles, seed, controller) before it is made',
    'pso_mujoco/rigcli.py:main: print: …: error: … #2':
        "not bad input: a rig's refusal or a dead link mid-run, exit 1 "
        '(tests/test_rig.py: a dead link)',
    'pso_mujoco/studies/grid.py:Study.runs: '
    'StudyError: empty grid: study … has no grids':
        "the study scripts always build one grid (or take a suite's)",
    'pso_mujoco/studies/grid.py:Study.runs: '
    'StudyError: empty grid: study … has no runs':
        'a checked grid with scenarios, controllers, tuners and seeds has runs',
    'pso_mujoco/studies/grid.py:_check_grid: '
    'StudyError: …: seeds must be ints >= 0, got …':
        "study.py's seeds are range(--first-seed, ...), both checked >= 0 by argparse",
    'pso_mujoco/studies/grid.py:_check_grid: '
    'StudyError: …: a plant file is for the MuJoCo plant,':
        'study.py gives a plant file only with the mujoco plant',
    'pso_mujoco/studies/grid.py:_check_grid: '
    'StudyError: …: scenario … cannot change the sponge':
        'no scenario of the suite changes the sponge',
    'pso_mujoco/studies/engine.py:_init_ray: '
    'StudyError: cannot start Ray…: …':
        "Ray failing to start once its address answered: the machine's Ray, not the arguments "
        '(issue 19 part 3 tests Ray)',
    'pso_mujoco/studies/engine.py:_check_address: '
    'StudyError: cannot reach the Ray cluster at …: what':
        'needs a listener on the address that is not Ray: '
        'tests/test_signals.py::test_an_unreachable_ray_cluster_is_one_line_and_exit_2 '
        'starts one and checks the line and the exit 2',
    'pso_mujoco/studies/realism.py:Variant.__post_init__: '
    'StudyError: variant …: … objects but … baseline obje':
        "the variants are the study's own (examples/realism/), not arguments",
    'pso_mujoco/studies/realism.py:Variant.text: '
    'StudyError: variant …: cannot read the plant file …:':
        "the variants' plant files are the repository's",
    'pso_mujoco/studies/realism.py:RealismStudy.runs: '
    'StudyError: empty grid: study … has no variants':
        'realism.py always runs every variant',
    'pso_mujoco/studies/realism.py:RealismStudy.runs: '
    'StudyError: empty grid: study … has no seeds':
        "realism.py's --seeds is checked >= 1 by argparse",
    'pso_mujoco/studies/realism.py:RealismStudy.runs: '
    'StudyError: … must be an int >= 1, got …':
        "realism.py's --iterations and --particles are checked >= 1 by argparse",
    'pso_mujoco/studies/realism.py:RealismStudy.runs: '
    'StudyError: str(error)':
        "the variants' objects and scenarios are the study's own",
    'pso_mujoco/studies/realism.py:RealismStudy.runs: '
    "StudyError: _unknown_name_message(f'object of varian":
        "the variants' objects are the study's own",
    'pso_mujoco/studies/realism.py:markdown: '
    'StudyError: … of … realism runs failed (first: …: …)':
        'not bad input: raised after the runs, when some failed',
    'pso_mujoco/studies/reproduction_study.py:results_of: '
    'StudyError: … of … reproduction runs failed (first:':
        'not bad input: raised after the runs, when some failed',
}


# --- running one row ---------------------------------------------------------------------
_MODULES: dict[str, object] = {}


def _script(name: str):
    """scripts/NAME.py as a module (loaded once)."""
    if name in MODULES:
        return importlib.import_module(MODULES[name])
    if name not in _MODULES:
        spec = importlib.util.spec_from_file_location(f"_bad_input_{name}",
                                                      SCRIPTS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _MODULES[name] = module
    return _MODULES[name]


MOTOR_DRIVE = (ROOT / "examples" / "paper.toml").read_text()


def _files(tmp: Path) -> dict[str, str]:
    """What the rows' argv name: a plain file to put paths under (unwritable), plant files
    that each break one rule, a log identify.py reads, files that are not what they claim."""
    tmp.mkdir(parents=True, exist_ok=True)
    files = {"tmp": str(tmp), "ROOT": str(ROOT)}

    def write(name: str, text: str) -> None:
        (tmp / name).write_text(text)
        files[name.split(".")[0]] = str(tmp / name)

    write("file", "a file, not a folder")
    write("bad_plant.toml", MOTOR_DRIVE + "\n[bogus]\nx = 1\n")
    write("bad_servo.toml", MOTOR_DRIVE + '\n[servo]\nbandwidth = "5000 rad/s"\n')
    write("sensors_plant.toml", MOTOR_DRIVE + '\n[sensors]\nforce_noise = "0.03 N"\n')
    heating = (ROOT / "examples" / "realism" / "heating.toml").read_text()
    assert heating.rstrip().splitlines()[-1].startswith("supply_voltage"), "[drive] is last"
    write("limit_heating.toml", heating + 'current_limit = "5 A"\n')
    write("not_json.json", "{ not json")
    write("bad_summary.json", '{"best": {"m": 0.01, "b": -1.0, "k": 5.4}}')
    write("not_log.csv", "a,b\n1,2\n")
    rows = "\n".join(f"{k * 5e-4!r},1.0,0.1,{k * 1e-3!r},0.0" for k in range(400))
    write("log.csv", "time_s,voltage_V,current_A,angle_rad,force_N\n" + rows + "\n")
    return files


class ReachedTheRun(AssertionError):
    """A bad command line got past every check (a check is missing)."""


def _tripwire(*_args, **_kwargs):
    raise ReachedTheRun("the bad input was not rejected: the run started")


@contextlib.contextmanager
def _prepared(case: Bad, monkeypatch: pytest.MonkeyPatch, tmp: Path):
    """The row's files, setup and tripwires; yields its argv."""
    import pso_mujoco.evaluate.recording
    import pso_mujoco.job
    import pso_mujoco.model.identify
    import pso_mujoco.studies.engine

    files = _files(tmp)
    module = _script(case.script)
    for target, name in ((pso_mujoco.job, "run_job"), (pso_mujoco.job, "run_compare"),
                         (pso_mujoco.studies.engine, "sweep"),
                         (pso_mujoco.evaluate.recording, "Plant"),  # after the servo's check
                         (pso_mujoco.model.identify, "fit")):
        monkeypatch.setattr(target, name, _tripwire)
    # bench.py, reference_optimum.py, firmware.py, plant.py
    for name in ("run", "differential_evolution", "report"):
        if hasattr(module, name):
            monkeypatch.setattr(module, name, _tripwire)
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL") or "egl")
    if case.setup == "gl=bogus":
        monkeypatch.setenv("MUJOCO_GL", "bogus")
    elif case.setup == "no-gl":
        import pso_mujoco.render

        monkeypatch.delenv("MUJOCO_GL")
        monkeypatch.setattr(pso_mujoco.render, "probe_gl_backend",
                            lambda name, **_: f"{name} is missing")
    elif case.setup == "no-fw-tools":
        import pso_mujoco.firmware.cross

        monkeypatch.setattr(pso_mujoco.firmware.cross, "missing_tools",
                            lambda: "arm-none-eabi-gcc is missing")
    elif case.setup == "no-repo":  # pso-mujoco from a wheel: no scripts/ beside it
        monkeypatch.setattr(module, "repository", lambda: None)
    elif case.setup == "no-ray":
        monkeypatch.setitem(sys.modules, "ray", None)  # import ray: ImportError
    else:
        assert not case.setup, case.setup
    yield [arg.format(**files) for arg in case.argv]


def _run(case: Bad, argv: list[str]) -> tuple[object, str]:
    """(exit code, stderr) of the row's main."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = _script(case.script).main(argv)
        except SystemExit as stop:
            code = stop.code
    return code, err.getvalue()


def _written(tmp: Path) -> list[str]:
    """Files the row left where its outputs go."""
    return [str(p) for folder in ("out", "runs") for p in (tmp / folder).rglob("*")
            if p.is_file()]


@pytest.mark.parametrize("case", TABLE, ids=[case.id for case in TABLE])
def test_bad_input_is_one_line_naming_the_argument_and_exit_2(case, monkeypatch, tmp_path):
    with _prepared(case, monkeypatch, tmp_path) as argv:
        code, err = _run(case, argv)
    prog = PROGS[case.script]
    assert "Traceback" not in err, err
    assert err.count("\n") == 1 and err.endswith("\n"), f"not one line: {err!r}"
    assert err.startswith(f"{prog}: error: "), err
    assert case.names in err, f"does not name {case.names!r}: {err!r}"
    assert case.says in err, err
    assert code == 2, (code, err)
    assert not _written(tmp_path), "nothing written"


def test_the_table_has_a_row_for_every_command_line():
    assert {case.script for case in TABLE} == set(PROGS)
    assert {path.stem for path in SCRIPTS.glob("*.py")} | set(MODULES) == set(PROGS)
    assert len({case.id for case in TABLE}) == len(TABLE), "no row twice"


# --- the sites -----------------------------------------------------------------------------
SITE_FILES = (ROOT / "pso_mujoco" / "cli.py", ROOT / "pso_mujoco" / "cliargs.py",
              ROOT / "pso_mujoco" / "rigcli.py", ROOT / "pso_mujoco" / "commands.py",
              *sorted(SCRIPTS.glob("*.py")), ROOT / "pso_mujoco" / "studies" / "engine.py",
              ROOT / "pso_mujoco" / "studies" / "grid.py",
              ROOT / "pso_mujoco" / "studies" / "run.py",
              ROOT / "pso_mujoco" / "studies" / "realism.py",
              ROOT / "pso_mujoco" / "studies" / "reproduction_study.py")
REJECTIONS = {"UsageError", "ArgumentTypeError", "StudyError"}


@dataclass(frozen=True)
class Site:
    path: Path
    first: int  # the statement's lines
    last: int
    key: str  # path:function: what it raises or calls: its message's start


def _is_site(node: ast.AST) -> bool:
    if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
        func = node.exc.func
        name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", "")
        if name in REJECTIONS:
            return True
        return name == "SystemExit" and [ast.unparse(a) for a in node.exc.args] == ["2"]
    if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call):
        func = node.value.func
        if isinstance(func, ast.Attribute) and func.attr == "error" and isinstance(
                func.value, ast.Name):
            return True  # parser.error(...)
        if isinstance(func, ast.Name) and func.id == "print" and node.value.args:
            return ": error:" in ast.unparse(node.value.args[0])
    return False


def _said(node: ast.AST) -> str:
    """What a site says, for its key: the literal text of its message ({...} as "…"), or
    its expression (``str(error)``), at most 40 characters."""
    call = node.exc if isinstance(node, ast.Raise) else node.value
    if not call.args:
        return ast.unparse(call)
    first = call.args[0]
    if isinstance(first, ast.JoinedStr):
        text = "".join(part.value if isinstance(part, ast.Constant) else "…"
                       for part in first.values)
    elif isinstance(first, ast.Constant) and isinstance(first.value, str):
        text = first.value
    else:
        text = ast.unparse(first)
    name = call.func.id if isinstance(call.func, ast.Name) else call.func.attr
    return f"{name}: {text[:40].rstrip()}"


def rejection_sites() -> list[Site]:
    sites: list[Site] = []
    for path in SITE_FILES:
        rel = path.relative_to(ROOT).as_posix()
        seen: dict[str, int] = {}

        def visit(node: ast.AST, scope: tuple[str, ...], rel=rel, seen=seen,
                  path=path) -> None:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                scope = (*scope, node.name)
            if _is_site(node):
                key = f"{rel}:{'.'.join(scope)}: {_said(node)}"
                seen[key] = seen.get(key, 0) + 1
                if seen[key] > 1:
                    key = f"{key} #{seen[key]}"
                sites.append(Site(path, node.lineno, node.end_lineno, key))
            for child in ast.iter_child_nodes(node):
                visit(child, scope)

        visit(ast.parse(path.read_text(), filename=str(path)), ())
    return sites


def _traced(run) -> set[tuple[str, int]]:
    """(file, line) of every line of the site files that ``run()`` executed."""
    files = {os.path.realpath(p) for p in SITE_FILES}
    hits: set[tuple[str, int]] = set()
    known: dict[str, str | None] = {}

    def local(frame, event, _arg):
        if event == "line":
            hits.add((known[frame.f_code.co_filename], frame.f_lineno))
        return local

    def calls(frame, _event, _arg):
        name = frame.f_code.co_filename
        if name not in known:
            real = os.path.realpath(name)
            known[name] = real if real in files else None
        return local if known[name] else None

    previous = sys.gettrace()
    sys.settrace(calls)
    try:
        run()
    finally:
        sys.settrace(previous)
    return hits


def test_the_sites_are_found():
    """The scan sees the kinds of site it claims to (and only statements)."""
    keys = [site.key for site in rejection_sites()]
    assert len(keys) == len(set(keys)) > 60
    for fragment in ("pso_mujoco/cli.py:parse: UsageError: argument --compare: the def",
                     "pso_mujoco/cliargs.py:_int_at_least: ArgumentTypeError: expected an",
                     "pso_mujoco/cliargs.py:ExitParser.error: SystemExit: 2",
                     "scripts/study.py:_main: print: …: error: …",
                     "scripts/reproduce_paper.py:_saved: error: argument --report-only",
                     "pso_mujoco/studies/engine.py:check_backend: StudyError: "):
        assert any(key.startswith(fragment) for key in keys), fragment


def test_every_rejection_site_is_in_the_bad_input_table(tmp_path):
    sites = rejection_sites()
    hits: set[tuple[str, int]] = set()
    failures = []
    for index, case in enumerate(TABLE):
        with pytest.MonkeyPatch.context() as monkeypatch, _prepared(
                case, monkeypatch, tmp_path / f"row{index}") as argv:
            hit = _traced(lambda case=case, argv=argv: failures.append(_run(case, argv)[0]))
        hits |= hit
    assert failures == [2] * len(TABLE), "every row exits 2 (the table's own test says why)"

    def reached(site: Site) -> bool:
        real = os.path.realpath(site.path)
        return any((real, line) in hits for line in range(site.first, site.last + 1))

    keys = {site.key for site in sites}
    missing = [site.key for site in sites if not reached(site) and site.key not in UNREACHABLE]
    assert not missing, "rejection sites no row of TABLE reaches (add a row, or say in " \
        f"UNREACHABLE why no command line can): {missing}"
    stale = [key for key in UNREACHABLE if key not in keys]
    assert not stale, f"UNREACHABLE names sites that are gone: {stale}"
    reachable = [site.key for site in sites if site.key in UNREACHABLE and reached(site)]
    assert not reachable, f"UNREACHABLE sites that a row reaches: {reachable}"


# --- the real processes ----------------------------------------------------------------------
def test_each_command_line_exits_2_with_one_line_as_a_process(tmp_path):
    """In-process main() aside: the scripts' __main__ turns the rejection into exit 2
    (pso-mujoco's: python -m pso_mujoco.commands, as its console script runs main())."""
    rows = {"grip.py": ["--force", "0", "--no-video", "--out", str(tmp_path / "g")],
            "study.py": ["--plant", "toy", "--seeds", "0", "--out", str(tmp_path / "s")],
            "realism.py": ["--seeds", "0"],
            "reproduce_paper.py": ["--processes", "0"],
            "record.py": [str(tmp_path / "log.csv"), "--object", "sponge"],
            "identify.py": [str(tmp_path / "missing.csv")],
            "bench.py": ["--bogus"], "reference_optimum.py": ["--bogus"],
            "rig.py": ["tune"], "plant.py": ["bogus"], "firmware.py": ["--target", "m9"],
            "contact_band.py": ["--objects", "bogus"], "pso-mujoco": ["grp"]}
    assert set(rows) == set(PROGS.values())
    where = {name: (["-m", MODULES[name]] if name in MODULES else [str(SCRIPTS / name)])
             for name in rows}
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL") or "egl"}
    started = {name: subprocess.Popen([sys.executable, *where[name], *argv],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                      text=True, env=env, cwd=tmp_path)
               for name, argv in rows.items()}
    for name, process in started.items():
        _, err = process.communicate(timeout=120)
        assert process.returncode == 2, (name, err)
        assert err.count("\n") == 1 and err.startswith(f"{name}: error: "), (name, err)
    assert [p.name for p in tmp_path.iterdir()] == [], "nothing written"
