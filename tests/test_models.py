"""Model files: the generated xArm7, the tray, the objects, package:// resolution."""

import math

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RevoluteJoint

from dart_drake import xarm7_description as xd
from dart_drake.objects import AddObject, ObjectConfig
from dart_drake.parser import TRAY_URL, XARM7_URL, ConfigureParser, models_dir
from dart_drake.scenario import ConfigError, Scenario


def _arm_plant():
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    ConfigureParser(parser)
    parser.AddModels(url=XARM7_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("link_base"))
    plant.Finalize()
    return plant


def test_generated_urdf_is_in_sync():
    assert (models_dir() / "xarm7" / "xarm7.urdf").read_text() == xd.xarm7_urdf()


# Tool point (tcp, 0.172 m along the gripper z) derived by hand from the official joint
# origins: at q = 0 the chain gives p = (0.13 + 0.076, 0, 0.267 + 0.293 - 0.3425 - 0.097
# - 0.172). Rotating joint 1 by +90 deg turns it about z; joint 2 by +90 deg rotates the
# point about world y through (0, 0, 0.267); joint 4 by +90 deg rotates it about -y
# through (0.0525, 0, 0.56); joint 7 spins about the tool axis and leaves it in place.
@pytest.mark.parametrize("q, expected", [
    (np.zeros(7), [0.206, 0.0, -0.0515]),
    ([math.pi / 2, 0, 0, 0, 0, 0, 0], [0.0, 0.206, -0.0515]),
    ([0, math.pi / 2, 0, 0, 0, 0, 0], [-0.3185, 0.0, 0.061]),
    ([0, 0, 0, math.pi / 2, 0, 0, 0], [0.664, 0.0, 0.7135]),
    ([0, 0, 0, 0, 0, 0, 1.0], [0.206, 0.0, -0.0515]),
])
def test_xarm7_tool_point_forward_kinematics(q, expected):
    plant = _arm_plant()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.asarray(q, dtype=float))
    p_WT = plant.GetFrameByName("tcp").CalcPoseInWorld(context).translation()
    np.testing.assert_allclose(p_WT, expected, atol=2e-5)  # 1.5708 vs pi/2 in the origins
    p_WG = plant.GetFrameByName("grasp").CalcPoseInWorld(context).translation()
    np.testing.assert_allclose(np.linalg.norm(p_WT - p_WG), 0.172 - 0.125, atol=1e-12)


def test_xarm7_limits_damping_and_inertials():
    plant = _arm_plant()
    joints = [plant.GetJointByName(f"joint{i}") for i in range(1, 8)]
    assert all(isinstance(j, RevoluteJoint) for j in joints)
    np.testing.assert_allclose([j.position_lower_limits()[0] for j in joints],
                               xd.POSITION_LOWER)
    np.testing.assert_allclose([j.position_upper_limits()[0] for j in joints],
                               xd.POSITION_UPPER)
    np.testing.assert_allclose([j.velocity_upper_limits()[0] for j in joints], [3.14] * 7)
    np.testing.assert_allclose([j.default_damping() for j in joints],
                               [10, 10, 5, 5, 5, 2, 2])
    effort = [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()]
    np.testing.assert_allclose(effort, [50, 50, 30, 30, 30, 20, 20])
    np.testing.assert_allclose(plant.GetBodyByName("link2").default_mass(), 1.869)
    np.testing.assert_allclose(plant.GetBodyByName("gripper").default_mass(), 0.75143,
                               atol=1e-9)
    total = plant.CalcTotalMass(plant.CreateDefaultContext())
    np.testing.assert_allclose(total, 0.88556 + 2.382 + 1.869 + 1.6383 + 1.7269 + 1.3203
                               + 1.325 + 0.17 + 0.75143, atol=1e-9)


def test_gripper_lump_combines_parts_exactly():
    lump = xd.gripper_lump_inertial()
    masses = [p.mass for p, _ in xd.GRIPPER_PARTS]
    assert lump.mass == pytest.approx(sum(masses))
    # Symmetric fingers: the lump's CoM sits between the base link CoM and the fingers.
    assert 0.048028 < lump.com[2] < 0.11
    eig = np.linalg.eigvalsh(lump.matrix())
    assert np.all(eig > 0)
    # Parallel-axis terms dominate the base link's own inertia about x.
    assert lump.inertia[0] > xd.GRIPPER_PARTS[0][0].inertia[0]


def test_tray_model_and_grasp_frames():
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    ConfigureParser(parser)
    parser.AddModels(url=TRAY_URL)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    tray = plant.GetBodyByName("tray")
    assert tray.default_mass() == 1.0
    I = tray.default_rotational_inertia().CopyToFullMatrix3()
    np.testing.assert_allclose(np.diag(I), [(0.09 + 1e-4) / 12, (0.16 + 1e-4) / 12,
                                            (0.16 + 0.09) / 12])
    for name, x, z_axis in (("grasp_left", -0.175, [1, 0, 0]),
                            ("grasp_right", 0.175, [-1, 0, 0])):
        X = plant.GetFrameByName(name).CalcPoseInWorld(context)
        np.testing.assert_allclose(X.translation(), [x, 0, 0], atol=1e-15)
        R = X.rotation().matrix()
        np.testing.assert_allclose(R[:, 2], z_axis, atol=1e-12)  # gripper z to the centre
        np.testing.assert_allclose(R[:, 1], [0, 0, 1], atol=1e-12)  # fingers close on z


@pytest.mark.parametrize("shape, size, expected_diag", [
    ("cube", 0.05, [2 * 0.05**2 / 12] * 3),
    ("sphere", 0.025, [0.4 * 0.025**2] * 3),
    ("cylinder", 0.025, [0.5 * 0.025**2] + [(3 * 0.025**2 + 0.05**2) / 12] * 2),
])
def test_object_inertias_are_exact(shape, size, expected_diag):
    from pydrake.geometry import SceneGraph
    scene_graph = SceneGraph()  # Keep alive: the plant holds a raw pointer to it.
    plant = MultibodyPlant(0.002)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    body = AddObject(plant, ObjectConfig(shape=shape, mass=2.0, size=size, length=0.05))
    I = body.default_rotational_inertia().CopyToFullMatrix3()
    np.testing.assert_allclose(np.diag(I), 2.0 * np.array(expected_diag), rtol=1e-12)
    np.testing.assert_allclose(I - np.diag(np.diag(I)), 0, atol=1e-15)


@pytest.mark.parametrize("field, value, needle", [
    ("shape", "pyramid", "object.shape"), ("mass", 0.0, "object.mass"),
    ("mass", -1.0, "object.mass"), ("friction", -0.1, "object.friction"),
    ("size", float("nan"), "object.size"), ("length", 0.0, "object.length"),
])
def test_object_config_errors_name_the_field(field, value, needle):
    config = ObjectConfig()
    setattr(config, field, value)
    with pytest.raises(ValueError, match=needle):
        config.validate()
    scenario = Scenario()  # The scenario reports it as a ConfigError.
    scenario.object = config
    with pytest.raises(ConfigError, match=needle):
        scenario.validate()
