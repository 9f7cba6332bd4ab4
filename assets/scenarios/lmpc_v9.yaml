# The default scenario with the adapter settings of LMPC policy v9, the default from
# issue 17's first round until v10 (assets/policies/lmpc_v9/, its MODEL_CARD.md): one
# update per MPC solve with a step bound of 0.1, the observation of layout v2 (the model's
# one-step velocity prediction error), only the friction entries adapted, and a leak of
# 0.1 per update towards nominal (a constant action holds mu within 0.039-0.23 around 0.1).
# It was trained on the paper's tanh friction law. It names that policy, so `--policy` is
# not needed:
#   dart-drake run --method lmpc --scenario lmpc_v9
base: default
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
