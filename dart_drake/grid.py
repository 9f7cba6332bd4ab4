"""The paper's experiment grid: three shapes at their sizes, two masses, three frictions
(18 configurations) and goals drawn on a ring around the tray centre.

Training (`dart_drake.rl.env`), the sweep (`dart_drake.evaluation.sweep`) and a scenario
whose shape changes without a size (`dart_drake.scenario`) all take it from here.
"""

import dataclasses as dc
import math

import numpy as np

from dart_drake.names import SHAPES
from dart_drake.objects import ObjectConfig

#: Each shape's (size, length), m: cube edge 5 cm, cylinder radius 2.5 cm and length 5 cm,
#: sphere radius 2.5 cm (length unused).
SHAPE_SIZES = {"cube": (0.05, 0.05), "cylinder": (0.025, 0.05), "sphere": (0.025, 0.05)}
assert tuple(SHAPE_SIZES) == SHAPES
#: Object masses, kg.
MASSES = (1.0, 2.0)
#: Object-tray friction coefficients.
FRICTIONS = (0.05, 0.1, 0.2)
#: [min, max] distance of a goal from the tray centre, m.
GOAL_RADIUS = (0.08, 0.12)
#: Goals per configuration and seconds per episode of the paper's evaluation (Table II).
GOALS_PER_CONFIGURATION = 20
EPISODE_SECONDS = 20.0


def grid_object(base: ObjectConfig, shape: str, mass: float, friction: float) -> ObjectConfig:
    """A copy of `base` with `shape` at its size (`SHAPE_SIZES`), `mass` and `friction`."""
    size, length = SHAPE_SIZES[shape]
    return dc.replace(base, shape=shape, size=size, length=length, mass=float(mass),
                      friction=float(friction))


def sample_goal(rng: np.random.Generator, radius=GOAL_RADIUS,
                angle_deg: float | None = None) -> list:
    """A goal p_TO at a uniform angle and a radius uniform in `radius` (m): two draws of
    `rng`, angle first. With ``angle_deg`` the goal lies in that direction (deg from +x
    towards +y); the angle is still drawn, so `rng` moves on as it would without."""
    angle = rng.uniform(0.0, 2 * math.pi)
    if angle_deg is not None:
        angle = math.radians(angle_deg)
    r = rng.uniform(*radius)
    return [r * math.cos(angle), r * math.sin(angle)]
