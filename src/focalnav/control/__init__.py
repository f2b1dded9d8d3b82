"""Reactive controllers shared by systems and environments (IR-threshold steering, optic-flow
balance); a system's own controller lives in its package (e.g. :mod:`focalnav.systems.laser.controller`).
"""
