"""`dart-drake train`: stable-baselines3 PPO for the LMPC parameter adapter.

Vectorised envs run in subprocesses, or with ``backend="ray"`` in Ray actors on a local Ray
or a joined cluster (`dart_drake.rl.ray_vec_env`); each builds its own Drake diagrams. The
run writes ``DIR/progress.csv`` (SB3's CSV logger), ``DIR/learning_curve.png``, periodic
checkpoints ``DIR/checkpoints/ppo_*.zip`` (``--resume`` continues from the newest), the
final SB3 model ``DIR/ppo_final.zip`` and the actor exported (`from_sb3`) as
``DIR/policy.pt`` in dart_drake's safe format (`dart_drake.systems.policy`), which
``dart-drake run --method lmpc --policy DIR/policy.pt`` uses (or a scenario naming it in
``ppo_adapter.policy``). The policy's metadata and ``DIR/train.json`` hold the same recipe
(`dart_drake.rl.provenance`: command, settings, step budget, seed, backend, commit, library
versions).
"""

import contextlib
import dataclasses as dc
import math
import time
from pathlib import Path

import numpy as np

from dart_drake.files import check_writable, write_json
from dart_drake.names import TEACHERS
from dart_drake.ray_cluster import BACKENDS, check_ray_installed, ray_session
from dart_drake.scenario import ConfigError


@dc.dataclass
class TrainConfig:
    """PPO settings (the paper's lr 3e-4, value coefficient 0.5, entropy 0.01; the authors'
    2x64 tanh MLPs, clip 0.2, gamma 0.99, GAE 0.95).

    ``max_wall_minutes`` > 0 stops training at the first rollout boundary after that much
    wall time (whatever ``timesteps`` says): a budget that holds on a loaded machine too.
    ``reward_w_psi``, ``reward_w_fine`` and ``reward_w_fit`` are the reward's cost of
    adapting, the weight of its 5 mm-wide precision term and its cost of the model's
    prediction error (`RewardConfig.w_psi`, ``w_fine``, ``w_fit``; 0 = off).
    ``backend`` is where the ``workers`` envs run: "local" (subprocesses; one worker runs
    in process) or "ray" (one Ray actor each, one CPU each; on the cluster at
    ``ray_address``, or a local Ray when it is ""). Either gives the same rollouts.

    ``teacher`` "identifier" starts PPO from a clone of `IdentifierTeacher` (the adapter
    must observe the identifier, ``ppo_adapter.identifier``): `clone_teacher` runs the
    teacher (with Gaussian action noise ``bc_noise``) for ``bc_steps`` env steps, fits the
    actor's mean to its actions by least squares over those observations and
    ``bc_augment`` copies of each with the psi and identifier entries redrawn, the critic
    to the discounted returns of those steps, and sets the action std to ``bc_std``;
    ``timesteps`` PPO steps follow (0: the clone is the policy). Both step counts are
    budgets: the same command gives the same policy on any machine.
    """

    timesteps: int = 200_000
    workers: int = 2
    seed: int = 0
    learning_rate: float = 3e-4
    vf_coef: float = 0.5
    ent_coef: float = 0.01
    n_steps: int = 512
    batch_size: int = 64
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    net_arch: list[int] = dc.field(default_factory=lambda: [64, 64])
    checkpoint_every: int = 20_000
    eval_every: int = 20_000
    eval_episodes: int = 3
    episode_seconds: float = 6.0
    progress_bar: bool = True
    max_wall_minutes: float = 0.0
    reward_w_psi: float = 0.0
    reward_w_fine: float = 0.0
    reward_w_fit: float = 0.0
    backend: str = "local"
    ray_address: str = ""
    teacher: str = ""
    bc_steps: int = 4096
    bc_noise: float = 0.3
    bc_augment: int = 8
    bc_epochs: int = 40
    bc_std: float = 0.1

    def validate(self) -> None:
        """Raises `ConfigError` for a bad value (before anything starts)."""
        if self.workers <= 0 or self.timesteps < 0 or (self.timesteps == 0
                                                        and not self.teacher):
            raise ConfigError(f"--timesteps must be > 0 (>= 0 with --teacher) and --workers "
                              f"> 0, got {self.timesteps}, {self.workers}")
        if self.teacher not in TEACHERS:
            raise ConfigError(f"--teacher must be one of {TEACHERS}, got {self.teacher!r}")
        if self.teacher and (self.bc_steps <= 0 or self.bc_epochs <= 0 or self.bc_augment < 0
                             or not self.bc_std > 0 or not self.bc_noise >= 0):
            raise ConfigError(f"--bc-steps and the cloning settings must be positive, got "
                              f"bc_steps {self.bc_steps}, bc_epochs {self.bc_epochs}, "
                              f"bc_augment {self.bc_augment}, bc_std {self.bc_std}, "
                              f"bc_noise {self.bc_noise}")
        if self.backend not in BACKENDS:
            raise ConfigError(f"--backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.ray_address and self.backend != "ray":
            raise ConfigError(f"--ray-address {self.ray_address!r} needs --backend ray")
        if self.backend == "ray":
            check_ray_installed()

    def reward_weights(self) -> dict:
        """The `RewardConfig` fields this run sets."""
        return {"w_psi": self.reward_w_psi, "w_fine": self.reward_w_fine,
                "w_fit": self.reward_w_fit}


def smoke_config() -> TrainConfig:
    """A tiny run that exercises everything end to end in well under two minutes."""
    return TrainConfig(timesteps=256, workers=1, n_steps=128, batch_size=64, n_epochs=2,
                       checkpoint_every=128, eval_every=128, eval_episodes=1,
                       episode_seconds=0.8, progress_bar=False)


def from_sb3(model, metadata: dict, vec_normalize=None, backend: str = "numpy"
             ):
    """A :class:`PolicyHandle` with the actor of a stable-baselines3 PPO model.

    Copies ``policy.mlp_extractor.policy_net`` and ``policy.action_net`` (the Gaussian
    mean); the value network and log_std are dropped. ``stable_baselines3`` itself is not
    imported, so this works wherever the model object exists.

    Args:
        model: An SB3 ``PPO`` (or its ``ActorCriticPolicy``) with a flat Box observation, the
            default ``FlattenExtractor``, a diagonal Gaussian without squashing and a Box
            action space of [-1, 1] (the adapter clips actions to it).
        metadata: At least ``parameter_names``; architecture entries are filled in.
        vec_normalize: Optional SB3 ``VecNormalize`` used in training: its observation
            statistics become ``obs_mean``, ``obs_std`` = sqrt(var + epsilon), ``obs_clip``.
        backend: See :class:`PolicyHandle`.

    Raises:
        PolicyError: for an unsupported policy structure.
    """
    from torch import nn

    from dart_drake.systems.policy import PolicyError, PolicyHandle, PolicyNetwork

    policy = getattr(model, "policy", model)
    where = f"from SB3 {type(policy).__name__}"

    def _fail(where, message):
        raise PolicyError(f"policy {where}: {message}")

    extractor = getattr(getattr(policy, "mlp_extractor", None), "policy_net", None)
    action_net = getattr(policy, "action_net", None)
    if not isinstance(extractor, nn.Sequential) or not isinstance(action_net, nn.Linear):
        _fail(where, "expected an ActorCriticPolicy with mlp_extractor.policy_net "
                     "(nn.Sequential) and action_net (nn.Linear)")
    features = getattr(policy, "pi_features_extractor", None) or getattr(
        policy, "features_extractor", None)
    if type(features).__name__ != "FlattenExtractor":
        _fail(where, f"only the default FlattenExtractor is supported, got "
                     f"{type(features).__name__}")
    obs_space = getattr(policy, "observation_space", None)
    if obs_space is None or len(getattr(obs_space, "shape", ()) or ()) != 1:
        _fail(where, f"needs a flat Box observation space, got {obs_space!r}")
    if getattr(policy, "squash_output", False):
        _fail(where, "squashed (tanh) action outputs are not supported")
    dist = type(getattr(policy, "action_dist", None)).__name__
    if dist != "DiagGaussianDistribution":
        _fail(where, f"needs a DiagGaussianDistribution, got {dist}")
    act_space = getattr(policy, "action_space", None)
    low, high = getattr(act_space, "low", None), getattr(act_space, "high", None)
    if low is None or not (np.all(np.asarray(low) == -1.0) and np.all(np.asarray(high) == 1.0)):
        _fail(where, f"needs a Box(-1, 1) action space, got {act_space!r}")
    linears = [m for m in extractor if isinstance(m, nn.Linear)]
    acts = [m for m in extractor if not isinstance(m, nn.Linear)]
    names = {nn.Tanh: "tanh", nn.ReLU: "relu"}
    kinds = {names.get(type(m)) for m in acts}
    if len(acts) != len(linears) or len(kinds) > 1 or None in kinds:
        _fail(where, f"policy_net must alternate Linear and one of Tanh/ReLU, got {extractor}")
    activation = kinds.pop() if kinds else "tanh"
    network = PolicyNetwork(int(obs_space.shape[0]), action_net.out_features,
                            [m.out_features for m in linears], activation)
    state = {f"policy_net.{k}": v for k, v in extractor.state_dict().items()}
    state.update({f"action_net.{k}": v for k, v in action_net.state_dict().items()})
    try:
        network.load_state_dict({k: v.detach().cpu().float() for k, v in state.items()})
    except RuntimeError as e:
        _fail(where, f"weights do not fit a {network.architecture()} network: {e}")
    meta = dict(metadata)
    if vec_normalize is not None and getattr(vec_normalize, "norm_obs", False):
        rms = vec_normalize.obs_rms
        meta["obs_mean"] = np.asarray(rms.mean, dtype=float).tolist()
        meta["obs_std"] = np.sqrt(np.asarray(rms.var, dtype=float)
                                  + float(vec_normalize.epsilon)).tolist()
        meta["obs_clip"] = float(vec_normalize.clip_obs)
    return PolicyHandle(network, meta, backend=backend)


def training_env_config(config: TrainConfig):
    """The `TrainingEnvConfig` of a run's workers: its episode length and reward weights."""
    from dart_drake.rl.env import TrainingEnvConfig
    from dart_drake.systems.reward import RewardConfig
    return TrainingEnvConfig(episode_seconds=config.episode_seconds,
                             reward=RewardConfig(**config.reward_weights()))


def _make_env_fn(rank: int, seed: int, env_config, scenario_file=None, scenario_yaml=None):
    """The factory of worker `rank`'s env, from a scenario file or (for workers on other
    machines) the scenario's YAML text."""
    def _init():
        from stable_baselines3.common.monitor import Monitor

        from dart_drake.rl.env import make_training_env
        from dart_drake.scenario import LoadScenario
        scenario = (LoadScenario(data=scenario_yaml) if scenario_yaml is not None
                    else LoadScenario(scenario_file))
        env = make_training_env(scenario, env_config)
        env.reset(seed=seed + 1000 * rank)
        return Monitor(env)
    return _init


@contextlib.contextmanager
def training_vec_env(config: TrainConfig, scenario, env_config, scenario_file):
    """The run's SB3 vector env of ``config.workers`` envs on ``config.backend``, closed at
    the end (with the local Ray, if it started one).

    Raises:
        ConfigError: Ray cannot be started or joined, or the cluster has fewer CPUs than
            workers (the actors would wait for them forever).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv
    with contextlib.ExitStack() as stack:
        if config.backend == "ray":
            ray = stack.enter_context(ray_session(config.ray_address, config.workers))
            cpus = ray.cluster_resources().get("CPU", 0)
            if cpus < config.workers:
                raise ConfigError(f"--workers {config.workers} needs {config.workers} CPUs on "
                                  f"the Ray cluster (--ray-address {config.ray_address!r}), "
                                  f"it has {cpus:g}")
            from dart_drake.rl.ray_vec_env import RayVecEnv
            from dart_drake.scenario import DumpScenario
            text = DumpScenario(scenario)
            vec = RayVecEnv([_make_env_fn(i, config.seed, env_config, scenario_yaml=text)
                             for i in range(config.workers)])
        else:
            fns = [_make_env_fn(i, config.seed, env_config, scenario_file)
                   for i in range(config.workers)]
            vec = (SubprocVecEnv(fns, start_method="spawn") if config.workers > 1
                   else DummyVecEnv(fns))
        stack.callback(vec.close)
        yield vec


def _WallTimeLimit(seconds: float):
    """An SB3 callback that ends training once ``seconds`` of wall time have passed (the
    rollout being collected is dropped; every completed update is kept)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class WallTimeLimit(BaseCallback):
        def _on_training_start(self) -> None:
            self._start = time.perf_counter()

        def _on_step(self) -> bool:
            return time.perf_counter() - self._start < seconds

    return WallTimeLimit()


def progress_bar_available() -> bool:
    """Whether SB3's progress bar can run (it needs tqdm and rich, not installed with
    dart_drake[train])."""
    import importlib.util
    return all(importlib.util.find_spec(name) is not None for name in ("tqdm", "rich"))


def clone_teacher(model, vec, teacher, adapter, config: TrainConfig) -> dict:
    """Behaviour cloning of ``teacher`` into the PPO ``model``'s actor and critic
    (`TrainConfig`'s docstring); returns what it did (steps, samples, the actor's mean
    squared action error on a tenth of the samples kept out of the fit, the value fit's)."""
    import torch
    rng = np.random.default_rng(config.seed)
    torch.manual_seed(config.seed)
    policy = model.policy
    n_env = vec.num_envs
    obs = vec.reset()
    observations, rewards, dones = [], [], []
    for _ in range(int(math.ceil(config.bc_steps / n_env))):
        actions = np.stack([teacher(o) for o in obs])
        actions = np.clip(actions + config.bc_noise * rng.standard_normal(actions.shape),
                          -1.0, 1.0)
        observations.append(obs)
        obs, reward, done, _ = vec.step(actions)
        rewards.append(reward)
        dones.append(done)
    observations = np.asarray(observations)  # (T, n_env, obs_dim)
    returns = np.zeros_like(np.asarray(rewards, dtype=float))
    running = np.zeros(n_env)
    for k in range(len(rewards) - 1, -1, -1):
        running = rewards[k] + config.gamma * running * (1.0 - dones[k])
        returns[k] = running
    visited = observations.reshape(-1, observations.shape[-1])
    # Copies with the entries the teacher reads redrawn: it must answer for every psi and
    # estimate, not only for the ones its own rollouts visit.
    c = adapter.config
    start = c.frame_size * c.history
    names = adapter.model.parameter_names()
    mu_columns = [start + names.index(n) for n in adapter.adapted_names
                  if n in ("mu_x", "mu_y")]
    psi_max_mu = float(adapter.model.psi_max[names.index("mu_x")])
    copies = [visited]

    def draw(n):  # mu log-uniform over 0.01-0.6, normalised as the observation holds it
        return 2.0 * np.exp(rng.uniform(np.log(0.01), np.log(0.6), n)) / psi_max_mu - 1.0

    for _ in range(config.bc_augment):
        x = visited.copy()
        for column in mu_columns:
            x[:, column] = draw(len(x))
        x[:, -2] = draw(len(x))
        x[:, -1] = rng.uniform(0.0, 1.2, len(x))
        copies.append(x)
    X = np.concatenate(copies)
    Y = np.stack([teacher(o) for o in X])
    order = rng.permutation(len(X))
    test, fit = order[:len(X) // 10], order[len(X) // 10:]

    def actor(x):
        features = policy.extract_features(x, policy.pi_features_extractor)
        return policy.action_net(policy.mlp_extractor.forward_actor(features))

    def critic(x):
        features = policy.extract_features(x, policy.vf_features_extractor)
        return policy.value_net(policy.mlp_extractor.forward_critic(features)).squeeze(-1)

    def fit_net(net, params, inputs, targets, train_rows, test_rows):
        inputs = torch.as_tensor(inputs, dtype=torch.float32)
        targets = torch.as_tensor(targets, dtype=torch.float32)
        optimiser = torch.optim.Adam(params, lr=1e-3)
        for _ in range(config.bc_epochs):
            for batch in np.array_split(rng.permutation(train_rows),
                                        max(1, len(train_rows) // 256)):
                optimiser.zero_grad()
                loss = torch.mean((net(inputs[batch]) - targets[batch]) ** 2)
                loss.backward()
                optimiser.step()
        with torch.no_grad():
            return float(torch.mean((net(inputs[test_rows]) - targets[test_rows]) ** 2))

    actor_params = [*policy.mlp_extractor.policy_net.parameters(),
                    *policy.action_net.parameters()]
    actor_mse = fit_net(actor, actor_params, X, Y, fit, test)
    V_obs, V_ret = visited, returns.reshape(-1)
    v_order = rng.permutation(len(V_obs))
    critic_params = [*policy.mlp_extractor.value_net.parameters(),
                     *policy.value_net.parameters()]
    with torch.no_grad():  # Start from the mean return: its scale is far from 0.
        policy.value_net.bias.fill_(float(np.mean(V_ret)))
    critic_mse = fit_net(critic, critic_params, V_obs, V_ret, v_order[len(V_obs) // 10:],
                         v_order[:len(V_obs) // 10])
    with torch.no_grad():
        policy.log_std.fill_(math.log(config.bc_std))
    return {"teacher": config.teacher, "env_steps": int(len(visited)),
            "samples": int(len(X)), "actor_test_mse": actor_mse,
            "teacher_action_variance": float(np.var(Y[test])),
            "critic_test_mse": critic_mse, "return_variance": float(np.var(V_ret))}


def plot_learning_curve(csv_path: Path, out: Path) -> Path | None:
    """PNG of the mean episode return vs timesteps from SB3's progress.csv."""
    import csv

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = []
    if csv_path.exists():
        with open(csv_path, newline="") as f:
            rows = list(csv.DictReader(f))
    pts = [(float(r["time/total_timesteps"]), float(r["rollout/ep_rew_mean"]))
           for r in rows if r.get("rollout/ep_rew_mean") not in (None, "")]
    if not pts:
        return None
    x, y = zip(*pts)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(x, y, marker=".")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean episode return")
    ax.set_title("LMPC adapter: PPO learning curve")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def train(config: TrainConfig, out_dir: Path, scenario_file="default",
          resume: bool = False, command=None) -> dict:
    """Trains PPO and exports the policy. Returns a summary dict (also DIR/train.json) whose
    ``recipe`` (`training_recipe`; `command` is the command line, when run from one) the
    policy's metadata holds too, as ``provenance``."""
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
        from stable_baselines3.common.logger import configure
        from stable_baselines3.common.vec_env import DummyVecEnv
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ConfigError("training needs stable-baselines3 and gymnasium "
                          "(pip install dart_drake[train])") from e
    import torch

    from dart_drake.closed_loop import MakeClosedLoop
    from dart_drake.rl.provenance import training_recipe
    from dart_drake.scenario import LoadScenario
    from dart_drake.systems.policy import save_policy
    config.validate()
    if config.progress_bar and not progress_bar_available():
        # SB3's bar needs tqdm and rich (its [extra]); the stdout log says as much.
        config = dc.replace(config, progress_bar=False)
    out_dir = Path(out_dir)
    check_writable(out_dir, "training directory", directory=True)
    torch.set_num_threads(1)
    env_config = training_env_config(config)
    scenario = LoadScenario(scenario_file)
    with training_vec_env(config, scenario, env_config, scenario_file) as vec:
        eval_env = DummyVecEnv([_make_env_fn(99, config.seed + 7, env_config, scenario_file)])
        checkpoints = out_dir / "checkpoints"
        latest = sorted(checkpoints.glob("ppo_*_steps.zip"),
                        key=lambda p: int(p.stem.split("_")[-2])) if resume else []
        if latest:
            model = PPO.load(latest[-1], env=vec, device="cpu")
            print(f"resuming from {latest[-1]}")
        else:
            model = PPO(
                "MlpPolicy", vec, learning_rate=config.learning_rate, n_steps=config.n_steps,
                batch_size=config.batch_size, n_epochs=config.n_epochs, gamma=config.gamma,
                gae_lambda=config.gae_lambda, clip_range=config.clip_range,
                ent_coef=config.ent_coef, vf_coef=config.vf_coef, seed=config.seed,
                device="cpu", verbose=0,
                policy_kwargs=dict(net_arch=dict(pi=list(config.net_arch),
                                                 vf=list(config.net_arch)),
                                   activation_fn=torch.nn.Tanh))
        model.set_logger(configure(str(out_dir), ["csv", "stdout"] if not config.progress_bar
                                   else ["csv"]))
        per_worker = max(1, config.checkpoint_every // config.workers)
        callbacks = [
            CheckpointCallback(save_freq=per_worker, save_path=str(checkpoints),
                               name_prefix="ppo"),
            EvalCallback(eval_env, n_eval_episodes=config.eval_episodes,
                         eval_freq=max(1, config.eval_every // config.workers),
                         log_path=str(out_dir / "eval"), deterministic=True, verbose=0),
        ]
        if config.max_wall_minutes > 0:
            callbacks.append(_WallTimeLimit(60.0 * config.max_wall_minutes))
        # The adapter's own metadata (observation layout, psi names) goes with the weights,
        # and the recipe, taken before training (the commit and versions it starts from).
        probe = MakeClosedLoop(dc.replace(scenario, station="gimbal"), "lmpc",
                               external_action=True)  # Kept: it owns the adapter.
        recipe = training_recipe(
            config, scenario=scenario, scenario_source=scenario_file,
            adapter_config=probe.parameter_source.config, env_config=env_config,
            command=command, resumed_from=latest[-1] if latest else None)
        start = time.perf_counter()
        cloning = None
        if config.teacher and not latest:
            from dart_drake.systems.ppo_adapter import IdentifierTeacher
            adapter = probe.parameter_source
            try:
                teacher = IdentifierTeacher(adapter.model, adapter.config)
            except ValueError as e:
                raise ConfigError(f"--teacher {config.teacher}: {e}") from None
            cloning = clone_teacher(model, vec, teacher, adapter, config)
            cloning["wall_time_s"] = time.perf_counter() - start
            print(f"cloned the {config.teacher} teacher: {cloning}")
            save_policy(out_dir / "policy_clone.pt", from_sb3(model, {
                **adapter.policy_metadata(seed=config.seed, timesteps=0,
                                          wall_time_s=cloning["wall_time_s"]),
                "provenance": {**recipe, "cloning": cloning, "timesteps_done": 0}}))
        if config.timesteps > 0:
            model.learn(total_timesteps=config.timesteps, callback=callbacks,
                        progress_bar=config.progress_bar, reset_num_timesteps=not latest)
        wall = time.perf_counter() - start
        eval_env.close()
    model.save(out_dir / "ppo_final.zip")
    recipe["timesteps_done"] = int(model.num_timesteps)
    if cloning is not None:
        recipe["cloning"] = cloning
    metadata = probe.parameter_source.policy_metadata(
        seed=config.seed, timesteps=int(model.num_timesteps), wall_time_s=wall)
    handle = from_sb3(model, {**metadata, "provenance": recipe})
    policy_path = save_policy(out_dir / "policy.pt", handle)
    curve = plot_learning_curve(out_dir / "progress.csv", out_dir / "learning_curve.png")
    summary = {"timesteps": int(model.num_timesteps), "wall_time_s": wall,
               "steps_per_second": model.num_timesteps / wall if wall else float("nan"),
               "policy": str(policy_path), "learning_curve": str(curve) if curve else None,
               "config": dc.asdict(config), "recipe": recipe}
    write_json(out_dir / "train.json", summary, "training directory")
    return summary


def bench_train(scenario_file="default", steps: int = 60, seconds: float = 3.0,
                worker_counts=(1, 2)) -> dict:
    """`dart-drake bench train`: training throughput and the LMPC loop's speed.

    Prints env steps per second through SB3's vector envs for each of ``worker_counts``
    (1: in process, ``DummyVecEnv``; more: ``SubprocVecEnv``, one process each, as `train`
    runs them), stepping random actions for ``steps`` steps per worker after one warm-up
    episode reset, and the real-time factor of an LMPC episode of ``seconds`` on the gimbal
    station with the policy the scenario names (``ppo_adapter.policy``; when there is no
    such file, the adapter held at zero action through the training loop's external action
    port). ``speedup_N_workers`` is over 1 worker. Worker ``rank`` gets the same env (object,
    goal) in every count, so a larger count adds envs. SB3 steps its envs in lockstep, so a
    step of N workers takes as long as its slowest env's; more workers than cores let the
    operating system fill one env's wait with another's work.

    Returns:
        {"env_steps_per_s_N_worker(s)" and, for N > 1, "speedup_N_workers" per count,
         "env_step_sim_s", "lmpc_loop_realtime_factor", "lmpc_policy"}; the default counts
        give "env_steps_per_s_1_worker", "env_steps_per_s_2_workers", "speedup_2_workers".

    Raises:
        ConfigError: ``worker_counts`` does not start at 1 or is not increasing.
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from dart_drake.controllers import policy_file
    from dart_drake.episode import run_episode
    from dart_drake.rl.env import TrainingEnvConfig
    from dart_drake.scenario import LoadScenario

    def rate(workers: int) -> float:
        fns = [_make_env_fn(i, 0, TrainingEnvConfig(episode_seconds=1e3), scenario_file)
               for i in range(workers)]
        vec = (SubprocVecEnv(fns, start_method="spawn") if workers > 1 else DummyVecEnv(fns))
        try:
            vec.reset()
            rng = np.random.default_rng(0)
            start = time.perf_counter()
            for _ in range(steps):
                vec.step(rng.uniform(-1, 1, (workers,) + vec.action_space.shape))
            return workers * steps / (time.perf_counter() - start)
        finally:
            vec.close()

    counts = tuple(worker_counts)
    if (not counts or counts[0] != 1 or any(int(n) != n for n in counts)
            or list(counts) != sorted(set(counts))):
        raise ConfigError("--workers must be increasing whole numbers starting at 1, got "
                          f"{','.join(str(n) for n in counts) or 'none'}")
    rates = {n: rate(int(n)) for n in counts}
    base = LoadScenario(scenario_file)
    scenario = dc.replace(base, station="gimbal", duration=float(seconds))
    try:
        path = policy_file(scenario)
    except ConfigError:
        path = None
    if path is not None:
        log = run_episode(scenario, "lmpc")
        # The name the scenario gives (package://...), not this machine's path.
        rtf, used = log.sim_time_s / log.wall_time_s, scenario.ppo_adapter.policy
    else:
        from dart_drake.rl.env import make_training_env
        env = make_training_env(scenario, TrainingEnvConfig(episode_seconds=seconds))
        env.reset(seed=0)
        start = time.perf_counter()
        n = 0
        while True:
            n += 1
            _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
            if terminated or truncated:
                break
        dt = base.ppo_adapter.update_every * base.plant_config.time_step
        rtf, used = n * dt / (time.perf_counter() - start), "none (zero action)"
    one = rates[1]
    figures = {}
    for n, r in rates.items():
        figures[f"env_steps_per_s_{n}_worker{'s' if n > 1 else ''}"] = r
        if n > 1:
            figures[f"speedup_{n}_workers"] = r / one if one else float("nan")
    return {**figures,
            "env_step_sim_s": base.ppo_adapter.update_every * base.plant_config.time_step,
            "lmpc_loop_realtime_factor": rtf, "lmpc_policy": used}
