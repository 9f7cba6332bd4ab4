"""The Scenario: one dataclass tree, loaded and dumped with Drake's typed YAML.

Presets live in ``assets/scenarios/*.yaml`` (`ListPresets`): ``default.yaml`` (the tuned
settings every command uses), ``paper.yaml`` (the paper's Table I values) and variants
that state how they differ from one of those (``base: default``). Load with `LoadScenario`:
a file starts from the default preset unless it names another ``base``, so a user's file
holds only what it changes; `ApplyScenarioText` lays a YAML overlay on a loaded scenario
(the ``--scenario-text`` of every command, which the friendly flags are built on). Unknown
keys, here or as attributes set in Python, are an error naming their block.
"""


import dataclasses as dc
import difflib
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load, yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlantConfig

from dart_drake.dynamics.learned import LearnedModelConfig
from dart_drake.dynamics.physics import PhysicsModelConfig
from dart_drake.dynamics.residual import ResidualModelConfig
from dart_drake.grid import SHAPE_SIZES
from dart_drake.names import PROTOCOLS, STATIONS
from dart_drake.objects import ObjectConfig, check_dissipation, check_finite
from dart_drake.parser import assets_dir
from dart_drake.systems.faults import MpcFaultConfig
from dart_drake.systems.friction_rls import FrictionRlsConfig
from dart_drake.systems.impedance_qp_config import ImpedanceQpConfig
from dart_drake.systems.mpc import TrayTiltMpcConfig
from dart_drake.systems.object_push import ObjectPushConfig
from dart_drake.systems.object_state import ObjectStateEstimatorConfig
from dart_drake.systems.ppo_adapter import PpoAdapterConfig
from dart_drake.systems.rls import RlsEstimatorConfig
from dart_drake.systems.tilt_reference import TiltShaperConfig


class ConfigError(ValueError):
    """A scenario or command-line value is invalid; the message names the field and the
    value. The lower layers' configs raise ValueError, which `Scenario.validate` reports
    as a ConfigError."""



def _default_plant_config() -> MultibodyPlantConfig:
    # "lagged", not "sap": SAP's convex approximation lifts a sliding object off the tray
    # (Drake's "gliding" artifact), so at 0.2 m/s it slides with no friction at all; the
    # lagged approximation keeps Coulomb's law (docs/simulation.md).
    return MultibodyPlantConfig(time_step=0.002, discrete_contact_approximation="lagged",
                                contact_model="point")


def _left_base() -> Transform:
    return Transform(RigidTransform([-0.7, 0.0, 0.0]))


def _right_base() -> Transform:
    return Transform(RigidTransform(RollPitchYaw(0.0, 0.0, np.pi), [0.7, 0.0, 0.0]))


@dc.dataclass
class TrayConfig:
    """The tray and how it is held.

    Attributes:
        size: box size (m) along tray x (between the grasps), y, z.
        mass: kg.
        center: tray CoM in the world at zero tilt (m); it stays fixed.
        grasp_offset: distance of each grasp from the centre along tray x (m).
        hunt_crossley_dissipation: s/m, >= 0: the Hunt & Crossley dissipation of the
            tray's contact material (as ``object.hunt_crossley_dissipation``; Drake
            combines the two); None: Drake's default (50 s/m); the presets set 0.
    """

    size: list[float] = dc.field(default_factory=lambda: [0.40, 0.30, 0.01])
    mass: float = 1.0
    center: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.35])
    grasp_offset: float = 0.175
    hunt_crossley_dissipation: float | None = None

    def half_extents(self) -> tuple[float, float]:
        """Half of the tray's size along its x and y (m): its edges are at +-these."""
        return self.size[0] / 2, self.size[1] / 2

    def top_height(self) -> float:
        """Height of the tray's top face above its frame T (its CoM), m."""
        return self.size[2] / 2


@dc.dataclass
class GimbalConfig:
    """The gimbal station: the tray on a pitch-then-roll joint pair whose actuators are
    the plant's implicit PD controllers, tracking the shaped tilt reference.

    The reference is the tilt shaper's (same rate and acceleration limits) with its
    natural frequency and damping replaced per axis by a second-order fit of the dual-arm
    station's tilt step response (`dart_drake.evaluation.servo_fit`; the fit in
    docs/tuning.md), so the gimbal tilts like the arms do.

    Attributes:
        kp: joint stiffness (N m/rad).
        kd: joint damping (N m s/rad).
        roll_wn, roll_zeta, pitch_wn, pitch_zeta: the fitted per-axis response.
    """

    kp: float = 2000.0
    kd: float = 40.0
    roll_wn: float = 24.6
    roll_zeta: float = 0.88
    pitch_wn: float = 16.5
    pitch_zeta: float = 0.68


@dc.dataclass
class NominalModelConfig:
    """The MPC's physics model settings beyond the object's own spec.

    The object's shape, sizes, mass and friction come from `ObjectConfig`; the factors
    here let the nominal model be deliberately wrong (robustness tests, RMPC/LMPC
    evaluation). Field meanings are those of `dart_drake.dynamics.physics.PhysicsModelConfig`.

    Attributes:
        friction_scale: the model's friction = scale x the object's true friction.
        mass_scale: the model's mass = scale x the true mass.
        friction: if set, the model's friction coefficient whatever the object's (times
            friction_scale), for every method: an MPC that does not know the object, e.g.
            LMPC's training (`TrainingEnvConfig.nominal_friction`).
        protocol: "given": every method's model is the one these fields describe; "paper":
            the paper's protocol: pmpc keeps it (the object's parameters, unless the fields
            change them), rmpc and lmpc start from ``nominal_friction`` instead, as
            pmpc_nominal always does (`dart_drake.controllers.nominal_model_config`).
        nominal_friction: the friction coefficient (times friction_scale) of the nominal
            model of the methods that are not given the object's: pmpc_nominal, and rmpc
            and lmpc under the "paper" protocol; LMPC's shipped policy was trained with 0.1.
        servo_natural_frequency: wn of the model's tilt servo (rad/s), fitted to the station.
        servo_damping_ratio: zeta of the model's tilt servo.
        servo_limits: whether the MPC plans with the servo saturating softly at the tilt
            shaper's rate and acceleration limits (``tilt_shaper.rate_limit``,
            ``accel_limit``; `ObjectTrayModel.with_servo_limits`), which the stations'
            realised tilt has: the linear servo (False) expects a large step in the
            command to be followed up to ~2.4 rad/s, the shaper allows 1 rad/s. The
            estimators and the adapter keep the linear servo (they invert it).
        stiction_ratio, stribeck_velocity, viscous_damping, tanh_eps, friction_direction,
            friction_law: Stribeck friction parameters and law of the model.
        cylinder_heading: a cylinder's physics model (pmpc, pmpc_nominal, rmpc) takes its
            axis' measured heading on the tray from the object heading sensor
            (``PhysicsModelConfig.cylinder_heading``; on by default since Table II with it,
            docs/mpc.md "A cylinder turned on the tray"); False: the axis along the tray's
            x, as the model was before. LMPC's learned model keeps the axis along x.
    """

    friction_scale: float = 1.0
    mass_scale: float = 1.0
    friction: float | None = None
    protocol: str = "given"
    nominal_friction: float = 0.1
    servo_natural_frequency: float = PhysicsModelConfig.servo_natural_frequency
    servo_damping_ratio: float = PhysicsModelConfig.servo_damping_ratio
    servo_limits: bool = True
    stiction_ratio: float = PhysicsModelConfig.stiction_ratio
    stribeck_velocity: float = PhysicsModelConfig.stribeck_velocity
    viscous_damping: float = PhysicsModelConfig.viscous_damping
    tanh_eps: float = PhysicsModelConfig.tanh_eps
    friction_direction: str = PhysicsModelConfig.friction_direction
    friction_law: str = PhysicsModelConfig.friction_law
    cylinder_heading: bool = True


@dc.dataclass
class EpisodeMonitorConfig:
    """When `run_episode` ends an episode early (status "dropped").

    The monitor reads the true poses (not the estimator's noisy, delayed estimate): the
    object has left the tray when its centre of mass is past a tray edge, and has lost
    contact when its centre of mass is more than ``lift_off_height`` above (or below) its
    resting height over the tray surface, measured along the tray normal.

    Attributes:
        lift_off_height: m, > 0.
    """

    lift_off_height: float = 0.01


@dc.dataclass
class Scenario:
    """Everything needed to build a station and a closed loop.

    Attributes:
        station: "dual_arm" | "gimbal".
        plant_config: Drake's MultibodyPlantConfig (2 ms, SAP by default).
        left_base: X_WL, pose of the left arm's base (at x = -0.7 m, facing +x).
        right_base: X_WR, pose of the right arm's base (at x = +0.7 m, facing -x).
        tray: the tray.
        object: the object on the tray.
        goal: goal p_TO (x, y) in the tray frame (m); with ``goals``, the goal until the
            first change.
        goals: a goal sequence: rows (t, x, y), t (s) strictly increasing; goal (x, y) holds
            from t until the next row. Empty (the default): ``goal`` throughout.
        impedance_qp: the dual-arm impedance QP.
        tilt_shaper: the reference filter between the tilt command and both stations.
        gimbal: the gimbal station's servo.
        estimator: the object state estimator (noise, delay).
        model: the MPC's nominal physics model settings.
        mpc: the tray-tilt MPC.
        rls_model: RMPC's residual model (features).
        rls: RMPC's recursive-least-squares estimator (in the closed loop its period is
            the plant step and its command_lag 2 + estimator.delay_steps).
        friction_rls: RMPC's friction identifier: with ``enabled``, RMPC plans on the
            physics model with its friction identified online instead of the residual.
        learned_model: LMPC's learned-parameter model (bounds of psi).
        ppo_adapter: LMPC's PPO parameter adapter.
        push: an impulse on the object (disturbance tests); none by default.
        faults: injected MPC solver faults (reliability tests); none by default.
        monitor: when an episode ends early.
        duration: episode length (s).
        seed: the episode's random seed: the estimator's noise is drawn from
            (seed, estimator.seed).
        base: a preset name or scenario file (relative to this file) whose values this
            file's keys override; a file without it starts from the ``default`` preset,
            ``""`` from the dataclass defaults; see `LoadScenario`.
    """

    station: str = "dual_arm"
    plant_config: MultibodyPlantConfig = dc.field(default_factory=_default_plant_config)
    left_base: Transform = dc.field(default_factory=_left_base)
    right_base: Transform = dc.field(default_factory=_right_base)
    tray: TrayConfig = dc.field(default_factory=TrayConfig)
    object: ObjectConfig = dc.field(default_factory=ObjectConfig)
    goal: list[float] = dc.field(default_factory=lambda: [0.1, 0.0])
    goals: list[list[float]] = dc.field(default_factory=list)
    impedance_qp: ImpedanceQpConfig = dc.field(default_factory=ImpedanceQpConfig)
    tilt_shaper: TiltShaperConfig = dc.field(default_factory=TiltShaperConfig)
    gimbal: GimbalConfig = dc.field(default_factory=GimbalConfig)
    estimator: ObjectStateEstimatorConfig = dc.field(
        default_factory=ObjectStateEstimatorConfig)
    model: NominalModelConfig = dc.field(default_factory=NominalModelConfig)
    mpc: TrayTiltMpcConfig = dc.field(default_factory=TrayTiltMpcConfig)
    rls_model: ResidualModelConfig = dc.field(default_factory=ResidualModelConfig)
    rls: RlsEstimatorConfig = dc.field(default_factory=RlsEstimatorConfig)
    friction_rls: FrictionRlsConfig = dc.field(default_factory=FrictionRlsConfig)
    learned_model: LearnedModelConfig = dc.field(default_factory=LearnedModelConfig)
    ppo_adapter: PpoAdapterConfig = dc.field(default_factory=PpoAdapterConfig)
    push: ObjectPushConfig = dc.field(default_factory=ObjectPushConfig)
    faults: MpcFaultConfig = dc.field(default_factory=MpcFaultConfig)
    monitor: EpisodeMonitorConfig = dc.field(default_factory=EpisodeMonitorConfig)
    duration: float = 20.0
    seed: int = 0
    base: str = ""

    def validate(self) -> None:
        """Raises ConfigError naming the first invalid field and its value, or the first
        attribute that is not a field (``s.object.mas = 3.0``, a typo YAML would reject)."""
        try:
            self._validate()
        except ConfigError:
            raise
        except ValueError as error:  # From a lower layer's check (object, finite numbers).
            raise ConfigError(str(error)) from error

    def _validate(self) -> None:
        check_known_attributes(self)
        if self.station not in STATIONS:
            raise ConfigError(f"station must be one of {STATIONS}, got {self.station!r}")
        check_all_finite(self)
        self.object.validate()
        check_finite("tray.size", self.tray.size)
        if len(self.tray.size) != 3 or min(self.tray.size) <= 0:
            raise ConfigError(f"tray.size must be 3 positive numbers, got {self.tray.size!r}")
        if self.tray.mass <= 0 or not np.isfinite(self.tray.mass):
            raise ConfigError(f"tray.mass must be > 0, got {self.tray.mass!r}")
        check_dissipation("tray.hunt_crossley_dissipation", self.tray.hunt_crossley_dissipation)
        if len(self.goal) != 2:
            raise ConfigError(f"goal must have 2 entries, got {self.goal!r}")
        check_finite("goal", self.goal)
        for i, row in enumerate(self.goals):
            if len(row) != 3:
                raise ConfigError(f"goals[{i}] must be (t, x, y), got {row!r}")
            if row[0] < 0 or (i > 0 and row[0] <= self.goals[i - 1][0]):
                raise ConfigError(f"goals[{i}] time must be >= 0 and after the previous "
                                  f"goal's, got {row!r}")
        points = [("goal", self.goal), ("object.initial_position",
                                        self.object.initial_position)]
        points += [(f"goals[{i}]", row[1:]) for i, row in enumerate(self.goals)]
        for name, p in points:
            lim = reachable_half_extents(self)
            if abs(p[0]) > lim[0] or abs(p[1]) > lim[1]:
                raise ConfigError(
                    f"{name} {list(p)!r} is off the area the object can occupy on the tray "
                    f"(|x| <= {lim[0]:.3f}, |y| <= {lim[1]:.3f} m)")
        if self.plant_config.time_step <= 0:
            raise ConfigError(
                f"plant_config.time_step must be > 0, got {self.plant_config.time_step!r}")
        for name in ("friction_scale", "mass_scale"):
            value = getattr(self.model, name)
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(f"model.{name} must be > 0, got {value!r}")
        if self.model.friction is not None and not (
                np.isfinite(self.model.friction) and self.model.friction >= 0):
            raise ConfigError(f"model.friction must be >= 0 (or unset), "
                              f"got {self.model.friction!r}")
        if not (np.isfinite(self.model.nominal_friction) and self.model.nominal_friction >= 0):
            raise ConfigError(f"model.nominal_friction must be >= 0, "
                              f"got {self.model.nominal_friction!r}")
        if self.model.protocol not in PROTOCOLS:
            raise ConfigError(f"model.protocol must be one of {PROTOCOLS}, "
                              f"got {self.model.protocol!r}")
        if not 0 < self.tilt_shaper.max_tilt < np.pi / 2:
            raise ConfigError(
                f"tilt_shaper.max_tilt must be in (0, pi/2), got {self.tilt_shaper.max_tilt!r}")
        for name in ("wn", "zeta", "rate_limit", "accel_limit"):
            _check_positive(f"tilt_shaper.{name}", getattr(self.tilt_shaper, name))
        if not 0 < abs(self.mpc.u_max) < np.pi / 2:
            raise ConfigError(f"mpc.u_max must be in (0, pi/2), got {self.mpc.u_max!r}")
        for name in ("kp", "kd", "roll_wn", "roll_zeta", "pitch_wn", "pitch_zeta"):
            _check_positive(f"gimbal.{name}", getattr(self.gimbal, name))
        e = self.estimator
        if e.position_noise < 0 or e.velocity_noise < 0:
            raise ConfigError("estimator noise must be >= 0, got position_noise "
                              f"{e.position_noise!r}, velocity_noise {e.velocity_noise!r}")
        if e.delay_steps < 0:
            raise ConfigError(f"estimator.delay_steps must be >= 0, got {e.delay_steps!r}")
        if len(self.push.impulse) != 3:
            raise ConfigError(f"push.impulse must have 3 entries, got {self.push.impulse!r}")
        _check_positive("push.duration", self.push.duration)
        _check_positive("monitor.lift_off_height", self.monitor.lift_off_height)
        for name in ("mpc", "rls_model", "rls", "friction_rls", "learned_model", "ppo_adapter",
                     "faults"):
            try:
                getattr(self, name).validate()
            except ConfigError:
                raise
            except ValueError as error:
                raise ConfigError(f"{name}: {error}") from error
        if self.duration <= 0 or not np.isfinite(self.duration):
            raise ConfigError(f"duration must be > 0, got {self.duration!r}")


def _check_positive(name: str, value) -> None:
    if not value > 0:
        raise ConfigError(f"{name} must be > 0, got {value!r}")


def check_known_attributes(config, prefix: str = "") -> None:
    """Raises ConfigError naming the first attribute of the dataclass tree `config` that
    is not one of its fields, with the closest field: a typo assigned in Python would
    otherwise be ignored silently."""
    if not dc.is_dataclass(config):
        return
    names = [f.name for f in dc.fields(config)]
    for attribute in getattr(config, "__dict__", {}):
        if attribute not in names:
            close = difflib.get_close_matches(attribute, names, n=1)
            hint = f"; did you mean {prefix}{close[0]}?" if close else ""
            block = prefix.rstrip(".") or "Scenario"
            raise ConfigError(f"{prefix}{attribute} is not a field of {block} "
                              f"({type(config).__name__}){hint}")
    for name in names:
        check_known_attributes(getattr(config, name), f"{prefix}{name}.")


def check_all_finite(config, prefix: str = "") -> None:
    """Raises ConfigError naming the first non-finite number anywhere in the dataclass
    tree `config` (numbers, lists and nested lists of numbers; other fields are skipped).
    Drake's own config types are checked where they hold numbers the scenario uses."""
    if isinstance(config, MultibodyPlantConfig):
        check_finite(f"{prefix}time_step", config.time_step)
        return
    if not dc.is_dataclass(config):
        return
    for field in dc.fields(config):
        value = getattr(config, field.name)
        name = f"{prefix}{field.name}"
        if isinstance(value, bool) or value is None or isinstance(value, str):
            continue
        if isinstance(value, (int, float)):
            check_finite(name, value)
        elif isinstance(value, list):
            flat = list(_flatten(value))
            if flat and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                            for v in flat):
                check_finite(name, flat)
        else:
            check_all_finite(value, f"{name}.")


def _flatten(values):
    for v in values:
        if isinstance(v, list):
            yield from _flatten(v)
        else:
            yield v


def resting_height(scenario: Scenario) -> float:
    """Height of the object's CoM above the tray frame T when it rests on the tray, m."""
    return scenario.tray.top_height() + scenario.object.half_height()


def reachable_half_extents(scenario: Scenario) -> tuple[float, float]:
    """Half extents of the region of p_TO where the object's footprint (at its initial
    yaw, axis-aligned for yaw 0) stays on the tray surface. The paper's goals, up to
    0.12 m from the centre in any direction, lie inside it for all three objects."""
    obj = scenario.object
    fx, fy = obj.footprint_half_extents()
    c, s = abs(np.cos(obj.initial_yaw)), abs(np.sin(obj.initial_yaw))
    fx, fy = c * fx + s * fy, s * fx + c * fy
    hx, hy = scenario.tray.half_extents()
    return (hx - fx, hy - fy)


def scenarios_dir() -> Path:
    return assets_dir() / "scenarios"


def ListPresets() -> dict[str, str]:
    """The shipped presets (``assets/scenarios/*.yaml``): name -> what the preset is for
    (the first clause of the file's opening comment)."""
    presets = {}
    for path in sorted(scenarios_dir().glob("*.yaml")):
        words = []
        for line in path.read_text().splitlines():
            if not line.startswith("#"):
                break
            words.append(line.lstrip("#").strip())
        text = " ".join(words)
        cuts = [i for i in (text.find(": ", 30), text.find(". ", 30)) if i > 0]
        presets[path.stem] = text[:min(cuts)] if cuts else text
    # The default first: it is what every command uses.
    return dict(sorted(presets.items(), key=lambda item: item[0] != "default"))


def LoadScenario(filename: str | Path | None = None, *, data: str | None = None,
                 scenario_text: str | Sequence[str] = ()) -> Scenario:
    """Loads a Scenario from a YAML file (a preset name like "paper" also works) or text,
    then applies `scenario_text` overlays.

    Layers, each overriding the one before: the ``base`` of the file (a preset name or a
    file; a relative path is taken from the file's folder), the file, then each overlay
    in order (`ApplyScenarioText`, as the ``--scenario-text`` of every command). A file
    without a ``base`` key starts from the ``default`` preset, the tuned settings every
    command uses; ``base: ""`` starts from the dataclass defaults (a dump of a scenario
    says so: every value is in it). A layer that changes ``object.shape`` without giving
    ``object.size`` (``length``) resets it to the new shape's (`SHAPE_SIZES`).

    Raises:
        ConfigError: the file is missing, unparsable, has unknown keys, wrongly typed or
            invalid values, or its bases form a cycle. The message names the file (or
            ``<string>``) and the field.
    """
    scenario = _load_layers(filename, data, ())
    texts = [scenario_text] if isinstance(scenario_text, str) else list(scenario_text)
    for i, text in enumerate(texts):
        where = "--scenario-text" if len(texts) == 1 else f"--scenario-text #{i + 1}"
        scenario = _apply_layer(scenario, text, None, where, overlay=True)
    scenario.validate()  # Once, on the result: a base need not be valid on its own.
    return scenario


def _load_layers(filename, data: str | None, chain: tuple) -> Scenario:
    """The scenario of a file or text and its chain of bases (`LoadScenario`), without
    overlays and not validated; `chain` holds the bases loaded so far (cycle check)."""
    folder = Path.cwd()
    if data is None:
        if filename is None:
            filename = "default"
        path = Path(filename)
        if not path.suffix and not path.is_file():
            # A preset name; a folder of the same name in the working directory (a run's
            # output, say) does not shadow it.
            path = scenarios_dir() / f"{filename}.yaml"
        if not path.is_file():
            raise ConfigError(_not_found_message(filename))
        data = path.read_text()
        where = str(path)
        folder = path.resolve().parent
    else:
        where = "<string>"
    raw = _parse_layer(data, where)
    base = raw.get("base", _DEFAULT_BASE)
    if not isinstance(base, str):
        raise ConfigError(f"scenario {where}: base must be a preset name or a file, "
                          f"got {base!r}")
    if base:
        base_path = Path(base)
        if base_path.suffix and not base_path.is_absolute():
            base_path = folder / base_path
        key = str(base_path.resolve()) if base_path.suffix else str(base_path)
        if key in chain or len(chain) > 8:
            raise ConfigError(f"scenario {where}: base {base!r} makes a cycle "
                              f"({' -> '.join(chain + (key,))})")
        parent = _load_layers(base_path, None, chain + (key,))
    else:
        parent = Scenario()
    scenario = _apply_layer(parent, data, raw, where, folder=folder)
    scenario.base = ""  # Every value is now explicit; dumping it needs no base.
    return scenario


def ApplyScenarioText(scenario: Scenario, text: str, *,
                      where: str = "--scenario-text") -> Scenario:
    """Returns a copy of `scenario` with the YAML mapping `text` laid over it (validated).

    Keys not in `text` keep their values in `scenario`; unknown keys are an error. As in
    `LoadScenario`, an overlay that changes ``object.shape`` without ``object.size``
    (``length``) resets it to the new shape's (`SHAPE_SIZES`): ``{object: {shape:
    sphere}}`` is the 2.5 cm sphere, not a 5 cm one from the cube's edge.

    Raises:
        ConfigError: naming `where` and the field (an overlay cannot set ``base``).
    """
    result = _apply_layer(scenario, text, None, where, overlay=True)
    result.validate()
    return result


def ScenarioOverlay(values: Mapping) -> str:
    """The YAML text of the nested mapping `values` (e.g. ``{"object": {"mass": 2.0}}``),
    for `ApplyScenarioText`: how the command line's friendly flags become an overlay."""
    return yaml_dump(dict(values)).strip() if values else "{}"


# The preset a scenario file without a `base` key starts from.
_DEFAULT_BASE = "default"


def _not_found_message(filename) -> str:
    presets = list(ListPresets())
    hint = ""
    name = str(filename)
    if not Path(name).suffix:
        close = difflib.get_close_matches(name, presets, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
    return (f"scenario file not found: {name!r} (give a YAML file or a preset: "
            f"{', '.join(presets)}{hint})")


def _parse_layer(text: str, where: str) -> dict:
    """The YAML mapping `text`, untyped (to see which keys a layer sets)."""
    try:
        raw = yaml_load(data=text) if text.strip() else {}
    except Exception as e:  # noqa: BLE001 - any parser error is a broken file.
        raise ConfigError(f"cannot load scenario {where}: {e}") from e
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError(f"cannot load scenario {where}: it must be a YAML mapping "
                          f"(key: value), got {raw!r}")
    return raw


def LayerSets(text: str, key: str) -> bool:
    """Whether the scenario YAML `text` sets the dotted `key` (e.g. "ppo_adapter.policy"),
    as opposed to leaving it to its base or default (a dump written before the key existed).

    Raises:
        ConfigError: `text` is not a YAML mapping.
    """
    node = _parse_layer(text, "<string>")
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def DumpMissingFields(filename: str | Path) -> list[tuple[str, object]]:
    """The fields a complete scenario dump (a file with ``base: ""``, as a sweep's
    ``base_scenario.yaml``) does not set, as (dotted name, the value it gets): fields added
    after the dump was written, which take today's defaults, so the file no longer
    reproduces what it recorded by itself. [] for any other file (a preset or a partial
    file leaves fields to its base on purpose) or a preset name.

    Raises:
        ConfigError: the file is not a YAML mapping.
    """
    path = Path(filename)
    if not path.is_file():
        return []
    raw = _parse_layer(path.read_text(), str(path))
    if raw.get("base", None) != "":
        return []
    missing = []

    def walk(node: dict, value, prefix: str) -> None:
        for field in dc.fields(value):
            name = prefix + field.name
            if field.name not in node:
                if getattr(value, field.name) is not None:  # a dump omits None
                    missing.append((name, getattr(value, field.name)))
            elif dc.is_dataclass(getattr(value, field.name)) and isinstance(
                    node[field.name], dict):
                walk(node[field.name], getattr(value, field.name), name + ".")

    walk(raw, Scenario(), "")
    return missing


def _apply_layer(parent: Scenario, text: str, raw: dict | None, where: str, *,
                 overlay: bool = False, folder: Path | None = None) -> Scenario:
    """`parent` with the YAML layer `text` (parsed: `raw`) laid over it, not validated. A
    relative ``ppo_adapter.policy`` path of the layer is taken from `folder` (the layer
    file's; default: the working directory) and stored absolute, so the scenario's dump
    names the same file wherever it is loaded (a sweep's or training's workers)."""
    if raw is None:
        raw = _parse_layer(text, where)
    if overlay and "base" in raw:
        raise ConfigError(f"scenario {where}: base is only for scenario files (an overlay "
                          f"applies to the loaded scenario), got base {raw['base']!r}")
    _check_layer(raw, Scenario, "", where)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text if raw else "{}",
                                   defaults=parent, allow_schema_with_no_yaml=True,
                                   retain_map_defaults=True)
    except Exception as e:  # Drake raises RuntimeError naming the offending key.
        raise ConfigError(f"cannot load scenario {where}: {e}") from e
    adapter = raw.get("ppo_adapter") or {}
    policy = adapter.get("policy") if isinstance(adapter, dict) else None
    if (isinstance(policy, str) and policy.strip() and not policy.startswith("package://")
            and not policy.startswith("teacher:")
            and not Path(policy).expanduser().is_absolute()):
        scenario.ppo_adapter.policy = str((folder or Path.cwd()) / policy)
    layer_object = raw.get("object") or {}
    if "shape" in layer_object and layer_object["shape"] != parent.object.shape:
        sizes = SHAPE_SIZES.get(layer_object["shape"])
        if sizes is not None:  # An unknown shape is reported by validate().
            if "size" not in layer_object:
                scenario.object.size = sizes[0]
            if "length" not in layer_object:
                scenario.object.length = sizes[1]
    return scenario


def _field_types(schema) -> dict:
    if isinstance(schema, type) and dc.is_dataclass(schema):
        return typing.get_type_hints(schema)
    fields = getattr(schema, "__fields__", None)  # Drake's own config structs.
    return {f.name: None for f in fields} if fields is not None else {}


def _check_layer(raw, schema, prefix: str, where: str) -> None:
    """Raises ConfigError naming the block of the first unknown key (with the closest
    known one) or wrongly typed value in the YAML mapping `raw` of dataclass `schema`."""
    types = _field_types(schema)
    if not types:
        return
    block = prefix.rstrip(".") or "the scenario"
    if not isinstance(raw, dict):
        raise ConfigError(f"scenario {where}: {block} must be a mapping (key: value), "
                          f"got {raw!r}")
    for key, value in raw.items():
        name = f"{prefix}{key}"
        if key not in types:
            close = difflib.get_close_matches(str(key), list(types), n=1)
            hint = (f"; did you mean {prefix}{close[0]}?" if close else
                    f"; {block} has {', '.join(types)}")
            raise ConfigError(f"scenario {where}: unknown key {name}{hint}")
        kind = types[key]
        if kind is None:
            continue
        if isinstance(kind, type) and (dc.is_dataclass(kind) or hasattr(kind, "__fields__")):
            if kind is not Transform:  # Transform's YAML (tags, variants) is Drake's.
                _check_layer(value, kind, f"{name}.", where)
            continue
        _check_value(name, value, kind, where)


def _check_value(name: str, value, kind, where: str) -> None:
    """Raises ConfigError if `value` (from YAML) cannot be a `kind` (float, int, str, bool,
    list[...] of those, or Optional of one); other kinds are left to Drake."""
    args = typing.get_args(kind)
    if type(None) in args:
        if value is None:
            return
        rest = [a for a in args if a is not type(None)]
        if len(rest) != 1:
            return
        kind, args = rest[0], typing.get_args(rest[0])
    origin = typing.get_origin(kind)
    if origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"scenario {where}: {name} must be a list, got {value!r}")
        for i, item in enumerate(value):
            _check_value(f"{name}[{i}]", item, args[0] if args else None, where)
        return
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is float and not number:
        raise ConfigError(f"scenario {where}: {name} must be a number, got {value!r}")
    if kind is int and not (isinstance(value, int) and not isinstance(value, bool)):
        raise ConfigError(f"scenario {where}: {name} must be an integer, got {value!r}")
    if kind is bool and not isinstance(value, bool):
        raise ConfigError(f"scenario {where}: {name} must be true or false, got {value!r}")
    if kind is str and not isinstance(value, str):
        raise ConfigError(f"scenario {where}: {name} must be a string, got {value!r}")


def DumpScenario(scenario: Scenario) -> str:
    """Returns the YAML text of `scenario` (round-trips through LoadScenario)."""
    return yaml_dump_typed(scenario)
