"""Objects on the tray: cube, cylinder lying on its side, sphere.

Each object is made from (shape, size, mass, friction) as a rigid body with its exact
inertia. Contact geometry is chosen so sliding and rolling on the tray's plane are exact
with point contact (a single box-on-box point contact is unusable: the box sinks and tips):

  * cube: eight small spheres at the corners (four touch the tray; the box slides on them);
  * cylinder (axis along the body x, which starts along the tray x): two spheres of the
    cylinder's radius centred on the axis near the end caps. They touch the plane exactly
    where the cylinder's contact line does, so the body rolls across its axis and slides
    along it, and cannot roll along its axis (that would push one sphere into the plane);
  * sphere: the sphere itself.

Visual geometry is the true shape. The body frame O is at the centre of mass.
"""


import dataclasses as dc
import math

import numpy as np
from pydrake.geometry import AddContactMaterial, Box, Cylinder, ProximityProperties, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, RigidBody, SpatialInertia, UnitInertia

from dart_drake.names import SHAPES


def check_finite(name: str, value) -> None:
    """Raises ValueError if any entry of `value` is not a finite number (the scenario
    reports it as a `ConfigError`)."""
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")


def check_dissipation(name: str, value) -> None:
    """Raises ValueError unless `value` is None (Drake's default) or a finite number >= 0
    (a contact material's Hunt & Crossley dissipation, s/m)."""
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be >= 0 (s/m) or null for Drake's default, "
                         f"got {value!r}")


@dc.dataclass
class ObjectConfig:
    """The object on the tray.

    Attributes:
        shape: "cube" | "cylinder" | "sphere".
        mass: kg, > 0.
        friction: Coulomb coefficient between object and tray, >= 0.
        size: cube edge, or cylinder/sphere radius (m).
        length: cylinder length (m); unused for the other shapes.
        initial_position: p_TO (x, y) at the start, m.
        initial_yaw: rotation of the object about the tray normal at the start, rad.
        corner_sphere_radius: radius of the cube's corner contact spheres, m.
        hunt_crossley_dissipation: s/m, >= 0: the Hunt & Crossley dissipation of the
            object's contact material, which the `lagged` approximation uses; None leaves
            it unset, so Drake's default applies (50 s/m, measured: the same episodes).
            The presets set 0: with 50 the contact braked slides from rest well below mu
            (docs/simulation.md, "Contact dissipation").
    """

    shape: str = "cube"
    mass: float = 1.0
    friction: float = 0.1
    size: float = 0.05
    length: float = 0.05
    initial_position: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    initial_yaw: float = 0.0
    corner_sphere_radius: float = 0.001
    hunt_crossley_dissipation: float | None = None

    def validate(self) -> None:
        """Raises ValueError naming the first bad field."""
        if self.shape not in SHAPES:
            raise ValueError(f"object.shape must be one of {SHAPES}, got {self.shape!r}")
        for name in ("mass", "size", "length", "corner_sphere_radius"):
            value = getattr(self, name)
            check_finite(f"object.{name}", value)
            if value <= 0:
                raise ValueError(f"object.{name} must be > 0, got {value!r}")
        check_finite("object.friction", self.friction)
        if self.friction < 0:
            raise ValueError(f"object.friction must be >= 0, got {self.friction!r}")
        if len(self.initial_position) != 2:
            raise ValueError(
                f"object.initial_position must have 2 entries, got {self.initial_position!r}")
        check_finite("object.initial_position", self.initial_position)
        check_finite("object.initial_yaw", self.initial_yaw)
        check_dissipation("object.hunt_crossley_dissipation", self.hunt_crossley_dissipation)

    def half_height(self) -> float:
        """Height of the CoM above the surface the object rests on (m)."""
        return self.size / 2 if self.shape == "cube" else self.size

    def footprint_half_extents(self) -> tuple[float, float]:
        """Half extents (along tray x, y) of the object's footprint at zero yaw (m)."""
        if self.shape == "cube":
            return self.size / 2, self.size / 2
        if self.shape == "cylinder":
            return self.length / 2, self.size
        return self.size, self.size

    def unit_inertia(self) -> UnitInertia:
        """Unit inertia about the CoM in the body frame O (cylinder axis along O's x)."""
        if self.shape == "cube":
            return UnitInertia.SolidBox(self.size, self.size, self.size)
        if self.shape == "sphere":
            return UnitInertia.SolidSphere(self.size)
        return UnitInertia.SolidCylinder(self.size, self.length, [1.0, 0.0, 0.0])


def AddObject(plant: MultibodyPlant, config: ObjectConfig,
              point_stiffness: float = 2.0e5, relaxation_time: float = 0.01,
              name: str = "object") -> RigidBody:
    """Adds the object (a free body) with its visual and contact geometry to `plant`.

    Args:
        plant: a MultibodyPlant registered with a SceneGraph, not finalized.
        config: the object specification (validated here).
        point_stiffness: point-contact stiffness per contact sphere (N/m).
        relaxation_time: SAP's dissipation time scale (s); unused by the default
            ``lagged`` approximation, which dissipates by Hunt & Crossley's law.
        name: the model instance and body name.

    Returns:
        The object's body.
    """
    config.validate()
    instance: ModelInstanceIndex = plant.AddModelInstance(name)
    inertia = SpatialInertia(config.mass, np.zeros(3), config.unit_inertia())
    body = plant.AddRigidBody(name, instance, inertia)
    props = ProximityProperties()
    AddContactMaterial(dissipation=config.hunt_crossley_dissipation,
                       point_stiffness=point_stiffness,
                       friction=CoulombFriction(config.friction, config.friction),
                       properties=props)
    props.AddProperty("material", "relaxation_time", relaxation_time)
    color = {"cube": [0.1, 0.6, 0.2, 1.0], "cylinder": [0.5, 0.2, 0.6, 1.0],
             "sphere": [0.8, 0.15, 0.15, 1.0]}[config.shape]
    identity = RigidTransform()
    if config.shape == "cube":
        a = config.size
        plant.RegisterVisualGeometry(body, identity, Box(a, a, a), f"{name}_visual", color)
        r = config.corner_sphere_radius
        c = a / 2 - r
        for i, (sx, sy, sz) in enumerate(np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1]))
                                         .reshape(3, -1).T):
            plant.RegisterCollisionGeometry(body, RigidTransform([sx * c, sy * c, sz * c]),
                                            Sphere(r), f"{name}_corner{i}", props)
    elif config.shape == "cylinder":
        r, length = config.size, config.length
        X_OC = RigidTransform(RollPitchYaw(0.0, math.pi / 2, 0.0), np.zeros(3))
        plant.RegisterVisualGeometry(body, X_OC, Cylinder(r, length), f"{name}_visual", color)
        # Two rolling "wheels" on the axis, 90 % of the way to the end caps.
        offset = 0.45 * length
        for i, sx in enumerate((-1.0, 1.0)):
            plant.RegisterCollisionGeometry(body, RigidTransform([sx * offset, 0.0, 0.0]),
                                            Sphere(r), f"{name}_wheel{i}", props)
    else:
        r = config.size
        plant.RegisterVisualGeometry(body, identity, Sphere(r), f"{name}_visual", color)
        plant.RegisterCollisionGeometry(body, identity, Sphere(r), f"{name}_collision", props)
    return body
