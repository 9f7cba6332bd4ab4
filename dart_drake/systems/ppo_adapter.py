"""PpoParameterAdapter: a PPO policy adapting the LMPC model's psi every k plant steps.

Observation (obs_dim = 10 H + n_psi; 50 for H = 4 and the 10 psi entries)
------------------------------------------------------------------------
H = ``history`` frames, oldest first, one per adapter update (so spaced update_every *
period = 16 ms apart by default; H = 4 sees 64 ms, enough to read accelerations and the tilt
response; the authors stacked 10), then the current normalised psi once:

    frame (10) = [(x - goal_x) / Ls, (y - goal_y) / Ls, vx / Vs, vy / Vs,
                  roll / Ts, pitch / Ts, roll_rate / Rs, pitch_rate / Rs,
                  roll_cmd / Ts, pitch_cmd / Ts]
    obs = [frame_{n-H+1}, ..., frame_n, 2 psi / psi_max - 1]

with Ls = ``position_scale``, Vs = ``velocity_scale``, Ts = ``tilt_scale``, Rs =
``tilt_rate_scale``; every frame entry is clipped to +-``observation_clip``, the psi part
lies in (-1, 1). Before the first update the history is the current frame repeated.

With ``prediction_error`` (layout v2, obs_dim = 12 H + n_psi) each frame also holds the
model's one-step prediction error of the object velocity since the previous update,

    [(vx - vx_pred) / Es, (vy - vy_pred) / Es],
    (vx_pred, vy_pred) = velocity of model.discrete_step(X_prev, u, psi, update_period, rk4)

with X_prev the state at the previous update, u the command held since then (the input
``tilt_command``), psi the parameters in force since then (the MPC's friction smoothing
applied, as in its own prediction: ``parameters_for_step``) and Es =
``prediction_error_scale``; 0 at the first update. It is the signal an adaptive law
would use (RLS fits the same residual): a model friction too high shows as an object
faster than predicted, from the first sliding interval on.

With ``identifier`` (obs_dim + 2) the observation ends with what the friction identifier
(`FrictionRlsEstimator`, its ``diagnostics`` on the input ``friction_identification``)
would plan with and how sure it is,

    [2 mu_planned / psi_max_mu - 1, mu_std / identifier_std_scale]

(psi_max_mu the bound of ``mu_x``; both clipped to +-``observation_clip``): the
identification signal the policy may follow or correct. `IdentifierTeacher` is the policy
that follows it exactly (the behaviour-cloning target of `dart-drake train --teacher
identifier`).

Action and update (act_dim = n_psi, or the number of ``adapted`` entries)
-----------------------------------
The policy (or, with ``use_external_action``, the ``action`` input) gives a in R^n_psi,
nominally in [-1, 1]. Every update:

    d_eta  = step_bound * clip(a, -1, 1) - leak * (eta - eta_nominal)
    target = psi_max sigmoid(clip(logit(clip(psi / psi_max, r_min, 1 - r_min)) + d_eta, ...))
    psi   <- smoothing * psi + (1 - smoothing) * target

(the bounded map of :mod:`dart_drake.dynamics.learned`; the blend is in psi space, so psi
stays strictly inside (0, psi_max) and the action moves eta by at most step_bound).

``leak`` (0 by default: the paper's rule) is the sigma-modification of robust adaptive
control: eta relaxes towards its nominal value by that fraction per update, so a constant
action a holds eta at eta_nominal + step_bound a / leak instead of integrating it. A policy's
small observation-independent bias then costs a bounded offset, not a drift to the bound, and
the reachable range is eta_nominal +- step_bound / leak (for mu, nominal 0.1, psi_max 1,
step_bound 0.1, leak 0.1: 0.039-0.23). A non-finite input
or action skips the update: psi and the history are held and ``num_skipped`` counts it.
"""

import dataclasses
import json
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from dart_drake.dynamics.base import INPUT_NAMES, NUM_INPUTS, NUM_STATES, STATE_NAMES
from dart_drake.dynamics.learned import LearnedObjectTrayModel
from dart_drake.parser import DEFAULT_POLICY_URL
from dart_drake.systems.friction_rls import DIAGNOSTIC_NAMES

#: Identifies the observation definition above (stored in policy metadata).
OBSERVATION_LAYOUT = "dart_drake.ppo_adapter.v1"
#: The layout with the prediction error in every frame (``PpoAdapterConfig.prediction_error``).
OBSERVATION_LAYOUT_V2 = "dart_drake.ppo_adapter.v2"
FRAME_NAMES = ("ex", "ey", "vx", "vy", "roll", "pitch", "roll_rate", "pitch_rate",
               "roll_cmd", "pitch_cmd")
FRAME_SIZE = len(FRAME_NAMES)
PREDICTION_ERROR_NAMES = ("evx", "evy")
#: The observation's last entries with ``PpoAdapterConfig.identifier``.
IDENTIFIER_NAMES = ("id_mu_planned", "id_mu_std")


@dataclasses.dataclass
class PpoAdapterConfig:
    """Configuration of :class:`PpoParameterAdapter` (loadable with ``yaml_load_typed``).

    Attributes:
        update_every: k, plant steps between updates (the authors used 8).
        period: Plant step, s; updates run every ``update_every * period`` from t = 0.
        history: H, frames stacked in the observation (the authors used 10).
        step_bound: Largest |d_eta| per update (the authors' 0.02).
        smoothing: psi <- smoothing psi + (1 - smoothing) target, 0 <= smoothing < 1 (the
            authors' code 0.5; 0 applies the mapped step directly).
        use_external_action: Training mode: the action comes from the ``action`` input port
            (the gym env drives it) instead of the policy.
        position_scale: Ls, m, divides the position error.
        velocity_scale: Vs, m/s, divides the object velocity.
        tilt_scale: Ts, rad, divides the tilt and the tilt command.
        tilt_rate_scale: Rs, rad/s, divides the tilt rates.
        observation_clip: Bound on every normalised frame entry.
        adapted: Names of the psi entries the policy moves (act_dim = their number), in
            the model's order; empty (default) = all of them. The others keep their nominal
            value. A small action space is far cheaper to explore for PPO, and entries a
            configuration does not use (see ``dart_drake.dynamics.learned``) only add noise.
        prediction_error: Add the model's one-step velocity prediction error to every
            frame (observation layout v2, module docstring).
        prediction_error_scale: Es, m/s, divides the prediction error.
        excitation_speed: > 0: an update holds psi (the action is not applied; the
            history still advances) while the object's speed on the tray and the model's
            one-step velocity prediction error (computed whether or not it is observed)
            are both below this, m/s. An object at rest that the model also predicts at
            rest carries no information about its parameters, and a policy's bias would
            otherwise drift psi there (the classical dead-zone against parameter drift in
            adaptive control). 0 (default) = off.
        leak: 0 <= leak < 1, fraction of eta - eta_nominal removed per update (the
            sigma-modification in the module docstring). 0 (default) = off.
        identifier: Append the friction identifier's planned mu and its standard
            deviation to the observation (module docstring); the adapter then has the
            input ``friction_identification`` and the closed loop runs a
            `FrictionRlsEstimator` beside it.
        identifier_std_scale: Divides the identifier's standard deviation in the
            observation (its prior, ``FrictionRlsConfig.p0`` = 0.0025, is a std of 0.05).
        policy: The policy file the closed loop's adapter runs: a
            ``package://dart_drake/...`` URL or a path (in a scenario file relative to the
            file, in an overlay to the working directory). A policy fits only the settings
            it was trained with, so each preset names its own; the adapter itself takes a
            loaded policy (`dart_drake.controllers.policy_file` resolves this).
    """

    update_every: int = 8
    period: float = 0.002
    history: int = 4
    step_bound: float = 0.02
    smoothing: float = 0.5
    use_external_action: bool = False
    position_scale: float = 0.1
    velocity_scale: float = 0.2
    tilt_scale: float = 0.6
    tilt_rate_scale: float = 5.0
    observation_clip: float = 10.0
    adapted: list[str] = dataclasses.field(default_factory=list)
    prediction_error: bool = False
    prediction_error_scale: float = 0.02
    excitation_speed: float = 0.0
    leak: float = 0.0
    identifier: bool = False
    identifier_std_scale: float = 0.05
    policy: str = DEFAULT_POLICY_URL

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Checks every field.

        Raises:
            ValueError: naming the offending field and its value.
        """
        for name in ("update_every", "history"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"PpoAdapterConfig.{name} must be an integer >= 1, got {value!r}")
        for name in ("use_external_action", "prediction_error", "identifier"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"PpoAdapterConfig.{name} must be a bool, got "
                                 f"{getattr(self, name)!r}")
        for name in ("period", "step_bound", "smoothing", "position_scale", "velocity_scale",
                     "tilt_scale", "tilt_rate_scale", "observation_clip",
                     "prediction_error_scale", "excitation_speed", "leak",
                     "identifier_std_scale"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value):
                raise ValueError(f"PpoAdapterConfig.{name} must be a finite number, got {value!r}")
            if value < 0 or (value == 0 and name not in ("step_bound", "smoothing",
                                                         "excitation_speed", "leak")):
                raise ValueError(f"PpoAdapterConfig.{name} must be > 0, got {value!r}")
        for name in ("smoothing", "leak"):
            if not getattr(self, name) < 1.0:
                raise ValueError(f"PpoAdapterConfig.{name} must be < 1, got "
                                 f"{getattr(self, name)!r}")
        if not isinstance(self.policy, str) or not self.policy.strip():
            raise ValueError(f"PpoAdapterConfig.policy must name a policy file (a "
                             f"package://dart_drake/ URL or a path), got {self.policy!r}")

    def update_rule(self) -> dict:
        """The settings that decide what an action does to psi; a policy is trained for
        these (stored in its metadata ``info``, checked by the adapter)."""
        return {"update_every": self.update_every, "period": self.period,
                "step_bound": self.step_bound, "smoothing": self.smoothing,
                "excitation_speed": self.excitation_speed, "leak": self.leak}

    @property
    def update_period(self) -> float:
        """Seconds between updates, update_every * period."""
        return self.update_every * self.period

    @property
    def frame_size(self) -> int:
        """Entries per history frame (10, or 12 with ``prediction_error``)."""
        return FRAME_SIZE + (len(PREDICTION_ERROR_NAMES) if self.prediction_error else 0)

    def observation_spec(self) -> dict:
        """What a policy must have been trained with (stored in its metadata)."""
        spec = {"layout": OBSERVATION_LAYOUT_V2 if self.prediction_error else OBSERVATION_LAYOUT,
                "history": self.history,
                "position_scale": self.position_scale, "velocity_scale": self.velocity_scale,
                "tilt_scale": self.tilt_scale, "tilt_rate_scale": self.tilt_rate_scale,
                "observation_clip": self.observation_clip}
        if self.prediction_error:
            spec["prediction_error_scale"] = self.prediction_error_scale
        if self.identifier:  # Absent when off: a policy that predates it reads as off.
            spec["identifier"] = True
            spec["identifier_std_scale"] = self.identifier_std_scale
        return spec


class PpoParameterAdapter(LeafSystem):
    """Adapts the learned model's psi with a policy, every ``update_every`` plant steps.

    Observation, action and update rule are in the module docstring.

    Input ports:
        object_state (8): X = [x, y, vx, vy, roll, pitch, roll_rate, pitch_rate] (m, m/s,
            rad, rad/s), in the tray frame.
        goal (2): goal (x, y) of the object in the tray frame, m.
        tilt_command (2): the last (roll_cmd, pitch_cmd), rad.
        action (n_psi): only with ``use_external_action``; a, nominally in [-1, 1].
        friction_identification (7): only with ``identifier``; a `FrictionRlsEstimator`'s
            ``diagnostics`` (`friction_rls.DIAGNOSTIC_NAMES`).

    State (discrete groups):
        0 ``psi`` (n_psi): the parameters (initially the model's nominal).
        1 ``history`` (F H, F = ``config.frame_size``): the last H frames, oldest first.
        2 ``counters`` (2): num_updates, num_skipped.
        3 ``previous_state`` (8): the object state at the last update (used only with
            ``prediction_error``; NaN after a skipped update, and the next error is 0).

    Output ports:
        parameters (n_psi): psi (held state), for the MPC's parameter input.
        observation (F H + n_psi [+ 2]): the observation the next update would build from the
            current inputs (direct feedthrough of object_state, goal, tilt_command; not of
            action), for the gym env.
        diagnostics (2): num_updates, num_skipped (held state).

    Args:
        model: The LMPC model whose psi is adapted.
        config: Rates, observation scales and the update rule.
        policy: obs (obs_dim,) -> action (n_psi,): a :class:`PolicyHandle` (checked against
            the model's psi names and this observation) or any callable; ignored (may be
            None) with ``use_external_action``.

    Raises:
        TypeError: if ``model`` is not a LearnedObjectTrayModel.
        ValueError: for an invalid config or a missing policy.
        PolicyError: if a PolicyHandle does not fit the model or the observation.
    """

    def __init__(self, model: LearnedObjectTrayModel, config: "PpoAdapterConfig | None" = None,
                 policy=None):
        super().__init__()
        if not isinstance(model, LearnedObjectTrayModel):
            raise TypeError(f"model must be a LearnedObjectTrayModel, got {type(model).__name__}")
        self._config = dataclasses.replace(config) if config is not None else PpoAdapterConfig()
        self._config.validate()
        c = self._config
        self._model = model
        self._n = model.num_parameters()
        names = model.parameter_names()
        unknown = [a for a in c.adapted if a not in names]
        if unknown or len(set(c.adapted)) != len(c.adapted):
            raise ValueError(f"PpoAdapterConfig.adapted must name distinct psi entries of "
                             f"{list(names)}, got {list(c.adapted)!r}")
        self._act_idx = (np.array([i for i, n in enumerate(names) if n in c.adapted])
                         if c.adapted else np.arange(self._n))
        self._act_names = tuple(names[i] for i in self._act_idx)
        self._n_act = len(self._act_idx)
        self._psi_max = model.psi_max
        self._eta_nominal = model.to_logit(model.nominal_parameters())
        self._frame_size = c.frame_size
        self._last_prediction_error = None  # (inputs, error): `prediction_error`'s last
        self._obs_dim = (self._frame_size * c.history + self._n
                         + (len(IDENTIFIER_NAMES) if c.identifier else 0))
        self._mu_max = float(self._psi_max[list(names).index("mu_x")])
        self._scales = np.array([c.position_scale] * 2 + [c.velocity_scale] * 2 +
                                [c.tilt_scale] * 2 + [c.tilt_rate_scale] * 2 +
                                [c.tilt_scale] * 2)
        if c.use_external_action:
            self._policy = None
        elif policy is None:
            raise ValueError("PpoParameterAdapter needs a policy unless "
                             "config.use_external_action is set")
        else:
            # Here, not at the top: a scenario loads this module's config without torch.
            from dart_drake.systems.policy import PolicyHandle
            if isinstance(policy, PolicyHandle):
                self._check_policy(policy)
            elif not callable(policy):
                raise ValueError(f"policy must be callable, got {type(policy).__name__}")
            self._policy = policy

        self._psi_index = self.DeclareDiscreteState(model.nominal_parameters())
        self._history_index = self.DeclareDiscreteState(self._frame_size * c.history)
        self._counters_index = self.DeclareDiscreteState(2)
        self._previous_index = self.DeclareDiscreteState(NUM_STATES)
        self._state_port = self.DeclareVectorInputPort("object_state", NUM_STATES)
        self._goal_port = self.DeclareVectorInputPort("goal", 2)
        self._command_port = self.DeclareVectorInputPort("tilt_command", NUM_INPUTS)
        self._action_port = (self.DeclareVectorInputPort("action", self._n_act)
                             if c.use_external_action else None)
        self._identification_port = (
            self.DeclareVectorInputPort("friction_identification", len(DIAGNOSTIC_NAMES))
            if c.identifier else None)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=c.update_period, offset_sec=0.0,
                                                update=self._update)
        self.DeclareStateOutputPort("parameters", self._psi_index)
        self.DeclareVectorOutputPort(
            "observation", self._obs_dim, self._calc_observation,
            prerequisites_of_calc={self.xd_ticket(), self._state_port.ticket(),
                                   self._goal_port.ticket(), self._command_port.ticket()} | (
                {self._identification_port.ticket()} if c.identifier else set()))
        self.DeclareStateOutputPort("diagnostics", self._counters_index)

    # ---- introspection -----------------------------------------------------------------
    @property
    def config(self) -> PpoAdapterConfig:
        """A copy of the adapter's configuration."""
        return dataclasses.replace(self._config)

    @property
    def model(self) -> LearnedObjectTrayModel:
        return self._model

    @property
    def obs_dim(self) -> int:
        return self._obs_dim

    @property
    def act_dim(self) -> int:
        return self._n_act

    @property
    def policy(self):
        """The policy it runs (a `PolicyHandle` or a callable; None with
        ``use_external_action``)."""
        return self._policy

    @property
    def adapted_names(self) -> tuple[str, ...]:
        """Names of the psi entries the action moves, in action order."""
        return self._act_names

    def observation_names(self) -> tuple[str, ...]:
        """Names of the observation entries (``ex[n-3]``, ..., ``r_mu_x``, ...)."""
        H = self._config.history
        names = FRAME_NAMES + (PREDICTION_ERROR_NAMES if self._config.prediction_error else ())
        frames = [f"{name}[n-{H - 1 - i}]" if i < H - 1 else f"{name}[n]"
                  for i in range(H) for name in names]
        return tuple(frames + [f"r_{name}" for name in self._model.parameter_names()]
                     + (list(IDENTIFIER_NAMES) if self._config.identifier else []))

    def policy_metadata(self, **info) -> dict:
        """Metadata to save with a policy trained on this adapter (``info`` goes under
        "info"); see :func:`dart_drake.systems.policy.save_policy`."""
        c = self._config
        return {"obs_dim": self._obs_dim, "act_dim": self._n_act,
                "parameter_names": list(self._act_names),
                "observation": c.observation_spec(),
                "info": {**c.update_rule(),
                         "state_names": list(STATE_NAMES), "input_names": list(INPUT_NAMES),
                         **info}}

    def trained_settings_differences(self, metadata) -> list[str]:
        """Each adapter setting a policy's metadata records with another value than this
        adapter's, as ``"ppo_adapter.NAME TRAINED (adapter OURS)"`` (JSON values).

        Compared: the observation (layout, i.e. ``prediction_error``, ``history`` and the
        scales), the adapted entries (``parameter_names``) and the update rule (``info``).
        A setting a policy predates reads as its default (off); a policy without an
        observation or info record (made by hand, not trained) is compared on the rest.
        """
        c = self._config
        trained, ours = {}, {}
        spec = metadata.get("observation")
        if spec is not None:
            layouts = {OBSERVATION_LAYOUT: False, OBSERVATION_LAYOUT_V2: True}
            layout = spec.get("layout")
            if layout in layouts:
                trained["prediction_error"] = layouts[layout]
                ours["prediction_error"] = c.prediction_error
            else:
                trained["observation.layout"] = layout
                ours["observation.layout"] = c.observation_spec()["layout"]
            mine = c.observation_spec()
            # With the layout the same every entry must agree (one only the policy knows
            # reads as absent, null, here); across layouts, the ones both have.
            same_layout = spec.get("layout") == mine["layout"]
            for name in [*spec, *(name for name in mine if name not in spec)]:
                if name != "layout" and (same_layout or (name in spec and name in mine)):
                    trained[name], ours[name] = spec.get(name), mine.get(name)
        trained["adapted"] = list(metadata.get("parameter_names", []))
        ours["adapted"] = list(self._act_names)
        info = metadata.get("info")
        if info is not None:
            defaults = PpoAdapterConfig().update_rule()
            for name, value in c.update_rule().items():
                trained[name], ours[name] = info.get(name, defaults[name]), value

        def same(a, b) -> bool:
            numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool)
                          for v in (a, b))
            return (math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
                    if numbers else a == b)

        return [f"ppo_adapter.{name} {json.dumps(trained[name])} "
                f"(adapter {json.dumps(ours[name])})"
                for name in trained if not same(trained[name], ours[name])]

    def _check_policy(self, policy) -> None:
        from dart_drake.systems.policy import PolicyError
        where = f"policy {policy.describe()}"
        differences = self.trained_settings_differences(policy.metadata)
        if differences:
            raise PolicyError(f"{where}: trained with other adapter settings than this "
                              f"adapter's: {', '.join(differences)}; use the scenario it was "
                              f"trained with (its ppo_adapter block, or a preset that names "
                              f"this policy)")
        # What the settings do not explain (a hand-made handle, another model's psi).
        if policy.obs_dim != self._obs_dim:
            raise PolicyError(
                f"{where}: obs_dim {policy.obs_dim} but the adapter's observation has "
                f"{self._obs_dim} entries (history {self._config.history}, "
                f"{self._n} parameters)")
        if policy.act_dim != self._n_act:
            raise PolicyError(f"{where}: act_dim {policy.act_dim} but the adapter moves "
                              f"{self._n_act} parameters {list(self._act_names)}")

    # ---- computation -------------------------------------------------------------------
    def _inputs(self, context):
        X = np.asarray(self._state_port.Eval(context), dtype=float)
        goal = np.asarray(self._goal_port.Eval(context), dtype=float)
        u = np.asarray(self._command_port.Eval(context), dtype=float)
        return X, goal, u

    def prediction_error(self, X_prev, X, u, psi) -> np.ndarray:
        """The velocity prediction error (vx, vy) - model prediction, m/s (not scaled).

        Args:
            X_prev: Object state at the previous update.
            X: Object state now.
            u: The command held since the previous update.
            psi: The parameters in force since then.
        """
        X_prev, X = np.asarray(X_prev, float), np.asarray(X, float)
        u, psi = np.asarray(u, float), np.asarray(psi, float)
        # The observation port and the update ask the same question at each update time (the
        # env reads the port, then the next step's update recomputes it): the last answer is
        # kept, keyed by the exact inputs (a pure function of them).
        key = (X_prev.tobytes(), X.tobytes(), u.tobytes(), psi.tobytes())
        cached = self._last_prediction_error
        if cached is not None and cached[0] == key:
            return cached[1].copy()
        c = self._config
        params = self._model.parameters_for_step(psi, c.update_period, "rk4")
        predicted = self._model.discrete_step(X_prev, u, params, c.update_period, "rk4")
        error = X[2:4] - np.array([float(predicted[2]), float(predicted[3])])
        self._last_prediction_error = (key, error.copy())
        return error

    def excited(self, X, error) -> bool:
        """Whether an update may move psi under ``excitation_speed``: the object moves on
        the tray or the model mispredicts it (an unknown error, at the first update or
        after a skipped one, counts as excited only if the object moves)."""
        v_min = self._config.excitation_speed
        moving = float(np.hypot(X[2], X[3])) >= v_min
        mispredicted = error is not None and float(np.hypot(*error)) >= v_min
        return moving or mispredicted

    def _frame(self, X, goal, u, error=None) -> np.ndarray:
        c = self._config
        raw = np.concatenate([X[0:2] - goal, X[2:8], u])
        bound = c.observation_clip
        frame = np.clip(raw / self._scales, -bound, bound)
        if not c.prediction_error:
            return frame
        error = np.zeros(2) if error is None else error / c.prediction_error_scale
        return np.concatenate([frame, np.clip(error, -bound, bound)])

    def _observation(self, context):
        """(obs, new history, inputs finite, object state, prediction error or None)
        from the current inputs and state."""
        X, goal, u = self._inputs(context)
        counters = context.get_discrete_state(self._counters_index).get_value()
        psi = context.get_discrete_state(self._psi_index).get_value()
        isfinite = math.isfinite
        finite = (all(map(isfinite, X)) and all(map(isfinite, goal))
                  and all(map(isfinite, u)))
        error = None
        X_prev = context.get_discrete_state(self._previous_index).get_value()
        c = self._config
        if ((c.prediction_error or c.excitation_speed > 0) and counters[0] > 0 and finite
                and all(map(isfinite, X_prev))):
            error = self.prediction_error(X_prev, X, u, psi)
        observed_error = error if c.prediction_error else None
        frame = self._frame(X, goal, u, observed_error)
        H, F = self._config.history, self._frame_size
        if counters[0] == 0:
            history = np.tile(frame, H)
        else:
            stored = context.get_discrete_state(self._history_index).get_value()
            history = np.concatenate([stored[F:], frame])
        obs = np.concatenate([history, 2.0 * psi / self._psi_max - 1.0])
        if c.identifier:
            d = np.asarray(self._identification_port.Eval(context), dtype=float)
            mu = d[DIAGNOSTIC_NAMES.index("mu_planned")]
            std = d[DIAGNOSTIC_NAMES.index("mu_std")]
            identified = np.clip([2.0 * mu / self._mu_max - 1.0, std / c.identifier_std_scale],
                                 -c.observation_clip, c.observation_clip)
            finite = finite and bool(np.all(np.isfinite(identified)))
            obs = np.concatenate([obs, identified])
        return obs, history, finite, X, error

    def _calc_observation(self, context, output):
        output.SetFromVector(self._observation(context)[0])

    def _action(self, context, obs) -> np.ndarray:
        if self._action_port is not None:
            return np.asarray(self._action_port.Eval(context), dtype=float)
        action = np.asarray(self._policy(obs), dtype=float).reshape(-1)
        if action.size != self._n_act:
            raise ValueError(f"the policy returned {action.size} actions, the adapter moves "
                             f"{self._n_act} parameters")
        return action

    def _update(self, context, discrete_state):
        c = self._config
        counters = np.array(context.get_discrete_state(self._counters_index).get_value())
        obs, history, finite, X, error = self._observation(context)
        action = self._action(context, obs) if finite else None
        if action is None or not np.all(np.isfinite(action)):
            counters[1] += 1.0
            discrete_state.get_mutable_vector(self._counters_index).SetFromVector(counters)
            # The stored state is now more than one update period old: the next prediction
            # error would compare against the wrong interval, so it reads 0 instead.
            discrete_state.get_mutable_vector(self._previous_index).SetFromVector(
                np.full(NUM_STATES, np.nan))
            return
        psi = np.array(context.get_discrete_state(self._psi_index).get_value())
        d_eta = np.zeros(self._n)
        i = self._act_idx
        d_eta[i] = c.step_bound * np.clip(action, -1.0, 1.0)
        bound = c.step_bound
        if c.leak > 0:
            eta = self._model.to_logit(psi)[i]
            leak = c.leak * (eta - self._eta_nominal[i])
            d_eta[i] -= leak
            bound = c.step_bound + float(np.max(np.abs(leak)))
        target = self._model.logit_step(psi, d_eta, bound)
        psi_new = psi.copy()  # Entries the policy does not move keep their value exactly.
        psi_new[i] = c.smoothing * psi[i] + (1.0 - c.smoothing) * target[i]
        if c.excitation_speed > 0 and not self.excited(X, error):
            psi_new = psi  # The dead-zone: nothing to learn from, so nothing moves.
        counters[0] += 1.0
        discrete_state.get_mutable_vector(self._psi_index).SetFromVector(psi_new)
        discrete_state.get_mutable_vector(self._history_index).SetFromVector(history)
        discrete_state.get_mutable_vector(self._counters_index).SetFromVector(counters)
        discrete_state.get_mutable_vector(self._previous_index).SetFromVector(X)


class IdentifierTeacher:
    """The policy that makes the adapter follow the friction identifier (``identifier``).

    From an observation alone: each adapted friction entry (``mu_x``, ``mu_y``) is moved
    towards the identifier's planned mu, a = clip((eta_target - eta + leak (eta -
    eta_nominal)) / step_bound, -1, 1), so that with ``smoothing`` 0 an update lands on the
    target whenever it is within one step; any other adapted entry gets a = 0. LMPC with
    this policy plans on what RMPC plans on, one update later. It is the behaviour-cloning
    target PPO starts from (`dart-drake train --teacher identifier`).

    Args:
        model: The LMPC model of the adapter whose observations it reads.
        config: That adapter's config (``identifier`` must be set).

    Raises:
        ValueError: if the adapter does not observe the identifier.
    """

    def __init__(self, model: LearnedObjectTrayModel, config: PpoAdapterConfig):
        c = dataclasses.replace(config)
        if not c.identifier:
            raise ValueError("the identifier teacher needs ppo_adapter.identifier: true (the "
                             "adapter's observation must hold the identifier's estimate)")
        names = model.parameter_names()
        self._model = model
        self._config = c
        self._n = model.num_parameters()
        self._psi_start = c.frame_size * c.history
        self._psi_max = model.psi_max
        self._mu_max = float(self._psi_max[names.index("mu_x")])
        self._eta_nominal = model.to_logit(model.nominal_parameters())
        adapted = c.adapted or list(names)
        self._act_idx = np.array([names.index(n) for n in names if n in adapted])
        self._friction = np.array([names[i] in ("mu_x", "mu_y") for i in self._act_idx])
        self.obs_dim = self._psi_start + self._n + len(IDENTIFIER_NAMES)
        self.act_dim = len(self._act_idx)

    def __call__(self, obs) -> np.ndarray:
        obs = np.asarray(obs, dtype=float).reshape(-1)
        c = self._config
        psi = 0.5 * (obs[self._psi_start:self._psi_start + self._n] + 1.0) * self._psi_max
        mu = 0.5 * (obs[-len(IDENTIFIER_NAMES)] + 1.0) * self._mu_max
        target = psi.copy()
        i = self._act_idx
        target[i[self._friction]] = mu
        eta, eta_target = self._model.to_logit(psi)[i], self._model.to_logit(target)[i]
        step = eta_target - eta + c.leak * (eta - self._eta_nominal[i])
        action = np.clip(step / c.step_bound, -1.0, 1.0) if c.step_bound > 0 else 0.0 * step
        return np.where(self._friction, action, 0.0)
