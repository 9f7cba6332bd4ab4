# The adapter settings of LMPC policy v10, the default (assets/policies/, its
# MODEL_CARD.md): the observation holds, besides the frames of layout v2, the friction
# identifier's planned mu and its standard deviation (identifier: true; the closed loop
# runs a FrictionRlsEstimator beside the adapter), the model plans on the stiction law as
# PMPC's and RMPC's do, and one update may move mu's logit by 0.5 with no leak, so the
# policy can follow the identifier within about one MPC period. The policy starts from a
# behaviour clone of IdentifierTeacher (dart-drake train --teacher identifier) and PPO
# fine-tunes it. It names that policy (when a later one becomes the default, v10 moves to
# assets/policies/lmpc_v10/ and this line with it), so `--policy` is not needed:
#   dart-drake run --method lmpc --scenario lmpc_v10
base: default
ppo_adapter:
  policy: package://dart_drake/policies/lmpc_policy.pt
  update_every: 25
  step_bound: 0.5
  smoothing: 0.0
  prediction_error: true
  adapted: [mu_x, mu_y]
  leak: 0.0
  identifier: true
  identifier_std_scale: 0.05
learned_model:
  friction_law: stiction
