"""Experiments of the laser paper (two laser dots -> distance by interpolation -> avoidance):
calibration accuracy (Table 1) and the obstacle course.
"""
