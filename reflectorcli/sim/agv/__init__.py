"""The AGV's software: the estimator (an EKF with its biases), calibration at rest and on the
move, the mismatch logic, the scan cycle, the road controller and the drive's yaw-rate loop.

It sees sensor readings only and its own map (the plan); it never imports the truth
(:mod:`reflectorcli.sim.truth`), which an import-linter contract holds.
"""
