"""The one way an evaluator is built: :func:`open_evaluator`.

The job, the study runner and the reproduction each used to build their evaluators (a
:class:`~pso_mujoco.evaluate.batch.BatchEvaluator`, or a MuJoCo plant and an
:class:`~pso_mujoco.evaluate.online.InStepEvaluator` on it, or the paper's
:class:`~pso_mujoco.evaluate.paper.PaperEvaluator`); they now all ask here, by the plant's
name (:data:`~pso_mujoco.evaluate.protocol.PLANTS`: "mujoco" or "paper"; the pure-numpy
"toy" is the studies' own, :mod:`pso_mujoco.studies.toy`) and the mode
(:data:`~pso_mujoco.evaluate.protocol.MODES`). Arguments left at None take each
evaluator's own default. A MuJoCo plant is built with :meth:`Plant.make
<pso_mujoco.model.plant.Plant.make>` from the plant spec's scene options (room for the C
controller unless ``control_code`` is "python"), or taken as given (``plant=``: a job keeps
it for the final grip). Imports mujoco only when a MuJoCo evaluator is built.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from pso_mujoco.evaluate.protocol import MODES, PLANTS, Evaluator
from pso_mujoco.model.params import _unknown_name_message

__all__ = ["open_evaluator"]


@contextlib.contextmanager
def open_evaluator(*, kind: str = "mujoco", mode: str = "online", object=None, spec=None,
                   plant=None, motor: str | None = None, motor_code: str | None = None,
                   **options) -> Iterator[Evaluator]:
    """An entered evaluator on the plant ``kind`` in ``mode``, closed (and a plant it built
    with it) on leaving.

    ``object``: the object (a name, a user MJCF's path or ObjectParams; the paper's plant:
    ObjectParams, its stiffness). ``spec``: a :class:`~pso_mujoco.model.plantfile.PlantSpec`
    (MuJoCo only; None: the paper's plant, as each evaluator reads None). ``plant``: an
    open :class:`~pso_mujoco.model.plant.Plant` to run on (online only). ``motor`` and
    ``motor_code``: the plant's motor backend and code where it builds one. ``options``:
    the evaluator's own keywords (rng, controller, law, cycle, sensors, faults,
    control_code, threads, warm_up, check_every), None ones left out.
    """
    if kind not in PLANTS:
        raise ValueError(_unknown_name_message("plant", kind, PLANTS))
    if mode not in MODES:
        raise ValueError(_unknown_name_message("mode", mode, MODES))
    options = {key: value for key, value in options.items() if value is not None}
    if kind == "paper":
        from pso_mujoco.evaluate.paper import PaperEvaluator
        from pso_mujoco.model.paper_plant import PaperPlant

        if mode != "online" or spec is not None or plant is not None:
            raise ValueError("the paper's plant runs online, on its own transfer function")
        with PaperEvaluator(plant=PaperPlant.make(stiffness=object.stiffness),
                            **options) as evaluator:
            yield evaluator
        return
    if kind != "mujoco":
        raise ValueError(f"the {kind} plant's evaluator is built where it lives "
                         "(pso_mujoco.studies.toy)")
    if mode == "batch":
        from pso_mujoco.evaluate.batch import BatchEvaluator

        with BatchEvaluator(object=object, plant=spec, **options) as evaluator:
            yield evaluator
        return
    from pso_mujoco.evaluate.online import InStepEvaluator
    from pso_mujoco.model.plant import Plant

    with contextlib.ExitStack() as stack:
        if plant is None:
            built = {"motor": motor, "motor_code": motor_code}
            plant = stack.enter_context(Plant.make(
                object=object, **{k: v for k, v in built.items() if v is not None},
                **(spec.scene_options() if spec is not None else {}),
                # room for the C controller's state, unless the Python one is chosen
                **({"userdata": 0} if options.get("control_code") == "python" else {})))
        yield stack.enter_context(InStepEvaluator(plant=plant, **options))
