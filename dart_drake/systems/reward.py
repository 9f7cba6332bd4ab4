"""The LMPC training reward as a LeafSystem (`TrayReward`), and its weights (`RewardConfig`).

The training env (`dart_drake.rl.env`) wires it beside the closed loop; nothing else runs it.
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from dart_drake.dynamics.learned import psi_to_eta


@dc.dataclass
class RewardConfig:
    """The paper's reward, exp(-|p - p*|^2 / 2 s_p^2) (w_p + w_v exp(-|v|^2 / 2 s_v^2))
    - w_du |du|_1, plus a dense shaping term -w_dist |p - p*| (ours: with s_p = 2 cm the
    paper's term is ~0 further than ~6 cm from the goal and gives no gradient there), a
    success bonus while within `success_radius` and slow, and a penalty for leaving the tray.
    Authors' values: s_p = s_v = 0.02, w_p 40, w_v 0.1, w_du 10, +20 success, -20 off tray.

    ``w_fine`` (ours, 0 = off) adds w_fine exp(-|p - p*|^2 / 2 sigma_fine^2): with
    s_p = 2 cm the paper's term differs by only ~3 % between 3 mm and 6 mm from the goal, so
    a policy gains next to nothing by the last few millimetres of steady-state error; a
    5 mm-wide term makes them pay.

    ``w_fit`` (ours, 0 = off) adds -w_fit |v - v_model| (m/s): the error of the adapted
    model's one-step prediction of the object velocity over the env step just ended (from
    the state at its start, the command, and the psi in force; the adapter's own
    `PpoParameterAdapter.prediction_error`). It rewards the policy for what an adaptive law
    does, making the model fit the object, with immediate credit: the psi an action sets is
    scored one step later. A friction biased away from the true one shows up here (a model
    that slides when the object sticks, or sticks when it slides) well before it costs
    tracking.

    ``w_psi`` (ours, 0 = off) adds -w_psi sum_i |eta_i - eta_nominal_i| over the adapted psi
    entries (eta = logit(psi / psi_max), the adapter's own coordinates): adapting costs
    something, so a policy moves psi only where that pays in tracking, and not where the
    nominal model is already right.
    """

    sigma_p: float = 0.02
    sigma_v: float = 0.02
    w_p: float = 40.0
    w_v: float = 0.1
    w_du: float = 10.0
    w_dist: float = 20.0
    success_radius: float = 0.005
    success_speed: float = 0.01
    success_bonus: float = 1.0
    off_tray_penalty: float = 20.0
    w_psi: float = 0.0
    w_fine: float = 0.0
    w_fit: float = 0.0
    sigma_fine: float = 0.005
    scale: float = 0.05  # overall scale keeps per-step rewards O(1) for PPO's value net


class TrayReward(LeafSystem):
    """The per-env-step reward, held between steps.

    Input ports: ``object_state`` (8), ``goal`` (2), ``tilt_command`` (2), and with
    ``parameter_reference`` also ``parameters`` (n_psi: the adapter's psi).
    State: [reward, previous command (2), object state at the previous step (8; NaN
    before the first)], updated every `period` (one env step).
    Output port: ``reward`` (1).

    Args:
        config: The reward.
        period: One env step, s.
        tray_half_extents: (x, y) half sizes of the tray, m.
        parameter_reference: (nominal psi, psi_max, adapted indices) for the ``w_psi``
            and ``w_fit`` terms; None leaves them and the ``parameters`` port out.
        predictor: ``(X_prev, X, u, psi) -> (2,)`` velocity prediction error over one
            step (the adapter's ``prediction_error``), for the ``w_fit`` term.
    """

    def __init__(self, config: RewardConfig, period: float, tray_half_extents,
                 parameter_reference=None, predictor=None):
        super().__init__()
        self._config = config
        self._limits = tuple(tray_half_extents)
        self._x = self.DeclareVectorInputPort("object_state", 8)
        self._goal = self.DeclareVectorInputPort("goal", 2)
        self._u = self.DeclareVectorInputPort("tilt_command", 2)
        self._psi = None
        self._predictor = predictor
        if config.w_fit > 0 and (predictor is None or parameter_reference is None):
            raise ValueError("RewardConfig.w_fit > 0 needs a predictor and the parameter "
                             "reference (the adapter's psi)")
        if parameter_reference is not None:
            nominal, psi_max, adapted = parameter_reference
            self._psi_max = np.asarray(psi_max, dtype=float)
            self._adapted = np.asarray(adapted, dtype=int)
            self._eta_nominal = psi_to_eta(nominal, self._psi_max)
            self._psi = self.DeclareVectorInputPort("parameters", len(self._psi_max))
        state = self.DeclareDiscreteState(np.r_[0.0, 0.0, 0.0, np.full(8, np.nan)])
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=period, offset_sec=period,
                                                update=self._update)
        self.DeclareVectorOutputPort("reward", 1, lambda c, out: out.SetFromVector(
            c.get_discrete_state(state).value()[:1]), prerequisites_of_calc={self.xd_ticket()})

    def reward(self, x, goal, u, u_prev, psi=None, x_prev=None) -> float:
        """The reward for state `x`, goal, command `u` after the previous command (and
        the adapter's `psi`, for the ``w_psi`` term, and the state one step ago, for the
        ``w_fit`` term: none or NaN gives that term 0)."""
        c = self._config
        if not np.all(np.isfinite(x)):
            return -c.off_tray_penalty * c.scale
        e = np.asarray(x[:2]) - np.asarray(goal)
        dist2 = float(e @ e)
        speed2 = float(np.dot(x[2:4], x[2:4]))
        r = math.exp(-dist2 / (2 * c.sigma_p**2)) * (
            c.w_p + c.w_v * math.exp(-speed2 / (2 * c.sigma_v**2)))
        r -= c.w_du * float(np.abs(np.asarray(u) - np.asarray(u_prev)).sum())
        r -= c.w_dist * math.sqrt(dist2)
        if c.w_fine > 0:
            r += c.w_fine * math.exp(-dist2 / (2 * c.sigma_fine**2))
        if dist2 <= c.success_radius**2 and speed2 <= c.success_speed**2:
            r += c.success_bonus
        if abs(x[0]) > self._limits[0] or abs(x[1]) > self._limits[1]:
            r -= c.off_tray_penalty
        if psi is not None and self._psi is not None and c.w_psi > 0:
            i = self._adapted
            r -= c.w_psi * float(np.abs(psi_to_eta(np.asarray(psi, float), self._psi_max)[i]
                                        - self._eta_nominal[i]).sum())
        if (c.w_fit > 0 and psi is not None and x_prev is not None
                and np.all(np.isfinite(x_prev))):
            error = self._predictor(np.asarray(x_prev, float), np.asarray(x, float),
                                    np.asarray(u, float), np.asarray(psi, float))
            r -= c.w_fit * float(np.linalg.norm(error))
        return r * c.scale

    def _update(self, context, discrete_state):
        state = context.get_discrete_state_vector().value()
        u = self._u.Eval(context)
        psi = self._psi.Eval(context) if self._psi is not None else None
        x = np.asarray(self._x.Eval(context), dtype=float)
        r = self.reward(x, self._goal.Eval(context), u, state[1:3], psi, state[3:11])
        discrete_state.set_value(np.r_[r, u, x])
