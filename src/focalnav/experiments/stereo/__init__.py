"""Experiments of the stereo paper (2-4-2 road mapping, remapped-left vs right scores):
mapping accuracy and obstacle detection on the simulated road.
"""
