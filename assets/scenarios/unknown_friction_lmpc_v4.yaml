# unknown_friction (the MPC's nominal model assumes mu = 0.1 for every object) with the
# adapter settings of assets/policies/lmpc_v4/: the setting that policy is evaluated in.
base: unknown_friction
ppo_adapter:
  policy: package://dart_drake/policies/lmpc_v4/lmpc_policy.pt
  prediction_error: true
  adapted: [mu_x, mu_y]
  leak: 0.0
  update_every: 25
  step_bound: 0.1
  smoothing: 0.0
  identifier: false
learned_model:
  # Trained on the paper's tanh friction law.
  friction_law: tanh
