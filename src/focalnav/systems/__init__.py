"""The five navigation systems, one package each, wiring ``ppa``/``world``/``learn``/``control``:
``proximity``, ``laser``, ``odometry``, ``vofail``, ``stereo`` (see docs/architecture.md).
"""
