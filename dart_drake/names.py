"""The names a scenario, the command line and a sweep choose from.

Plain tuples with no imports, so that the command line's help and choices cost nothing to
load.
"""

#: The controllers (`MakeClosedLoop`'s ``method``): the MPC on the physics model, plus a
#: residual learnt online by recursive least squares, plus parameters adapted by a PPO policy.
METHODS = ("pmpc", "rmpc", "lmpc")

#: ``Scenario.station``: two xArm7s holding the tray, or the tray on a pitch-roll gimbal.
STATIONS = ("dual_arm", "gimbal")

#: ``ObjectConfig.shape`` (and the physics models' ``shape``), in the paper's table order.
SHAPES = ("cube", "cylinder", "sphere")
