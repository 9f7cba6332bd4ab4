station: dual_arm
plant_config:
  time_step: 0.002
  use_sampled_output_ports: true
  penetration_allowance: 0.001
  stiction_tolerance: 0.0001
  contact_model: point
  discrete_contact_approximation: lagged
  sap_near_rigid_threshold: 1.0
  contact_surface_representation: polygon
  adjacent_bodies_collision_filters: true
left_base:
  translation: [-0.7, 0.0, 0.0]
  rotation: !Rpy
    deg: [0.0, -0.0, 0.0]
right_base:
  translation: [0.7, 0.0, 0.0]
  rotation: !Rpy
    deg: [0.0, 0.0, 180.0]
tray:
  size: [0.4, 0.3, 0.01]
  mass: 1.0
  center: [0.0, 0.0, 0.35]
  grasp_offset: 0.175
  hunt_crossley_dissipation: 0.0
object:
  shape: cube
  mass: 1.0
  friction: 0.1
  size: 0.05
  length: 0.05
  initial_position: [0.0, 0.0]
  initial_yaw: 0.0
  corner_sphere_radius: 0.001
  hunt_crossley_dissipation: 0.0
goal: [0.1, 0.0]
goals: []
impedance_qp:
  period: 0.002
  translational_stiffness: 5000.0
  rotational_stiffness: 50.0
  null_stiffness: 7.0
  posture_weight: 0.1
  impedance_weights: [1.0, 1.0, 1.0, 10.0, 10.0, 10.0]
  integral_gain: 10.0
  integral_limit: 0.02
  posture_in_mass_metric: true
  rigid_grasp_weight: 100.0
  acceleration_feedforward: true
  torque_margin: 0.95
  velocity_margin: 0.9
  position_margin: 0.02
  solver: osqp
tilt_shaper:
  wn: 25.0
  zeta: 0.9
  rate_limit: 1.0
  accel_limit: 40.0
  max_tilt: 0.6
gimbal:
  kp: 2000.0
  kd: 40.0
  roll_wn: 24.6
  roll_zeta: 0.88
  pitch_wn: 16.5
  pitch_zeta: 0.68
estimator:
  period: 0.002
  position_noise: 0.0
  velocity_noise: 0.0
  delay_steps: 0
  seed: 0
model:
  friction_scale: 1.0
  mass_scale: 1.0
  protocol: paper
  nominal_friction: 0.1
  servo_natural_frequency: 25.0
  servo_damping_ratio: 0.9
  servo_limits: true
  stiction_ratio: 1.0
  stribeck_velocity: 0.01
  viscous_damping: 0.0
  tanh_eps: 0.02
  friction_direction: isotropic
  friction_law: stiction
  cylinder_heading: true
mpc:
  time_step: 0.05
  horizon: 16
  integrator: rk4
  Qp: 250.0
  Qv: 2.0
  Q_tilt: 0.0
  Q_tilt_rate: 0.0
  Q_N_scale: 1.0
  QR_u: 0.05
  QR_du: 0.2
  u_max: 0.6
  du_max: 0.12
  v_max: 0.2
  v_max_weight: 1000.0
  position_limit: []
  edge_margin: 0.02
  position_limit_weight: 10000.0
  max_consecutive_failures: 5
  preconditioning: true
  constraint_screening: 0.5
  cold_start_rounds: 4
  breakaway: true
  breakaway_tilt: 0.3
  breakaway_steps: 5
  breakaway_min_error: 0.001
  breakaway_max_speed: 0.005
  breakaway_max_iter: 6
  breakaway_rounds: 1
  breakaway_updates: 8
  breakaway_cooldown: 0.25
  breakaway_min_progress: 0.1
  breakaway_retry_change: 0.05
  breakaway_hold_horizons: 2.0
  breakaway_hold_radius: 0.01
  breakaway_rest_speed: 0.001
  breakaway_retry_lost: true
  breakaway_retry_overshoot: true
  breakaway_record_first_try: true
  breakaway_require_motion: false
  breakaway_size_by_friction: false
  breakaway_friction_margin: 0.02
  ipopt_max_iter: 6
  ipopt_tol: 0.0001
  ipopt_acceptable_tol: 0.01
  ipopt_acceptable_iter: 1
  ipopt_acceptable_obj_change_tol: 1.0e-05
  ipopt_limited_memory_max_history: 20
  ipopt_max_cpu_time: 10.0
  ipopt_max_cpu_time_cold: 20.0
  ipopt_mu_strategy: adaptive
  ipopt_mu_init: 0.01
  ipopt_bound_push: 0.0001
  ipopt_spral_scaling: none
  ipopt_spral_nemin: 4
  ipopt_constr_mult_init_max: 0.0
  ipopt_extra_options: {}
  rollout_backend: numba
rls_model:
  features: paper
  eps: 0.1
  z_bound: 2.0
  damping_only: true
  friction_law: tanh
rls:
  forgetting: 0.995
  p0: 0.1
  period: 0.002
  trace_max: 10000.0
  p_min_eigenvalue: 1.0e-09
  max_innovation: 0.0
  trace_bound: cap_eigenvalues
  trace_reset_fraction: 0.9
  command_lag: 1
  clip_to_bounds: true
  min_speed: 0.01
  onset_delay: 0.0
  tilt_acceleration: measured
friction_rls:
  enabled: true
  forgetting: 0.995
  p0: 0.0025
  p_min: 1.0e-08
  period: 0.002
  command_lag: 1
  tilt_acceleration: measured
  min_speed: 0.03
  max_innovation: 0.0
  hold_speed: 0.002
  hold_time: 0.1
  hold_margin: 0.98
  mu_min: 0.01
  mu_max: 1.0
  caution: 1.0
  rest_caution: 0.0
  rest_time: 0.5
  floor_release_time: 0.1
  tray_acceleration: false
learned_model:
  drive_scale_max: 2.0
  friction_max: 1.0
  stiction_ratio_max: 3.0
  stribeck_velocity_max: 0.5
  viscous_damping_max: 20.0
  tanh_eps_max: 0.5
  rolling_inertia_max: 1.0
  r_min: 0.001
  friction_law: stiction
ppo_adapter:
  update_every: 25
  period: 0.002
  history: 4
  step_bound: 0.5
  smoothing: 0.0
  use_external_action: false
  position_scale: 0.1
  velocity_scale: 0.2
  tilt_scale: 0.6
  tilt_rate_scale: 5.0
  observation_clip: 10.0
  adapted: [mu_x, mu_y]
  prediction_error: true
  prediction_error_scale: 0.02
  excitation_speed: 0.0
  leak: 0.0
  identifier: true
  identifier_std_scale: 0.05
  policy: package://dart_drake/policies/lmpc_policy.pt
push:
  time: 0.0
  impulse: [0.0, 0.0, 0.0]
  duration: 0.01
faults:
  failure_fraction: 0.0
  mode: error
  seed: 0
  start_time: 0.0
monitor:
  lift_off_height: 0.01
duration: 20.0
seed: 0
base: ''
