"""Control laws, the grip cycle, sensor realism and the shared types (pure numpy: no mujoco).

The hybrid controller is :mod:`pso_mujoco.control.controller` (the envelope, its settings
and the named controllers), around a law on the seam of :mod:`pso_mujoco.control.protocol`
(the paper's: :mod:`pso_mujoco.control.impedance`), with the inner position servo of
:mod:`pso_mujoco.control.servo`; their public names are re-exported here. The grip cycle
is :mod:`pso_mujoco.control.cycle`, sensor realism :mod:`pso_mujoco.control.sensors`, and
the types every evaluator produces (:class:`ImpedanceParams`, :class:`CycleResult`,
:class:`Trace`, ...) :mod:`pso_mujoco.control.types`.
"""

from pso_mujoco.control.controller import (
    CONTROLLERS,
    FORCE_RISE_MARGIN,
    GLITCH_HOLD,
    ControllerConfig,
    ControllerPreset,
    HybridForceController,
    ScalarHybridForceController,
    bang_bang,
    force_rise_bound,
    plant_force_rise_bound,
)
from pso_mujoco.control.impedance import (
    FORMS,
    Impedance,
    admittance_step,
    direct_voltage,
)
from pso_mujoco.control.protocol import (
    ControlLaw,
    LawContext,
    ScalarLaw,
    Signals,
    VectorLaw,
)
from pso_mujoco.control.servo import (
    inner_loop_gains,
    servo_gains,
    servo_model,
    servo_voltage,
)

__all__ = [
    "CONTROLLERS",
    "ControlLaw",
    "ControllerConfig",
    "ControllerPreset",
    "FORCE_RISE_MARGIN",
    "FORMS",
    "GLITCH_HOLD",
    "HybridForceController",
    "Impedance",
    "LawContext",
    "ScalarHybridForceController",
    "ScalarLaw",
    "Signals",
    "VectorLaw",
    "admittance_step",
    "bang_bang",
    "direct_voltage",
    "force_rise_bound",
    "inner_loop_gains",
    "plant_force_rise_bound",
    "servo_gains",
    "servo_model",
    "servo_voltage",
]
