# dart_drake default scenario: the tuned settings every command uses unless told otherwise.
# Any field left out keeps the dataclass default (see dart_drake/scenario.py).
station: dual_arm
plant_config:
  time_step: 0.002
  discrete_contact_approximation: sap
  contact_model: point
object:
  shape: cube
  mass: 1.0
  friction: 0.1
impedance_qp:
  # Integral action on the grasp pose error removes the tilt error an off-centre object
  # causes against the 50 N m/rad rotational stiffness (15.8 -> 0.006 mrad for 2 kg at
  # (0.1, 0.08) m); the paper's controller has none (paper.yaml).
  integral_gain: 10.0
goal: [0.1, 0.0]
duration: 20.0
