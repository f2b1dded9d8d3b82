"""Control latency: operation counts, the MCU model, and the whole step."""

from __future__ import annotations

import pytest

from focalnav.core.errors import InputError
from focalnav.learn import LayerRecurrentNet, n_params_for, step_operations
from focalnav.systems.proximity.latency import (
    CORTEX_M4,
    McuModel,
    control_latency,
    networks_wall_time,
)


@pytest.mark.parametrize(("n_in", "n_hidden"), [(40, 12), (10, 4), (20, 16), (1, 1)])
def test_operations_cover_every_parameter(n_in: int, n_hidden: int) -> None:
    ops = step_operations(n_in, n_hidden, 1)
    # every weight is one multiply-accumulate and every bias one add; scaling adds n_in + n_out MACs
    assert ops.macs + ops.adds - n_in - 1 == n_params_for(n_in, n_hidden, 1)
    assert ops.tanh == n_hidden


def test_paper_size_network() -> None:
    ops = step_operations(40, 12, 1)
    assert (ops.macs, ops.adds, ops.tanh) == (40 + 480 + 144 + 12 + 1, 13, 12)
    cycles = ops.macs * 4 + ops.adds * 2 + ops.tanh * 250 + 3 * 20
    assert CORTEX_M4.step_seconds(40, 12) == pytest.approx(cycles / 204e6, rel=1e-12)
    fast = McuModel(clock_hz=408e6)
    assert fast.step_seconds(40, 12) == pytest.approx(CORTEX_M4.step_seconds(40, 12) / 2)


def test_control_latency_adds_up() -> None:
    lat = control_latency(0.9e-3, 3e-3, n_hidden=12)
    assert lat.total_s == pytest.approx(0.9e-3 + 3 * CORTEX_M4.step_seconds(40, 12))
    assert lat.n_params == 649 and lat.networks_wall_s > 0
    assert lat.total_s < 4e-3  # the paper's bound, from counts (not a timing)


def test_bad_input() -> None:
    with pytest.raises(InputError, match="clock_hz"):
        McuModel(clock_hz=0)
    with pytest.raises(InputError, match="cycles_per_tanh"):
        McuModel(cycles_per_tanh=float("nan"))
    with pytest.raises(InputError):
        control_latency(float("nan"), 0.0)
    with pytest.raises(InputError):
        networks_wall_time([])
    with pytest.raises(InputError):
        networks_wall_time([LayerRecurrentNet.create(3, 2, 1, rng=0)], steps=0)
