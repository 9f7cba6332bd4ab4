"""The LMPC training environment: `pydrake.gym.DrakeGymEnv` over the closed loop.

Each episode builds a fresh LMPC closed loop (pydrake diagrams do not pickle, so every
subprocess worker builds its own) on the gimbal station by default, domain-randomised over
the paper's 18 configurations (shape x mass x friction) and a goal sampled at radius
0.08-0.12 m with a uniform angle. The PPO adapter runs in external-action mode: the env's
action is the adapter's ``action`` input (d_eta / step_bound in [-1, 1]^n_psi), the
observation is the adapter's ``observation`` output, and one env step is one adapter update
(``update_every`` plant steps). The reward is the paper's (`TrayReward`); an episode ends
when the object leaves the tray (reward -off_tray_penalty) or after ``episode_seconds``.
The env owns its reward and its monitor: `reward_wiring` adds the reward beside the closed
loop through `MakeClosedLoop`'s ``prebuild_callback``, and the episode's `EpisodeMonitor`
ends it.
"""

import dataclasses as dc

import numpy as np
from pydrake.systems.analysis import Simulator

from dart_drake.closed_loop import MakeClosedLoop
from dart_drake.episode import EpisodeMonitor
from dart_drake.grid import FRICTIONS, GOAL_RADIUS, MASSES, grid_object, sample_goal
from dart_drake.names import SHAPES
from dart_drake.scenario import LoadScenario, Scenario
from dart_drake.systems.reward import RewardConfig, TrayReward


@dc.dataclass
class TrainingEnvConfig:
    """Attributes:
        station: "gimbal" (default, fast) or "dual_arm".
        episode_seconds: simulated seconds per training episode.
        goal_radius: [min, max] radius of the sampled goals (m).
        shapes, masses, frictions: the randomisation grid (the paper's 18 configurations).
        nominal_friction: the friction coefficient of the MPC's nominal model in every
            episode (``model.friction``): the policy must adapt psi to objects whose true
            friction is 0.5-2x this; a negative value gives the model the true friction.
        reward: the reward.
    """

    station: str = "gimbal"
    episode_seconds: float = 6.0
    goal_radius: list[float] = dc.field(default_factory=lambda: list(GOAL_RADIUS))
    shapes: list[str] = dc.field(default_factory=lambda: list(SHAPES))
    masses: list[float] = dc.field(default_factory=lambda: list(MASSES))
    frictions: list[float] = dc.field(default_factory=lambda: list(FRICTIONS))
    nominal_friction: float = 0.1
    reward: RewardConfig = dc.field(default_factory=RewardConfig)


def randomized_scenario(base: Scenario, config: TrainingEnvConfig,
                        rng: np.random.Generator) -> Scenario:
    """`base` with a random configuration from the grid and a random goal."""
    s = dc.replace(base, station=config.station, model=dc.replace(base.model))
    if config.nominal_friction >= 0:
        s.model.friction = float(config.nominal_friction)
    shape = config.shapes[rng.integers(len(config.shapes))]
    mass = config.masses[rng.integers(len(config.masses))]
    friction = config.frictions[rng.integers(len(config.frictions))]
    s.object = grid_object(base.object, shape, mass, friction)
    s.goal = sample_goal(rng, config.goal_radius)
    s.duration = config.episode_seconds
    return s


def reward_wiring(config: RewardConfig, period: float, scenario: Scenario):
    """A `MakeClosedLoop` ``prebuild_callback`` that adds a `TrayReward` (one step every
    `period` s) fed by the loop's estimator, goal, MPC and, for the psi terms, its PPO
    adapter, and exports its ``reward`` output."""

    def add_reward(builder) -> None:
        estimator = builder.GetSubsystemByName("object_state_estimator")
        goal = builder.GetSubsystemByName("goal")
        mpc = builder.GetSubsystemByName("mpc")
        adapter = (builder.GetSubsystemByName("ppo_adapter")
                   if builder.HasSubsystemNamed("ppo_adapter") else None)
        uses_psi = config.w_psi > 0 or config.w_fit > 0
        reference = (None if adapter is None or not uses_psi else (
            adapter.model.nominal_parameters(), adapter.model.psi_max,
            [adapter.model.parameter_names().index(n) for n in adapter.adapted_names]))
        predictor = adapter.prediction_error if adapter is not None else None
        reward_system = builder.AddNamedSystem("reward", TrayReward(
            config, period, scenario.tray.half_extents(), reference, predictor))
        if reference is not None:
            builder.Connect(adapter.GetOutputPort("parameters"),
                            reward_system.GetInputPort("parameters"))
        builder.Connect(estimator.GetOutputPort("object_state"),
                        reward_system.GetInputPort("object_state"))
        builder.Connect(goal.get_output_port(0), reward_system.GetInputPort("goal"))
        builder.Connect(mpc.GetOutputPort("tilt_command"),
                        reward_system.GetInputPort("tilt_command"))
        builder.ExportOutput(reward_system.GetOutputPort("reward"), "reward")

    return add_reward


def make_training_env(base: Scenario | None = None,
                      config: TrainingEnvConfig | None = None):
    """A gymnasium env (DrakeGymEnv) for training the PPO adapter."""
    import gymnasium as gym
    from pydrake.gym import DrakeGymEnv
    base = base if base is not None else LoadScenario("default")
    config = config or TrainingEnvConfig()
    adapter_config = base.ppo_adapter
    env_dt = adapter_config.update_every * base.plant_config.time_step
    probe = MakeClosedLoop(dc.replace(base, station="gimbal"), "lmpc", external_action=True)
    obs_dim = probe.diagram.GetOutputPort("observation").size()
    act_dim = probe.diagram.GetInputPort("action").size()
    del probe

    def make_simulator(generator):
        rng = np.random.default_rng(int(generator()))
        scenario = randomized_scenario(base, config, rng)
        loop = MakeClosedLoop(scenario, "lmpc", external_action=True,
                              prebuild_callback=reward_wiring(config.reward, env_dt, scenario),
                              log=False)  # Nothing reads the loop's 500 Hz logs here.
        simulator = Simulator(loop.diagram)
        simulator.set_monitor(EpisodeMonitor(loop, simulator.get_mutable_context()))
        simulator.Initialize()
        return simulator

    def reward(system, context):
        return float(system.GetOutputPort("reward").Eval(context)[0])

    def reset_handler(simulator, context, seed):
        simulator.Initialize()

    env = DrakeGymEnv(
        simulator=make_simulator, time_step=env_dt,
        action_space=gym.spaces.Box(-1.0, 1.0, shape=(act_dim,), dtype=np.float64),
        observation_space=gym.spaces.Box(-np.inf, np.inf, shape=(obs_dim,),
                                         dtype=np.float64),
        reward=reward, action_port_id="action", observation_port_id="observation",
        reset_handler=reset_handler)
    max_steps = int(round(config.episode_seconds / env_dt))
    return gym.wrappers.TimeLimit(env, max_episode_steps=max_steps)
