"""The load cell's reading in the controller's band, both jaw-object interfaces (issue 23).

For each object and frequency: the steady sinusoid of the reading under
``4 V + 6 V·sin(2πft)`` in contact (pso_mujoco.model.sweep), against the F/V of docs/physics.md
(amplitude error, phase error) and against the same F/V under implicit Euler's backward
difference, on today's contact ("soft") and on contact="implicit". Prints a Markdown table.

    python scripts/contact_band.py                       # nominal, 10 25 50 Hz
    python scripts/contact_band.py --objects soft nominal hard --frequencies 1 10 25 50
"""

from __future__ import annotations

import math

import numpy as np

from pso_mujoco.cliargs import ExitParser
from pso_mujoco.model.motor import CURRENT_UPDATES
from pso_mujoco.model.params import CONTACT_MODELS, OBJECTS
from pso_mujoco.model.plant import Plant
from pso_mujoco.model.sweep import backward_difference_force, steady_force_response

SPRINGS = [name for name, obj in OBJECTS.items() if obj.kind == "spring"]


def _frequency(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"expected a frequency in Hz, got {text!r}") from None
    if not (math.isfinite(value) and 0 < value <= 200):
        raise ValueError(f"a frequency must be in (0, 200] Hz, got {text!r}")
    return value


def main(argv: list[str] | None = None) -> int:
    parser = ExitParser(prog="contact_band.py", description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=["nominal"], choices=SPRINGS)
    parser.add_argument("--frequencies", nargs="+", default=["10", "25", "50"],
                        help="Hz (default: 10 25 50)")
    parser.add_argument("--contacts", nargs="+", default=list(CONTACT_MODELS),
                        choices=CONTACT_MODELS)
    parser.add_argument("--current-update", default="exact", choices=CURRENT_UPDATES,
                        help="the callback motor's current update (default: exact)")
    args = parser.parse_args(argv)
    try:
        frequencies = [_frequency(text) for text in args.frequencies]
    except ValueError as error:
        parser.error(f"argument --frequencies: {error}")
    print("| object | contact | f (Hz) | amplitude vs F/V | phase vs F/V | "
          "amplitude vs backward difference | phase vs backward difference |")
    print("|---|---|---|---|---|---|---|")
    for obj in args.objects:
        for contact in args.contacts:
            for frequency in frequencies:
                with Plant.make(object=obj, contact=contact,
                                current_update=args.current_update) as plant:
                    response = steady_force_response(plant, frequency)
                    ratio = response.gain / backward_difference_force(plant, frequency)
                print(f"| {obj} | {contact} | {frequency:g} | "
                      f"{100 * response.amplitude_error:+.2f} % | {response.phase_error:+.2f}° | "
                      f"{100 * (abs(ratio) - 1):+.2f} % | "
                      f"{math.degrees(float(np.angle(ratio))):+.2f}° |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
