"""A stable-baselines3 `VecEnv` whose sub-envs each live in a Ray actor: `dart-drake train
--backend ray` spreads PPO's rollouts over the machines of a Ray cluster.

Neither library ships one: SB3's vector envs are in-process or local subprocesses, and
Ray's remote envs (RLlib's ``remote_worker_envs``) feed RLlib's own algorithms, while
training stays SB3 PPO, so the policy file and the run directory do not change. `RayVecEnv`
behaves as SB3's ``SubprocVecEnv`` does: an episode that ends resets its env at once, the
step returns the first observation of the next episode and the info holds the last one as
``terminal_observation`` and ``TimeLimit.truncated``; ``seed``/``set_options`` take effect
at the next `reset`. `step_async` sends each actor its action; `step_wait` gathers them with
``ray.get``. Ray runs one actor's calls in the order they were made.
"""

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv


class EnvWorker:
    """One sub-env as its Ray actor runs it (a plain class, so it also runs in process).

    Args:
        env_fn: Builds the gymnasium env (called once, inside the actor; pydrake
            diagrams do not pickle, so each actor builds its own).
    """

    def __init__(self, env_fn: Callable):
        self.env = env_fn()
        # As SB3's subprocess worker: a step that does not end an episode reports the
        # info of the env's latest reset.
        self.reset_info: dict = {}

    def spaces(self):
        return self.env.observation_space, self.env.action_space

    def step(self, action):
        """(observation, reward, done, info, reset info), resetting an episode that ended."""
        observation, reward, terminated, truncated, info = self.env.step(action)
        done = terminated or truncated
        info["TimeLimit.truncated"] = truncated and not terminated
        if done:
            info["terminal_observation"] = observation
            observation, self.reset_info = self.env.reset()
        return observation, reward, done, info, self.reset_info

    def reset(self, seed, options):
        observation, self.reset_info = self.env.reset(
            seed=seed, **({"options": options} if options else {}))
        return observation, self.reset_info

    def render(self):
        return self.env.render()

    def has_attr(self, name: str) -> bool:
        try:
            self.env.get_wrapper_attr(name)
        except AttributeError:
            return False
        return True

    def get_attr(self, name: str):
        return self.env.get_wrapper_attr(name)

    def set_attr(self, name: str, value) -> None:
        setattr(self.env, name, value)

    def env_method(self, name: str, args, kwargs):
        return self.env.get_wrapper_attr(name)(*args, **kwargs)

    def is_wrapped(self, wrapper_class) -> bool:
        from stable_baselines3.common.env_util import is_wrapped
        return is_wrapped(self.env, wrapper_class)

    def close(self) -> None:
        self.env.close()


def _stack(observations: Sequence, space: spaces.Space):
    """The per-env observations with the env index as the first axis of each array."""
    if isinstance(space, spaces.Dict):
        return {key: np.stack([o[key] for o in observations]) for key in space.spaces}
    if isinstance(space, spaces.Tuple):
        return tuple(np.stack([o[i] for o in observations]) for i in range(len(space.spaces)))
    return np.stack(observations)


class RayVecEnv(VecEnv):
    """Vectorised envs, one Ray actor each.

    Args:
        env_fns: One env factory per sub-env (shipped to its actor by value; what they
            import must be installed on every node).
        num_cpus: Ray CPUs each actor holds.

    Ray must be up (`dart_drake.ray_cluster.ray_session`; otherwise the first actor starts
    a local Ray with Ray's defaults). Errors in an actor come back from ``ray.get`` as
    Ray's exceptions, which are also instances of the original exception's class.
    """

    def __init__(self, env_fns: Sequence[Callable], num_cpus: float = 1.0):
        import ray
        self._ray = ray
        worker = ray.remote(num_cpus=num_cpus, max_restarts=0)(EnvWorker)
        self.actors = [worker.remote(fn) for fn in env_fns]
        self._pending = None
        self.closed = False
        observation_space, action_space = ray.get(self.actors[0].spaces.remote())
        super().__init__(len(env_fns), observation_space, action_space)

    def _call(self, indices, method: str, *args) -> list:
        """Calls `method` on the actors of `indices` at once; their results, in order."""
        actors = [self.actors[i] for i in self._get_indices(indices)]
        return self._ray.get([getattr(a, method).remote(*args) for a in actors])

    def step_async(self, actions: np.ndarray) -> None:
        self._pending = [actor.step.remote(action)
                         for actor, action in zip(self.actors, actions, strict=True)]

    def step_wait(self):
        results, self._pending = self._ray.get(self._pending), None
        observations, rewards, dones, infos, reset_infos = zip(*results, strict=True)
        self.reset_infos = list(reset_infos)
        return (_stack(observations, self.observation_space), np.stack(rewards),
                np.stack(dones), list(infos))

    def reset(self):
        # An unfinished step is dropped: each actor finishes it before it resets.
        self._pending = None
        results = self._ray.get([actor.reset.remote(seed, options) for actor, seed, options
                                 in zip(self.actors, self._seeds, self._options, strict=True)])
        observations, reset_infos = zip(*results, strict=True)
        self.reset_infos = list(reset_infos)
        self._reset_seeds()
        self._reset_options()
        return _stack(observations, self.observation_space)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            if self._pending is not None:
                self._ray.wait(self._pending, num_returns=len(self._pending))
            self._ray.get([actor.close.remote() for actor in self.actors])
        finally:
            for actor in self.actors:
                self._ray.kill(actor)

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            import warnings
            warnings.warn(f"The render mode is {self.render_mode}, but this method assumes "
                          f"it is `rgb_array` to obtain images.", stacklevel=2)
            return [None for _ in self.actors]
        return self._call(None, "render")

    def has_attr(self, attr_name: str) -> bool:
        return all(self._call(None, "has_attr", attr_name))

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return self._call(indices, "get_attr", attr_name)

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        self._call(indices, "set_attr", attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None,
                   **method_kwargs) -> list[Any]:
        return self._call(indices, "env_method", method_name, method_args, method_kwargs)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return self._call(indices, "is_wrapped", wrapper_class)
