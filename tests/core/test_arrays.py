from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import InputError


@pytest.mark.parametrize(("values", "kwargs", "match"), [
    (np.array(["a"]), {}, "expected a real numeric array, got dtype <U1"),
    (np.array([1 + 2j]), {}, "expected a real numeric array"),
    (np.array([object()]), {}, "dtype object"),
    (np.array([1.0, np.nan]), {}, "NaN or infinite"),
    (np.array([np.inf]), {}, "NaN or infinite"),
    (np.zeros((2, 3)), {"shape": (3, 2)}, r"expected shape \(3, 2\), got \(2, 3\)"),
    (np.zeros(4), {"ndim": 2}, "expected 2 dimensions"),
])
def test_bad_arrays_are_named(values: np.ndarray, kwargs: dict, match: str) -> None:
    with pytest.raises(InputError, match=match) as info:
        check_real_array(values, "frame 7", **kwargs)
    assert str(info.value).startswith("frame 7: ")


def test_good_arrays_pass_unchanged() -> None:
    for values in (np.zeros((2, 2), bool), np.arange(4, dtype=np.uint16), [[1.5, 2.0]]):
        out = check_real_array(values, "x")
        np.testing.assert_array_equal(out, np.asarray(values))
