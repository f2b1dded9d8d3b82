"""Proximity system: the mean of several proximity networks for one IR sensor (issue 24).

One network trained on 166 s of driving overfits: which initialisation ``sample`` gives a
good left or right network is down to the draw (docs/proximity.md, M-N study). Averaging the
outputs of networks from several initialisations, and of the *mirrored* twin of each (the
right network run on the left-right mirrored features estimates the left sensor: both are
trained on the same mirrored-augmented data), lowers that variance without more data.

:class:`EnsembleNet` looks like a :class:`~focalnav.systems.proximity.train.TrainedProximityNet`
to :func:`~focalnav.systems.proximity.approach.network_outputs` and the closed loop
(``side``, ``mask`` and a ``net`` with ``forward``, ``step`` and ``reset``); its ``mask`` is
``"1111"`` (it takes all 40 features and masks them per member).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from focalnav.core.errors import InputError
from focalnav.systems.proximity.features import mask_features, mirror
from focalnav.systems.proximity.train import SIDES, TrainedProximityNet

#: The side whose network, run on mirrored features, estimates a side's sensor.
MIRROR_SIDE = {"left": "right", "centre": "centre", "right": "left"}


@dataclass(frozen=True, eq=False)
class _MeanNet:
    """The mean output of member networks; each member: (network, mask, mirrored input)."""

    members: tuple[tuple[TrainedProximityNet, bool], ...]

    def reset(self) -> None:
        for m, _ in self.members:
            m.net.reset()

    def step(self, x: np.ndarray) -> np.ndarray:
        """x (40,) features of one step -> (1,) m, the members' mean (each keeps its state)."""
        x = np.asarray(x, np.float64)
        outs = [np.ravel(m.net.step(mask_features(mirror(x) if mir else x, m.mask)))[0] for m, mir in self.members]
        return np.array([float(np.mean(outs))])

    def forward(self, X: np.ndarray) -> np.ndarray:
        """X (B, T, 40) -> (B, T, 1) m, each member from a fresh state."""
        X = np.asarray(X, np.float64)
        outs = [m.net.forward(mask_features(mirror(X) if mir else X, m.mask)) for m, mir in self.members]
        return np.mean(outs, axis=0)


@dataclass(frozen=True, eq=False)
class EnsembleNet:
    """The estimate of one IR sensor (``side``) as the mean of member networks.

    Attributes
    ----------
    side : "left", "centre" or "right"
    net : the members' mean (``forward`` (B, T, 40) -> (B, T, 1) m; ``step``; ``reset``)
    members : the member networks with, for each, whether it reads mirrored features
    mask : "1111" (the ensemble reads all 40 features; members mask their own)
    """

    side: str
    net: _MeanNet
    mask: str = "1111"

    @property
    def members(self) -> tuple[tuple[TrainedProximityNet, bool], ...]:
        return self.net.members


def ensemble_nets(network_sets: Sequence[Sequence[TrainedProximityNet]], *, mirrored: bool = True
                  ) -> tuple[EnsembleNet, EnsembleNet, EnsembleNet]:
    """Left, centre and right :class:`EnsembleNet` from one or more sets of three networks
    (left, centre, right; e.g. one set per initialisation sample). With ``mirrored`` each
    side also averages its mirror twin of every set (:data:`MIRROR_SIDE` on mirrored
    features), so an ensemble of K sets has 2K members per side."""
    sets = [tuple(s) for s in network_sets]
    if not sets:
        raise InputError("an ensemble needs at least one set of networks")
    for s in sets:
        if [m.side for m in s] != list(SIDES):
            raise InputError(f"each network set must be left, centre, right, got {[m.side for m in s]}")
    out = []
    for side, col in SIDES.items():
        members = [(s[col], False) for s in sets]
        if mirrored:
            members += [(s[SIDES[MIRROR_SIDE[side]]], True) for s in sets]
        # own copies: a network's step() keeps state, and one network may serve two streams
        # (the centre one plain and mirrored; the right one for the right and the left sensor)
        members = [(replace(m, net=copy.deepcopy(m.net)), mir) for m, mir in members]
        out.append(EnsembleNet(side, _MeanNet(tuple(members))))
    return tuple(out)  # type: ignore[return-value]


__all__ = ["MIRROR_SIDE", "EnsembleNet", "ensemble_nets"]
