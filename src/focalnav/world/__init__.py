"""The simulated world: scenes, named scenarios, a CPU renderer, vehicles, sensors and a
fixed-rate loop that records episodes; it knows nothing of PPAs (see :mod:`focalnav.world.drive`).
"""
