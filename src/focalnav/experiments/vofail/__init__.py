"""Experiments of the VO-failure paper (label patches by later VO error, train a CNN):
the labelled data set and the prediction accuracy against baselines.
"""
