"""The names a scenario, the command line and a sweep choose from.

Plain tuples with no imports, so that the command line's help and choices cost nothing to
load.
"""

#: The controllers (`MakeClosedLoop`'s ``method``): the MPC on the physics model; the same
#: on the nominal model (``model.nominal_friction``) with no adaptation, the baseline that
#: shows what adaptation buys; with its friction identified online by recursive least
#: squares (or, ``friction_rls.enabled: false``, the paper's residual); plus parameters
#: adapted by a PPO policy.
METHODS = ("pmpc", "pmpc_nominal", "rmpc", "lmpc")

#: The paper's methods (Table II's columns; the robustness bench's default).
PAPER_METHODS = ("pmpc", "rmpc", "lmpc")

#: ``NominalModelConfig.protocol``: which methods are given the object's parameters.
PROTOCOLS = ("given", "paper")

#: ``Scenario.station``: two xArm7s holding the tray, or the tray on a pitch-roll gimbal.
STATIONS = ("dual_arm", "gimbal")

#: ``ObjectConfig.shape`` (and the physics models' ``shape``), in the paper's table order.
SHAPES = ("cube", "cylinder", "sphere")

#: ``dart-drake train --teacher`` choices ("" = PPO from scratch): "identifier" clones
#: `IdentifierTeacher`, the policy that follows the friction identifier.
TEACHERS = ("", "identifier")

#: ``plant_config.discrete_contact_approximation`` values the stations accept (SAP-family
#: solvers: the dual-arm grasps are weld constraints). The default is "lagged": the others
#: lift a sliding object off the tray (Drake's "gliding"; docs/simulation.md).
CONTACT_APPROXIMATIONS = ("sap", "similar", "lagged")
