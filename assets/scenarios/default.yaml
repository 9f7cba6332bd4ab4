# dart_drake default scenario: the tuned settings every command uses unless told otherwise.
# It is the root: any field left out keeps the dataclass default (see dart_drake/scenario.py);
# a scenario file without a `base` key starts from this one.
base: ""
station: dual_arm
plant_config:
  time_step: 0.002
  discrete_contact_approximation: lagged  # not sap: docs/simulation.md
  contact_model: point
object:
  shape: cube
  mass: 1.0
  friction: 0.1
  # No Hunt & Crossley dissipation in the object-tray contact (Drake's default is 50 s/m):
  # with it, the `lagged` contact braked end-game slides from rest at 0.4-0.75 of mu, and
  # objects slid past their goals and over the edge; without it, the development sweeps of
  # docs/simulation.md ("Contact dissipation") kept every object and brought every PMPC
  # cube and cylinder inside 5 mm within 2 s.
  hunt_crossley_dissipation: 0.0
tray:
  hunt_crossley_dissipation: 0.0  # the object's, above (Drake combines the two)
impedance_qp:
  # Integral action on the grasp pose error removes the tilt error an off-centre object
  # causes against the 50 N m/rad rotational stiffness (15.8 -> 0.006 mrad for 2 kg at
  # (0.1, 0.08) m); the paper's controller has none (paper.yaml).
  integral_gain: 10.0
goal: [0.1, 0.0]
duration: 20.0
rls:
  # Update only while the object slides (stiction at rest is not a friction feature) and
  # take the tray's angular acceleration from the measurement, not the servo model: see
  # RlsEstimatorConfig. Measured (gimbal cube, model friction 2x): 0.5 mm steady-state
  # error instead of 180 mm.
  min_speed: 0.01
  tilt_acceleration: measured
  # A small initial covariance: the prior is the nominal model (z = 0). With the default
  # 1e3 the first updates, from tiny regressors right at start-up and break-away, put z on
  # its bounds (e.g. 2 1/s of damping on a rolling sphere) and the MPC over-drove: of 14
  # dual-arm sweep episodes, 11 of them drops, 0.1 left 2 drops (1 of 15 on goals 0-1 of
  # every configuration), and the 2x friction error of tests/test_rmpc_loop.py is still
  # learned (p0 1 and 3 were not: 5.3 and 67 mm there).
  p0: 0.1
rls_model:
  # |z| <= 2: up to 2 m/s^2 of residual acceleration (a friction error of 0.2 g) and 2 1/s
  # of damping. With the default 50, the break-away transient (the object leaving
  # stiction) threw z far off in the first 50 ms of motion and the MPC commanded 0.4-0.6
  # rad: on the dual-arm sweep's first two goals of 15 configurations RMPC dropped 8 of 15
  # objects (1 with this bound, before rls.p0; median e_ss 27 -> 3.5 mm), and the 2x
  # friction error of tests/test_rmpc_loop.py is still learned (a tighter memory or an
  # innovation clip was not: both lose the cube or the cylinder there).
  z_bound: 2.0
  # The residual's features correct the paper's tanh friction law (its Coulomb level); they
  # cannot move the stiction law's break-away threshold (measured: 2x-friction cube on the
  # gimbal, tests/test_rmpc_loop.py, 12 mm in one replica with the stiction law).
  friction_law: tanh
friction_rls:
  # RMPC identifies the physics model's own friction coefficient (sliding regression plus
  # the floor a held object proves) and plans on the stiction law with it, instead of
  # fitting the paper's residual z to a smooth law (rls and rls_model above, used with
  # enabled: false). Measured on the dual-arm station under the paper's protocol (nominal
  # mu 0.1), all 18 configurations, one goal each, development seed 2026, 10 s
  # (docs/tuning.md): residual RMPC dropped 3 of 18 and stopped the mu 0.2 objects up to
  # 6.3 mm short with chatter; this keeps 18 of 18, every e_ss <= 3.2 mm.
  enabled: true
ppo_adapter:
  # The settings of the shipped policy, v10 (assets/policies/MODEL_CARD.md; the preset
  # lmpc_v10 pins them): one adapter update per MPC solve (25 x 2 ms = 50 ms; updates
  # between two solves never reach the plan); the observation of layout v2 (the model's
  # one-step velocity prediction error in every frame) plus the friction identifier's
  # planned mu and its standard deviation (identifier: the loop runs a FrictionRlsEstimator
  # beside the adapter); only the friction entries adapted (the 18 configurations' model
  # error lives there); a step bound of 0.5 logit units per update and no leak, so the
  # policy can follow the identifier within about one MPC period. The earlier policies run
  # with their own presets, which name them: lmpc_v1, lmpc_v4, lmpc_v9 (`--policy`
  # overrides).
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
  # The stiction friction law of the physics model (dart_drake.dynamics.physics
  # .sliding_friction), which PMPC and RMPC plan on too; policies up to v9 were trained on
  # the paper's tanh law and their presets set it.
  friction_law: stiction
