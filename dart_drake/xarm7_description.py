"""The project's own xArm7 description, generated from a parameter table.

The numbers below were read from UFactory's official xArm7 description (xarm_ros2, humble
branch, BSD-3; kinematics ``xarm7_default_kinematics.yaml``, inertials
``xarm7_type7_HT_BR2.yaml``, limits and damping from ``xarm7.urdf.xacro``). This module
holds them as data and writes ``models/xarm7/xarm7.urdf`` (run ``python -m
dart_drake.xarm7_description`` to regenerate; a test checks the committed file is in sync).

Modelling choices (ours):
  * Every joint axis is the child frame's z, as in the official model.
  * The xArm gripper is one rigid lump (``gripper``): the official gripper base link plus
    its six finger/knuckle links at the open configuration (all finger joints at 0),
    combined with the parallel-axis theorem. Total mass 0.75143 kg.
  * Frames on the gripper: ``tcp`` 0.172 m along z (the official tool point) and
    ``grasp`` 0.125 m along z (where the tray edge sits between the fingers).
  * Visual geometry is simple primitives; the arms carry no collision geometry (nothing
    in the scene touches them), which keeps contact queries cheap.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# (name, xyz, rpy) of joint origins, parent -> child; axis is child z.
JOINT_ORIGINS = (
    ("joint1", (0.0, 0.0, 0.267), (0.0, 0.0, 0.0)),
    ("joint2", (0.0, 0.0, 0.0), (-1.5708, 0.0, 0.0)),
    ("joint3", (0.0, -0.293, 0.0), (1.5708, 0.0, 0.0)),
    ("joint4", (0.0525, 0.0, 0.0), (1.5708, 0.0, 0.0)),
    ("joint5", (0.0775, -0.3425, 0.0), (1.5708, 0.0, 0.0)),
    ("joint6", (0.0, 0.0, 0.0), (1.5708, 0.0, 0.0)),
    ("joint7", (0.076, 0.097, 0.0), (-1.5708, 0.0, 0.0)),
)

# Position limits (rad) of the official (unlimited-mode) description.
POSITION_LOWER = (-2 * math.pi, -2.059, -2 * math.pi, -0.19198, -2 * math.pi, -1.69297,
                  -2 * math.pi)
POSITION_UPPER = (2 * math.pi, 2.0944, 2 * math.pi, 3.927, 2 * math.pi, math.pi, 2 * math.pi)
VELOCITY_LIMIT = (3.14,) * 7  # rad/s
EFFORT_LIMIT = (50.0, 50.0, 30.0, 30.0, 30.0, 20.0, 20.0)  # N m
DAMPING = (10.0, 10.0, 5.0, 5.0, 5.0, 2.0, 2.0)  # N m s / rad
# The official model also lists 1 N m Coulomb joint friction; MultibodyPlant does not
# simulate joint friction, so it is not written to the URDF.
FRICTION = (1.0,) * 7  # N m

TCP_OFFSET = 0.172  # m, official tool point along the gripper z axis
GRASP_OFFSET = 0.125  # m, grasped point along the gripper z axis


@dataclass(frozen=True)
class Inertial:
    """Mass (kg), CoM in the link frame (m) and rotational inertia about the CoM (kg m^2)."""

    mass: float
    com: tuple[float, float, float]
    # ixx, iyy, izz, ixy, ixz, iyz
    inertia: tuple[float, float, float, float, float, float]

    def matrix(self) -> np.ndarray:
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


# type7_HT_BR2 inertials (link_base from xarm7.urdf.xacro).
LINK_INERTIALS = {
    "link_base": Inertial(0.88556, (-0.021131, -0.0016302, 0.056488),
                          (0.0030595, 0.0037783, 0.0020125, 0.00012259, -0.00062705,
                           0.00027023)),
    "link1": Inertial(2.382, (-0.0002, 0.02905, -0.01233),
                      (0.0056905, 0.0049566, 0.003316654, -1.579e-05, 5.125e-06,
                       -0.000873378)),
    "link2": Inertial(1.869, (0.00022, -0.12856, 0.01735),
                      (0.0095989, 0.00382472, 0.007565669, 1.541e-06, 5.56e-06,
                       -0.00317156)),
    "link3": Inertial(1.6383, (0.0466, -0.02463, -0.00768),
                      (0.00310955, 0.00264483, 0.0026624, 0.00030837, -0.00058453,
                       0.000338893)),
    "link4": Inertial(1.7269, (0.07047, -0.11575, 0.012),
                      (0.005889, 0.00359703, 0.00543244, 0.00137112, 0.00088143,
                       -0.001762155)),
    "link5": Inertial(1.3203, (-0.00032, 0.01604, -0.026),
                      (0.00534665, 0.0049779, 0.0013624, 1.5117e-05, -3.69e-07,
                       -0.00022132)),
    "link6": Inertial(1.325, (0.06469, 0.03278, 0.02141),
                      (0.0014745, 0.0019037, 0.0023652, -0.000488, 0.0002953, 0.00014749)),
    "link7": Inertial(0.17, (0.0, -0.00677, -0.01098),
                      (9.3e-05, 5.87e-05, 0.000132, 0.0, 0.0, -3.6e-06)),
}

# Gripper parts: (inertial in the part frame, origin of the part frame in the gripper
# base frame at the open configuration). Part frames are translations of the base frame.
GRIPPER_PARTS = (
    (Inertial(0.54156, (-0.00065489, -0.0018497, 0.048028),
              (0.00047106, 0.00033072, 0.00025642, 3.9292e-07, 2.6537e-06, -1.0975e-05)),
     (0.0, 0.0, 0.0)),
    # left outer knuckle, left finger (child of the outer knuckle), left inner knuckle
    (Inertial(0.033618, (0.0, 0.021559, 0.015181),
              (1.9111e-05, 6.6256e-06, 1.3185e-05, 0.0, 0.0, -7.3008e-06)),
     (0.0, 0.035, 0.059098)),
    (Inertial(0.048304, (0.0, -0.016413, 0.029258),
              (1.7493e-05, 1.7225e-05, 5.1466e-06, 0.0, 0.0, 4.6433e-06)),
     (0.0, 0.035 + 0.035465, 0.059098 + 0.042039)),
    (Inertial(0.023013, (1.866e-06, 0.022047, 0.026133),
              (6.0949e-06, 6.0196e-06, 5.0786e-06, 6.07e-11, 7.19e-11, -2.7532e-06)),
     (0.0, 0.02, 0.074098)),
    # right side (mirror images)
    (Inertial(0.033618, (0.0, -0.021559, 0.015181),
              (1.9111e-05, 6.6256e-06, 1.3185e-05, 0.0, 0.0, 7.3008e-06)),
     (0.0, -0.035, 0.059098)),
    (Inertial(0.048304, (0.0, 0.016413, 0.029258),
              (1.7493e-05, 1.7225e-05, 5.1466e-06, 0.0, 0.0, -4.6435e-06)),
     (0.0, -0.035 - 0.035465, 0.059098 + 0.042039)),
    (Inertial(0.023013, (1.866e-06, -0.022047, 0.026133),
              (6.0949e-06, 6.0197e-06, 5.0784e-06, -6.0665e-11, 7.191e-11, 2.7531e-06)),
     (0.0, -0.02, 0.074098)),
)


def gripper_lump_inertial() -> Inertial:
    """Combines the gripper parts into one rigid body (parallel-axis theorem)."""
    masses = np.array([p.mass for p, _ in GRIPPER_PARTS])
    coms = np.array([np.add(p.com, origin) for p, origin in GRIPPER_PARTS])
    mass = masses.sum()
    com = masses @ coms / mass
    inertia = np.zeros((3, 3))
    for (part, _), m, c in zip(GRIPPER_PARTS, masses, coms):
        d = c - com
        inertia += part.matrix() + m * (d @ d * np.eye(3) - np.outer(d, d))
    return Inertial(float(mass), tuple(float(v) for v in com),
                    (inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1],
                     inertia[0, 2], inertia[1, 2]))


def _fmt(values) -> str:
    return " ".join(f"{v:.10g}" for v in values)


def _inertial_xml(inertial: Inertial) -> str:
    ixx, iyy, izz, ixy, ixz, iyz = inertial.inertia
    return (f'    <inertial>\n      <origin xyz="{_fmt(inertial.com)}" rpy="0 0 0"/>\n'
            f'      <mass value="{inertial.mass:.10g}"/>\n'
            f'      <inertia ixx="{ixx:.10g}" ixy="{ixy:.10g}" ixz="{ixz:.10g}" '
            f'iyy="{iyy:.10g}" iyz="{iyz:.10g}" izz="{izz:.10g}"/>\n    </inertial>\n')


def _segment_visual(xyz, radius: float, material: str) -> str:
    """A cylinder from the link origin to the next joint origin (in the link frame)."""
    vec = np.array(xyz, dtype=float)
    length = float(np.linalg.norm(vec))
    if length < 1e-6:
        return ""
    z = vec / length
    # Rotation taking +z to `z`, expressed as roll-pitch-yaw (x-y-z extrinsic).
    pitch = math.atan2(math.hypot(z[0], z[1]), z[2])
    yaw = math.atan2(z[1], z[0])
    mid = vec / 2
    return (f'    <visual>\n      <origin xyz="{_fmt(mid)}" rpy="0 {pitch:.10g} {yaw:.10g}"/>\n'
            f'      <geometry><cylinder radius="{radius}" length="{length:.10g}"/></geometry>\n'
            f'      <material name="{material}"/>\n    </visual>\n')


def _sphere_visual(radius: float, material: str) -> str:
    return (f'    <visual>\n      <geometry><sphere radius="{radius}"/></geometry>\n'
            f'      <material name="{material}"/>\n    </visual>\n')


def xarm7_urdf() -> str:
    """Returns the URDF text of one xArm7 with the rigid gripper lump."""
    links = ["link_base"] + [f"link{i}" for i in range(1, 8)]
    out = ['<?xml version="1.0"?>\n',
           '<!-- Generated by dart_drake/xarm7_description.py: do not edit by hand. -->\n',
           '<robot name="xarm7">\n',
           '  <material name="white"><color rgba="0.9 0.9 0.9 1"/></material>\n',
           '  <material name="silver"><color rgba="0.7 0.7 0.75 1"/></material>\n',
           '  <material name="dark"><color rgba="0.2 0.2 0.22 1"/></material>\n']
    for i, link in enumerate(links):
        out.append(f'  <link name="{link}">\n')
        out.append(_inertial_xml(LINK_INERTIALS[link]))
        material = "silver" if link == "link7" else "white"
        out.append(_sphere_visual(0.05 if i < 7 else 0.04, material))
        if i < 7:
            out.append(_segment_visual(JOINT_ORIGINS[i][1], 0.04, material))
        out.append("  </link>\n")
    for i, (name, xyz, rpy) in enumerate(JOINT_ORIGINS):
        out.append(
            f'  <joint name="{name}" type="revolute">\n'
            f'    <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>\n'
            f'    <parent link="{links[i]}"/>\n    <child link="{links[i + 1]}"/>\n'
            f'    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{POSITION_LOWER[i]:.10g}" upper="{POSITION_UPPER[i]:.10g}" '
            f'effort="{EFFORT_LIMIT[i]:.10g}" velocity="{VELOCITY_LIMIT[i]:.10g}"/>\n'
            f'    <dynamics damping="{DAMPING[i]:.10g}"/>\n'
            f'  </joint>\n')
    for name in (f"joint{i}" for i in range(1, 8)):
        out.append(f'  <transmission name="{name}_trans">\n'
                   '    <type>transmission_interface/SimpleTransmission</type>\n'
                   f'    <joint name="{name}"><hardwareInterface>EffortJointInterface'
                   '</hardwareInterface></joint>\n'
                   f'    <actuator name="{name}_motor"><mechanicalReduction>1'
                   '</mechanicalReduction></actuator>\n  </transmission>\n')
    out.append('  <link name="gripper">\n')
    out.append(_inertial_xml(gripper_lump_inertial()))
    out.append('    <visual>\n      <origin xyz="0 0 0.04" rpy="0 0 0"/>\n'
               '      <geometry><box size="0.06 0.12 0.08"/></geometry>\n'
               '      <material name="dark"/>\n    </visual>\n')
    for sign in (1, -1):
        out.append(f'    <visual>\n      <origin xyz="0 {sign * 0.012} 0.12" rpy="0 0 0"/>\n'
                   '      <geometry><box size="0.03 0.012 0.08"/></geometry>\n'
                   '      <material name="dark"/>\n    </visual>\n')
    out.append("  </link>\n")
    out.append('  <joint name="gripper_fix" type="fixed">\n    <origin xyz="0 0 0" rpy="0 0 0"/>\n'
               '    <parent link="link7"/>\n    <child link="gripper"/>\n  </joint>\n')
    for frame, offset in (("grasp", GRASP_OFFSET), ("tcp", TCP_OFFSET)):
        out.append(f'  <frame name="{frame}" link="gripper" xyz="0 0 {offset}" rpy="0 0 0"/>\n')
    out.append("</robot>\n")
    return "".join(out)


def urdf_path() -> Path:
    """Path of the generated file inside the source tree."""
    return Path(__file__).resolve().parent.parent / "models" / "xarm7" / "xarm7.urdf"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=urdf_path())
    args = parser.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(xarm7_urdf())
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
