# The default scenario with the adapter settings of the first shipped LMPC policy,
# assets/policies/lmpc_v1/ (its MODEL_CARD.md): observation layout v1 (no prediction
# error), drive scales and friction adapted, no leak. The default scenario until run v9
# replaced that policy (docs/results' LMPC column was made with these settings).
# It names that policy, so `--policy` is not needed:
#   dart-drake run --method lmpc --scenario lmpc_v1
base: default
ppo_adapter:
  policy: package://dart_drake/policies/lmpc_v1/lmpc_policy.pt
  prediction_error: false
  adapted: [drive_scale_x, drive_scale_y, mu_x, mu_y]
  leak: 0.0
  update_every: 25
  step_bound: 0.1
  smoothing: 0.0
  identifier: false
learned_model:
  # Trained on the paper's tanh friction law.
  friction_law: tanh
