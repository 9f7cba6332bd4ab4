# The default scenario with an MPC that does not know the object's friction: its nominal
# model assumes mu = 0.1 whatever the object (0.05, 0.1 or 0.2 in the paper's grid). This is
# the setting LMPC's policy is trained in (TrainingEnvConfig.nominal_friction) and the
# "unadapted PMPC" it is evaluated against (assets/policies/MODEL_CARD.md).
base: default
model:
  friction: 0.1
