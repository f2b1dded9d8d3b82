"""Simulator of a SCAMP-5-class pixel processor array and on-sensor kernels.

``ppa`` knows nothing of worlds or robots: it turns irradiance images into registers, events
and numbers. See :mod:`focalnav.ppa.chip` for the instruction set and its semantics,
:mod:`focalnav.ppa.noise` for the error model and :mod:`focalnav.ppa.costs` for the cost model.
"""

from focalnav.ppa.chip import (
    ANALOG_REGISTERS,
    ANALOG_SOURCES,
    DIGITAL_REGISTERS,
    DIRECTIONS,
    PPA,
    ChipConfig,
)
from focalnav.ppa.costs import CostModel, InstructionCounts
from focalnav.ppa.noise import ErrorModel

__all__ = [
    "ANALOG_REGISTERS", "ANALOG_SOURCES", "DIGITAL_REGISTERS", "DIRECTIONS", "PPA", "ChipConfig",
    "CostModel", "ErrorModel", "InstructionCounts",
]
