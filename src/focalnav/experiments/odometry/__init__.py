"""Experiments of the PPA visual-odometry paper (downward on-sensor VO on a multirotor):
the rectangle/complex circuits and the comparison with GPS and a PX4FLOW-style sensor.
"""
