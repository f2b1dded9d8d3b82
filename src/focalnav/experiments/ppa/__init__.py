"""Experiments on the PPA simulator itself: the on-sensor kernels against reference
implementations (``ppa-kernels-v1``); :mod:`.files` is the library behind ``focalnav ppa run``.
"""
