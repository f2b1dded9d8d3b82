"""Explicit random number generation: no global random state anywhere in focalnav."""

from __future__ import annotations

import numpy as np

from focalnav.core.errors import InputError

RngLike = np.random.Generator | int | None


def as_generator(rng: RngLike) -> np.random.Generator:
    """Return a :class:`numpy.random.Generator` for ``rng``.

    Parameters
    ----------
    rng : Generator, int or None
        A generator is returned as it is (shared state); an int seeds a new PCG64 generator;
        ``None`` means seed 0, so that an unseeded call is still reproducible.
    """
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None:
        return np.random.default_rng(0)
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        if rng < 0:
            raise InputError(f"seed must be a non-negative integer, got {rng}")
        return np.random.default_rng(int(rng))
    raise InputError(f"rng must be a numpy Generator, an int seed or None, got {type(rng).__name__}")
