"""Target extraction by repeated flood-and-invert (Greatwood et al.; the VO paper's Fig. 5).

The image is binarised (white = PIX > threshold). One operation floods from every border PE
through the black PEs, turning them white, then inverts the image: after N operations only
regions enclosed by more than N boundaries survive. The bounding box of what remains is the
target. With ``extra_operations`` the kernel goes on and records at which operation each
surviving PE vanished, so that several targets with different ring counts can be told apart
(:func:`targets_by_ring_count`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from focalnav.core.config import param, validate
from focalnav.ppa.chip import PPA


@dataclass(frozen=True)
class FloodInvertConfig:
    """Parameters of :func:`flood_invert`."""

    threshold: int = param(64, "white where the 0..127 pixel value exceeds this (LSB)", ge=-128, le=127)
    operations: int = param(4, "flood-and-invert operations N (the VO paper's Fig. 5 shows 4)", ge=0, le=255)
    extra_operations: int = param(0, "further operations recording when each survivor vanishes", ge=0, le=255)

    def __post_init__(self) -> None:
        validate(self)


def flood_invert_step(ppa: PPA, image: str, *, black: str, filled: str) -> None:
    """One operation on digital ``image``: flood the border-connected black PEs white, invert."""
    ppa.NOT(black, image)
    # seeds = image: disjoint from the mask ``black``, so the flood starts at the border only
    ppa.flood(filled, image, black, boundary_as_source=True)
    ppa.OR(image, image, filled)
    ppa.NOT(image, image)


def flood_invert(ppa: PPA, config: FloodInvertConfig = FloodInvertConfig(), *, src: str = "A",
                 image: str = "R1", black: str = "R2", filled: str = "R3"):
    """Run N flood-and-invert operations on the binarised ``src``.

    Returns
    -------
    mask : ndarray of shape (H, W) or (B, H, W), bool
        The PEs that survive N operations.
    bbox : tuple (row0, col0, row1, col1) inclusive, or None (a list of them for a batch)
        Bounding box of ``mask``.
    vanish_op : ndarray like ``mask``, int16
        With ``extra_operations``: for each PE of ``mask`` or of a hole enclosed by it, the
        operation (N + 1, N + 2, ...) after which it is no longer inside what is left (white or
        an enclosed black hole), -1 if it still is after them all; 0 elsewhere. All 0 without.
        A target enclosed by m boundaries vanishes at operation m. The extra operations cost
        one NOT and one flood more than ``extra_operations`` plain steps.
    """
    ppa.set_in(config.threshold)
    ppa.sub("NEWS", src, "IN")
    ppa.binarise(image, "NEWS")
    for _ in range(config.operations):
        flood_invert_step(ppa, image, black=black, filled=filled)
    mask = ppa.peek(image)
    bbox = ppa.bounding_box(image)
    vanish = np.zeros(mask.shape, np.int16)
    if config.extra_operations:
        # a PE is inside a target while it is white or in an enclosed black hole, i.e. not
        # reached by the flood from the border through the black PEs (whiteness alone says
        # nothing: every white PE turns black at each operation)
        ppa.NOT(black, image)
        ppa.flood(filled, image, black, boundary_as_source=True)
        inside = ~ppa.peek(filled)
        vanish[inside] = -1
        for k in range(config.extra_operations):
            ppa.OR(image, image, filled)  # the rest of the operation (flood_invert_step)
            ppa.NOT(image, image)
            ppa.NOT(black, image)  # the start of the next one tells what is still inside
            ppa.flood(filled, image, black, boundary_as_source=True)
            still = ~ppa.peek(filled)
            vanish[inside & ~still & (vanish == -1)] = config.operations + k + 1
    return mask, bbox, vanish


def targets_by_ring_count(mask: np.ndarray, vanish_op: np.ndarray) -> list[tuple[tuple[int, int, int, int], int]]:
    """Host post-processing: each target, a 4-connected region of ``mask`` with its holes
    filled (so the nested rings of one target are one region), as (bbox, vanish operation),
    sorted by the operation at which it vanished (fewest rings first; -1 = survived)."""
    from scipy import ndimage

    labels, _n = ndimage.label(ndimage.binary_fill_holes(mask))
    out = []
    for idx, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None:
            continue
        region = labels[sl] == idx
        ops = vanish_op[sl][region]
        op = int(ops.max()) if (ops >= 0).all() else -1
        out.append(((sl[0].start, sl[1].start, sl[0].stop - 1, sl[1].stop - 1), op))
    return sorted(out, key=lambda t: (t[1] < 0, t[1], t[0]))


def flood_invert_reference(white: np.ndarray, operations: int) -> np.ndarray:
    """Independent reference with scipy.ndimage.binary_propagation: bool (H, W) survivors."""
    from scipy import ndimage

    img = np.asarray(white, bool).copy()
    cross = ndimage.generate_binary_structure(2, 1)
    for _ in range(operations):
        black = ~img
        seeds = np.zeros_like(black)
        seeds[[0, -1], :] = black[[0, -1], :]
        seeds[:, [0, -1]] |= black[:, [0, -1]]
        filled = ndimage.binary_propagation(seeds, structure=cross, mask=black)
        img = ~(img | filled)
    return img
