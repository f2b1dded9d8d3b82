"""The network set shipped with the package (proximity-approach-v2's full profile): it loads,
says how it was made, and follows distance on a rendered approach in the test room."""

from __future__ import annotations

import numpy as np

from focalnav.learn import n_params_for
from focalnav.systems.proximity.approach import (
    approach_courses,
    approach_scores,
    drive_approach,
    network_outputs,
)
from focalnav.systems.proximity.features import feature_setup
from focalnav.systems.proximity.networks import default_network_set_path, load_network_set


def test_shipped_set_loads_and_names_its_origin() -> None:
    nets = load_network_set(default_network_set_path())  # checksum verified on load
    assert nets.setup == "v2" and nets.error == 0
    assert "export_networks" in nets.produced_by
    for m, side in zip(nets.networks, ("left", "centre", "right"), strict=True):
        assert (m.side, m.mask, m.n_hidden, m.trainer, m.epochs) == (side, "1111", 12, "trainbr", 40)
        assert m.net.n_params == n_params_for(40, 12, 1) < 700  # the paper: < 700 parameters each
        assert np.isfinite(m.mean_test_mse)


def test_shipped_centre_network_follows_the_container() -> None:
    # the straight approach at the IR-dark container (0 deg, 0.7 m/s) of the test room v2
    course = approach_courses("proximity-test-room-v2", quick=True)[0]
    assert course.target == "container"
    a = drive_approach(course, scenario="proximity-test-room-v2", feature_config=feature_setup("v2"))
    nets = load_network_set(default_network_set_path())
    s = approach_scores([a], [network_outputs(nets.networks, a)], 1)
    assert s.n_in_range > 30
    # measured 0.63 (50 in-range steps; mean output 0.35 m in range vs 0.74 m beyond 1 m)
    assert s.spearman > 0.5 and s.mean_output_in_range < s.mean_output_far - 0.2
