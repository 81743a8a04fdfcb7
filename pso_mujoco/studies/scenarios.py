"""The scenario suite: named, frozen definitions of what a study's runs grip.

A :class:`Scenario` is an object (a built-in one), optionally a change to another spring
object mid-run, the sensors (ideal or the realistic model) and faults
(:meth:`~pso_mujoco.evaluate.faults.Fault.parse` specs). :data:`SCENARIOS` is the suite:

==================  ===========================================================================
name                what
==================  ===========================================================================
soft                the 200 N/m spring pad (the paper's changed environment), ideal sensors
nominal             the 1000 N/m pad (the paper's nominal environment), ideal sensors
hard                the 5000 N/m pad, ideal sensors
sponge              the deformable flexcomp sponge (stiffening), ideal sensors
nominal-to-soft     nominal, then 1000 → 200 N/m mid-run (the paper's change, Fig. 5 and 6)
nominal-to-hard     nominal, then 1000 → 5000 N/m mid-run
nominal-sensors     nominal with the realistic sensors (0.03 N rms load-cell noise, 200 Hz
                    anti-aliasing, 1024-count encoder): ``nominal`` is its ideal twin
nominal-spike       nominal; a 30 N load-cell spike (one sample) 1.2 s into grip cycle 2
nominal-dropout     nominal; the load cell reads nan for 50 ms, 1.2 s into grip cycle 2 (the
                    cycle fails on the non-finite reading and the plant is recovered)
nominal-sag         nominal; the supply sags by 6 V (to 18 V) for the whole run
==================  ===========================================================================

**When the change comes.** ``change_at`` is the share of a tuned run's iterations run on
the first object: the object changes before iteration ``floor(change_at · iterations) + 1``
(1-based; at least 2, so something is learned first). A controller that is not tuned
meets the change after its given cycles, before its measured one (the frozen controller).

**The floor** of a scenario (:meth:`Scenario.floor`) is the speed-limited minimum hold
ISE e0³/(3 K v_max) (:func:`~pso_mujoco.evaluate.metrics.speed_limited_floor`) of the object
the run ends on, at the supply the run ends with (a sag for the whole run lowers v_max and
raises the floor). For the sponge, K is its small-strain stiffness (596 N/m): the sponge
stiffens past it, so its floor is an estimate.

Pure: imports no mujoco.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from pso_mujoco.control.controller import ControllerConfig
from pso_mujoco.control.sensors import SensorModel
from pso_mujoco.evaluate.faults import Fault, check_faults
from pso_mujoco.evaluate.metrics import speed_limited_floor
from pso_mujoco.model.params import (
    DEFAULT_DRIVE,
    OBJECTS,
    TABLE_I,
    DriveParams,
    MotorParams,
    ObjectParams,
    _unknown_name_message,
    check_swap,
    object_params,
)

__all__ = ["SCENARIOS", "Scenario", "plant_scenario", "scenario", "split_plant_scenario"]


@dataclass(frozen=True)
class Scenario:
    """What the runs of a study grip: object, change, sensors and faults (module doc)."""

    name: str
    object: str  # a built-in object (pso_mujoco.model.params.OBJECTS)
    description: str
    change_to: str | None = None  # a spring object swapped in mid-run (None: no change)
    change_at: float = 0.5  # share of the tuning iterations on the first object
    realistic_sensors: bool = False  # SensorModel.realistic() (False: ideal)
    faults: tuple[str, ...] = ()  # Fault.parse specs
    # A plant file's own object (``object`` is then its name; :func:`plant_scenario`): the
    # run grips it on that file's plant. None: ``object`` is a built-in one.
    own_object: ObjectParams | None = None

    def __post_init__(self) -> None:
        if not self.name or not isinstance(self.name, str):
            raise ValueError(f"Scenario.name must be a non-empty string, got {self.name!r}")
        if self.own_object is not None and (self.own_object.name != self.object
                                            or self.change_to is not None):
            raise ValueError(f"Scenario {self.name!r}: own_object must be named as object "
                             f"({self.object!r}), with no change_to")
        first = self.first_object
        if self.change_to is not None:
            check_swap(first, object_params(self.change_to), what=f"scenario {self.name!r}")
        if not (math.isfinite(self.change_at) and 0.0 < self.change_at < 1.0):
            raise ValueError(f"Scenario.change_at must be in (0, 1), got {self.change_at!r}")
        object.__setattr__(self, "faults", tuple(self.faults))
        check_faults(self.fault_list(), object=first,
                     supply_voltage=DEFAULT_DRIVE.supply_voltage)

    # --- what a run needs ---------------------------------------------------------------
    @property
    def first_object(self) -> ObjectParams:
        return self.own_object if self.own_object is not None else object_params(self.object)

    @property
    def final_object(self) -> ObjectParams:
        """The object the run ends on (its final measurement's)."""
        if self.own_object is not None:
            return self.own_object
        return object_params(self.change_to or self.object)

    @property
    def sensors(self) -> SensorModel:
        return SensorModel.realistic() if self.realistic_sensors else SensorModel.ideal()

    def fault_list(self) -> tuple[Fault, ...]:
        return tuple(Fault.parse(spec) for spec in self.faults)

    def change_iteration(self, iterations: int) -> int | None:
        """The 1-based iteration the object changes before (None: no change)."""
        if self.change_to is None:
            return None
        return min(iterations, max(2, math.floor(self.change_at * iterations) + 1))

    def final_supply(self, drive: DriveParams = DEFAULT_DRIVE) -> float:
        """V the drive has at the end of the run: less a sag that lasts the whole run."""
        supply = drive.supply_voltage
        for fault in self.fault_list():
            lasting = fault.duration is None or math.isinf(fault.duration)
            if fault.kind == "sag" and lasting:
                supply -= fault.size
        return supply

    def floor(self, *, drive: DriveParams = DEFAULT_DRIVE, motor: MotorParams = TABLE_I,
              band: float | None = None) -> float:
        """N²·s: the speed-limited floor of the final object at the final supply, with the
        plant's ``motor`` and ``drive`` (a current limit or screw friction only slow the jaw:
        the floor at the no-load speed stays a lower bound there, a looser one)."""
        band = ControllerConfig().error_upper if band is None else band
        supply = self.final_supply(drive)
        jaw_speed = motor.no_load_speed(supply) / drive.gear
        return speed_limited_floor(stiffness=self.final_object.rise_stiffness, band=band,
                                   jaw_speed=jaw_speed)

    def as_dict(self) -> dict:
        """Every field, as plain data (a run's key hashes it)."""
        out = asdict(self)
        out["faults"] = list(self.faults)
        if self.own_object is None:  # a built-in object: the key as before issue 21
            del out["own_object"]
        return out


def _suite() -> dict[str, Scenario]:
    plain = [Scenario(name=name, object=name, description=OBJECTS[name].description)
             for name in ("soft", "nominal", "hard", "sponge", "gel")]
    more = [
        Scenario(name="nominal-to-soft", object="nominal", change_to="soft",
                 description="nominal, then 1000 → 200 N/m mid-run (the paper's change)"),
        Scenario(name="nominal-to-hard", object="nominal", change_to="hard",
                 description="nominal, then 1000 → 5000 N/m mid-run"),
        Scenario(name="nominal-sensors", object="nominal", realistic_sensors=True,
                 description="nominal with the realistic sensors (noise, anti-aliasing, "
                             "encoder counts)"),
        Scenario(name="nominal-spike", object="nominal",
                 faults=("spike:load_cell:cycle=2,at=1.2,size=30",),
                 description="nominal; a 30 N load-cell spike 1.2 s into grip cycle 2"),
        Scenario(name="nominal-dropout", object="nominal",
                 faults=("dropout:load_cell:cycle=2,at=1.2,duration=0.05,mode=nan",),
                 description="nominal; the load cell reads nan for 50 ms in grip cycle 2"),
        Scenario(name="nominal-sag", object="nominal", faults=("sag:supply:size=6",),
                 description="nominal; the supply sags by 6 V (to 18 V) for the whole run"),
    ]
    return {s.name: s for s in plain + more}


#: The suite, by name, in its natural order.
SCENARIOS: dict[str, Scenario] = _suite()


def plant_scenario(path: str, spec, name: str) -> Scenario:
    """The scenario ``PATH:NAME`` of a study: the plant file ``path``'s own object ``name``
    (``spec``: that file's PlantSpec), gripped with no change, ideal sensors, no faults.
    A ValueError with a "did you mean" if the file has no such object."""
    obj = spec.object(name)
    if obj is None:
        raise ValueError(f"scenario {path}:{name}: " + _unknown_name_message(
            f"object of {path}", name, spec.object_names or ("(none: the file has no "
                                                             "[objects.NAME])",)))
    return Scenario(name=f"{path}:{name}", object=name, description=obj.description,
                    own_object=obj)


def split_plant_scenario(name: str) -> tuple[str, str] | None:
    """(path, object) of a scenario written ``FILE.toml:NAME``, else None."""
    path, sep, obj = name.rpartition(":")
    return (path, obj) if sep and path.endswith(".toml") else None


def scenario(name: str) -> Scenario:
    """The scenario called ``name``, with a "did you mean" on a typo."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(_unknown_name_message("scenario", name, SCENARIOS)) from None
