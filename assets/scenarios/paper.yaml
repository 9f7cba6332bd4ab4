# The paper's settings (DART, Table I; REFERENCE.md for the values taken from the code).
# Starts from the dataclass defaults (the paper's values where it gives them), not from
# default.yaml's tuning.
base: ""
station: dual_arm
plant_config:
  time_step: 0.002  # Ts: simulation step 2 ms (500 Hz)
  discrete_contact_approximation: lagged  # not sap: docs/simulation.md
  contact_model: point
impedance_qp:
  period: 0.002
  translational_stiffness: 5000.0  # K = diag(5000 I3, 50 I3)
  rotational_stiffness: 50.0
  null_stiffness: 7.0              # K_null = 7 I
  posture_weight: 0.1              # W_pos = 0.1 I (authors' code)
  impedance_weights: [1.0, 1.0, 1.0, 10.0, 10.0, 10.0]  # W_imp diag(10,10,10,1,1,1), Drake order [rot; trans]
  integral_gain: 0.0               # the paper's controller has no integral action
tilt_shaper:
  max_tilt: 0.6                    # |u_roll|, |u_pitch| <= 0.6 rad
object:
  shape: cube
  mass: 1.0
  friction: 0.1
  hunt_crossley_dissipation: 0.0   # the simulated contact, not the paper's: default.yaml
tray:
  hunt_crossley_dissipation: 0.0
goal: [0.1, 0.0]
duration: 20.0
mpc:                               # Table I (TrayTiltMpcConfig.paper())
  time_step: 0.002                 # Ts 2 ms, re-solved every step
  horizon: 20                      # N 20: a 40 ms horizon
  Qp: 250.0                        # Q = diag(Qp I2, Qv I2)
  Qv: 2.0
  QR_u: 0.2                        # Q_R = 0.2 I4 on [u; du]
  QR_du: 0.2
  u_max: 0.6                       # |u| <= 0.6 rad
  du_max: 0.06                     # |du| <= 0.06 rad per step (RMPC code)
  v_max: 0.2                       # |v| <= 0.2 m/s (RMPC code)
  position_limit_weight: 0.0       # the paper bounds no position (no tray-edge bound)
