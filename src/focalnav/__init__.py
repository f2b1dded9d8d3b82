"""focalnav: lightweight vision-based robot navigation on simulated pixel processor arrays.

Layers (imports go one way, down this list): ``cli``/``report`` -> ``experiments`` ->
``systems`` -> ``learn``/``control`` -> ``ppa``/``world`` -> ``core``.
"""

__version__ = "0.1.0"
