# The default scenario with the adapter settings of the alternative LMPC policy
# assets/policies/lmpc_v4/ (its MODEL_CARD.md): the observation holds the model's one-step
# velocity prediction error (layout v2) and only the friction entries are adapted, as in
# the default, but without the default's leak towards nominal.
# It names that policy, so `--policy` is not needed:
#   dart-drake run --method lmpc --scenario lmpc_v4
base: default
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
