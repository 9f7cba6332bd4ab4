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
goal: [0.1, 0.0]
duration: 20.0
