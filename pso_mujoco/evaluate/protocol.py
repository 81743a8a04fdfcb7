"""The evaluator protocol: what tuners, the job and the studies need of a plant.

An evaluator runs grip cycles (open, close, hold: :mod:`pso_mujoco.control.cycle`) with
given controller parameters and reports each as a
:class:`~pso_mujoco.control.types.CycleResult`. Three implement it here:

* :class:`~pso_mujoco.evaluate.online.InStepEvaluator`: one running MuJoCo plant, the
  controller inside the physics step, the cycles one after another (the paper's
  experiment);
* :class:`~pso_mujoco.evaluate.batch.BatchEvaluator`: one plant copy per entry, all from
  one start state, stepped together by ``mujoco.batch`` (offline studies);
* :class:`~pso_mujoco.evaluate.paper.PaperEvaluator`: the paper's transfer function.

A user's evaluator (a hardware rig, another simulator) plugs in by implementing the
same members; nothing in the tuner, the job or the studies asks which one it has
(``tests/test_protocols.py`` drives a pure-numpy one with the unchanged tuner;
:class:`~pso_mujoco.rig.host.RigEvaluator` runs the cycles on a rig over the rig protocol).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from pso_mujoco.control.controller import ControllerConfig
from pso_mujoco.control.cycle import GripCycle
from pso_mujoco.control.types import CycleResult, ParameterSpace, Params, Recovery, Trace
from pso_mujoco.model.params import ObjectParams

__all__ = ["Evaluator", "MODES", "PLANTS"]

#: The ways a swarm is evaluated (the job's --mode and a study grid's mode): one running
#: plant, or independent copies (mujoco.batch; in a study, each cycle from a held start).
MODES = ("online", "batch")
#: The plants an evaluator runs on, by name (the one registry): the MuJoCo gripper
#: (:mod:`pso_mujoco.evaluate.online`, :mod:`~pso_mujoco.evaluate.batch`), the paper's
#: transfer function (:mod:`pso_mujoco.evaluate.paper`) and the pure-numpy toy
#: (:mod:`pso_mujoco.studies.toy`). A study grid runs on "mujoco" or "toy"; the paper's
#: reproduction compares "paper" with "mujoco".
PLANTS = ("mujoco", "paper", "toy")


@runtime_checkable
class Evaluator(Protocol):
    """Runs grip cycles with given parameters; the tuners' only view of a plant.

    * ``parameters``: the controller's tunable parameters (names, units, bounds, and the
      point type ``run_cycles`` takes);
    * ``cycle`` and ``controller_config``: the grip cycle as run and the controller's
      settings (the error band, the control period), for the measures a study takes;
    * ``run_cycles(params)``: one grip cycle per entry, results in the same order. An
      online evaluator runs them one after another on its running plant; a batch
      evaluator may run them at once, each from its start state;
    * ``set_object(obj)``: grip ``obj`` from the next cycle on (a mid-run environment
      change; raises ValueError for an object the plant cannot swap in);
    * ``time``: seconds of simulation this evaluator has run since it was made, summed
      over its simulations (cycles and recoveries): one meaning for every evaluator;
    * ``recoveries``: the safe recoveries after failed cycles, in order (empty where
      every cycle starts afresh);
    * ``record(capacity)``: record the control ticks of the following cycles into a new
      bounded :class:`~pso_mujoco.control.types.Trace` and return it; ``record(None)``
      stops recording (and returns None).
    """

    parameters: ParameterSpace
    cycle: GripCycle
    controller_config: ControllerConfig

    def run_cycles(self, params: Sequence[Params]) -> list[CycleResult]: ...

    def set_object(self, obj: ObjectParams) -> None: ...

    @property
    def time(self) -> float: ...

    @property
    def recoveries(self) -> list[Recovery]: ...

    def record(self, capacity: int | None) -> Trace | None: ...
