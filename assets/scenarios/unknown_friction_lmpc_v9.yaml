# unknown_friction (the MPC's nominal model assumes mu = 0.1 for every object) with the
# adapter settings of LMPC policy v9 (assets/policies/lmpc_v9/, its MODEL_CARD.md): the
# setting that policy was evaluated in. See lmpc_v9.yaml.
base: unknown_friction
ppo_adapter:
  policy: package://dart_drake/policies/lmpc_v9/lmpc_policy.pt
  update_every: 25
  step_bound: 0.1
  smoothing: 0.0
  prediction_error: true
  adapted: [mu_x, mu_y]
  leak: 0.1
  identifier: false
learned_model:
  friction_law: tanh
