"""The controllers a study compares: the job's presets and the baselines.

The job's :data:`pso_mujoco.control.CONTROLLERS` (hybrid, impedance, fixed) are
impedance-only: the job's summary, ``--impedance M B K`` and the figure read (m, b, k).
The study layer adds the baselines of :mod:`pso_mujoco.control.baselines` here instead:

==============  ==============================================================================
name            what
==============  ==============================================================================
hybrid          bang-bang + the tuned impedance (the paper)
impedance       the tuned impedance without bang-bang
fixed           the hybrid with given (m, b, k) (the nominal optimum), never tuned
pi              bang-bang + a tuned PI force law (kp, ki)
time-optimal    bang-bang + the time-optimal switching reference, its settings given, never
                tuned: the physical floor's witness
==============  ==============================================================================

A controller that is not tuned runs with its ``given`` parameters; a study pairs it with
no tuner (the tuner axis reads "none"). A user's law (a law object, ``FILE.py:Class`` or
``module:Class``: :mod:`pso_mujoco.control.userlaw`) runs wherever a name does, with the
bang-bang envelope, tuned; its run key holds its class, repr and source's hash.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pso_mujoco.control.baselines import TIME_OPTIMAL_DEFAULT, PIForce, TimeOptimal
from pso_mujoco.control.controller import CONTROLLERS as JOB_CONTROLLERS
from pso_mujoco.control.protocol import ControlLaw
from pso_mujoco.control.types import NOMINAL_OPTIMUM, Params
from pso_mujoco.control.userlaw import controller_law, law_identity, law_label
from pso_mujoco.model.params import MotorParams, _unknown_name_message

__all__ = ["CONTROLLERS", "StudyController", "controller", "study_controller"]


@dataclass(frozen=True)
class StudyController:
    """A named controller of a study: a law, the envelope's bang-bang, tuned or given."""

    name: str
    law: ControlLaw
    bang_bang: bool
    tuned: bool
    description: str
    given: Params | None = None  # the parameters of a controller that is not tuned
    # The law on a plant with its own motor (None: ``law`` whatever the motor): the
    # time-optimal reference's feed-forward is the motor's (top speed, pole, holding volts).
    for_motor: Callable[[MotorParams], ControlLaw] | None = None
    # A user's law: its class, repr and source's hash (law_identity), part of the run key
    # (None for the named controllers: their keys as before).
    identity: dict | None = None

    def law_for(self, motor: MotorParams) -> ControlLaw:
        """The law to run on a plant with ``motor`` (``law`` itself on the paper's)."""
        if self.for_motor is None:
            return self.law
        return self.for_motor(motor)

    def __post_init__(self) -> None:
        if not self.tuned and self.given is None:
            raise ValueError(f"controller {self.name!r} is not tuned: give its parameters")

    def as_dict(self) -> dict:
        """What identifies it in a run's key: its law (repr), envelope and parameters."""
        out = {"name": self.name, "law": repr(self.law), "bang_bang": self.bang_bang,
               "tuned": self.tuned,
               "given": None if self.given is None else list(self.given.as_tuple())}
        if self.identity is not None:
            out["identity"] = self.identity
        return out


def _time_optimal(motor: MotorParams) -> ControlLaw:
    return TimeOptimal(motor=motor)


def _registry() -> dict[str, StudyController]:
    job = [StudyController(name=p.name, law=p.law, bang_bang=p.bang_bang, tuned=p.tuned,
                           description=p.description,
                           given=None if p.tuned else NOMINAL_OPTIMUM)
           for p in JOB_CONTROLLERS.values()]
    extra = [
        StudyController(name="pi", law=PIForce(), bang_bang=True, tuned=True,
                        description="bang-bang + a tuned PI force law"),
        StudyController(name="time-optimal", law=TimeOptimal(), bang_bang=True, tuned=False,
                        given=TIME_OPTIMAL_DEFAULT, for_motor=_time_optimal,
                        description="bang-bang + the time-optimal switching reference"),
    ]
    return {c.name: c for c in job + extra}


#: Every controller a study can run, by name, in the natural order.
CONTROLLERS: dict[str, StudyController] = _registry()


def controller(name: str) -> StudyController:
    """The controller called ``name``, with a "did you mean" on a typo."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ValueError(_unknown_name_message("controller", name, CONTROLLERS)) from None


def study_controller(value) -> StudyController:
    """A study's controller: a name of CONTROLLERS (a "did you mean" on a typo), or a
    user's law (an object, ``FILE.py:Class`` or ``module:Class``), bang-bang, tuned."""
    law = controller_law(value)
    if law is None:
        return controller(value)
    label = law_label(law)
    return StudyController(name=label, law=law, bang_bang=True, tuned=True,
                           description=f"bang-bang + the tuned {label}",
                           identity=law_identity(law))
