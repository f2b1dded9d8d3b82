"""Experiments of the proximity paper (on-sensor features -> tiny recurrent nets -> IR-like
proximity -> reactive avoidance): data set, M-N study, stages, latency, closed-loop avoidance.
"""
