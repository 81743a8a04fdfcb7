"""pso_mujoco: a MuJoCo testbed for the PSO-based adaptive hybrid force controller.

The plant is a lead-screw gripper driven by the PMDC motor of Table I of the
paper (``shared/paper``); see docs/ (the site: mkdocs build) for the physics and the controller.

The top level, ``import pso_mujoco as pm``::

    pm.grip(object="soft", controller="hybrid")   # the main job; or controller=MyLaw()
    pm.load_plant("my_gripper.toml")               # a plant file, as a PlantSpec
    pm.run_study(pm.Study(name=..., grids=(pm.Grid(...),)), out=...)

and the law seam: :class:`Law` and :class:`Param` (a law in a few lines), the protocols
(:class:`ControlLaw`, :class:`ScalarLaw`, :class:`VectorLaw`) and their types
(:class:`ParameterSpace`, :class:`LawContext`, :class:`Signals`, :class:`Impedance`).
Each name is imported on first use: ``import pso_mujoco`` itself loads no numpy or mujoco.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: Each public name and the module it lives in (loaded on first use, PEP 562).
_WHERE = {
    "grip": "pso_mujoco.job",
    "GripResult": "pso_mujoco.job",
    "JobConfig": "pso_mujoco.job",
    "run_job": "pso_mujoco.job",
    "write_outputs": "pso_mujoco.outputs",
    "load_plant": "pso_mujoco.model.plantfile",
    "PlantSpec": "pso_mujoco.model.plantfile",
    "Study": "pso_mujoco.studies.grid",
    "Grid": "pso_mujoco.studies.grid",
    "run_study": "pso_mujoco.studies.engine",
    "Law": "pso_mujoco.control.userlaw",
    "Param": "pso_mujoco.control.userlaw",
    "load_law": "pso_mujoco.control.userlaw",
    "ControlLaw": "pso_mujoco.control.protocol",
    "ScalarLaw": "pso_mujoco.control.protocol",
    "VectorLaw": "pso_mujoco.control.protocol",
    "LawContext": "pso_mujoco.control.protocol",
    "Signals": "pso_mujoco.control.protocol",
    "Impedance": "pso_mujoco.control.impedance",
    "CONTROLLERS": "pso_mujoco.control.controller",
    "ParameterSpace": "pso_mujoco.control.types",
    "ImpedanceParams": "pso_mujoco.control.types",
}

__all__ = ["__version__", *_WHERE]


def __getattr__(name: str):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'pso_mujoco' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once: later lookups do not come here
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
