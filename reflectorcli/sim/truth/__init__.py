"""The simulator's truth: the vehicle body, its sensors, the lidar and its kernel, the world the
lidar sees, the noise pools, and the faults that happen to the vehicle and the world.

Nothing here reads the AGV's software (:mod:`reflectorcli.sim.agv`); what leaves this package
for the software are sensor readings only (odometer, gyro, compass, wheel speeds, lidar ranges
and bearings). The truth labels of a scan (which reflector made each return) stay with the run
loop for scoring.
"""
