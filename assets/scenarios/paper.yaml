# The paper's settings (DART, Table I; REFERENCE.md for the values taken from the code).
station: dual_arm
plant_config:
  time_step: 0.002  # Ts: simulation step 2 ms (500 Hz)
  discrete_contact_approximation: sap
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
goal: [0.1, 0.0]
duration: 20.0
