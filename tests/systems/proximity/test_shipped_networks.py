"""The network sets shipped with the package: the default networks-v3.json (proximity-approach-v3's
full profile, a mean of networks per sensor) and networks-v2.json (one network per sensor): they
load, say how they were made, and the default follows distance on a rendered approach."""

from __future__ import annotations

import numpy as np

from focalnav.learn import n_params_for
from focalnav.systems.proximity.approach import (
    approach_courses,
    approach_scores,
    drive_approach,
    network_outputs,
)
from focalnav.systems.proximity.ensemble import EnsembleNet
from focalnav.systems.proximity.features import feature_setup
from focalnav.systems.proximity.networks import default_network_set_path, load_network_set


def test_shipped_sets_load_and_name_their_origin() -> None:
    v3 = load_network_set(default_network_set_path())  # checksum verified on load
    assert default_network_set_path().name == "networks-v3.json"
    assert v3.setup == "v2" and v3.error == 0 and "export_networks_v3" in v3.produced_by
    twin = {"left": "right", "centre": "centre", "right": "left"}
    for e, side in zip(v3.networks, ("left", "centre", "right"), strict=True):
        assert isinstance(e, EnsembleNet) and e.side == side
        # samples 0 and 1 of this side, then the mirror side's two read mirrored features
        assert [(m.side, m.sample, mir) for m, mir in e.members] == [
            (side, 0, False), (side, 1, False), (twin[side], 0, True), (twin[side], 1, True)]
        for m, _ in e.members:
            assert (m.mask, m.n_hidden, m.trainer, m.epochs) == ("1111", 12, "trainbr", 40)
            assert m.net.n_params == n_params_for(40, 12, 1) < 700  # the paper: < 700 parameters each
    v2 = load_network_set(default_network_set_path().with_name("networks-v2.json"))
    assert "export_networks(" in v2.produced_by
    for m, side, e in zip(v2.networks, ("left", "centre", "right"), v3.networks, strict=True):
        assert (m.side, m.mask, m.n_hidden, m.sample) == (side, "1111", 12, 0) and np.isfinite(m.mean_test_mse)
        # v3's sample-0 member of a side is v2's network of that side (the same training)
        np.testing.assert_array_equal(e.members[0][0].net.params, m.net.params)


def test_shipped_centre_estimate_follows_the_container() -> None:
    # the straight approach at the IR-dark container of test room v2 at 1.2 m/s (73 steps; a
    # tuning course of proximity-approach-v2, not one of v3's held-out ones)
    course = next(c for c in approach_courses("proximity-test-room-v2") if c.name == "container/+0deg/1.2mps")
    a = drive_approach(course, scenario="proximity-test-room-v2", feature_config=feature_setup("v2"))
    nets = load_network_set(default_network_set_path())
    s = approach_scores([a], [network_outputs(nets.networks, a)], 1)
    assert s.n_in_range > 20
    # measured 0.95 (29 in-range steps; mean output 0.48 m in range vs 0.75 m beyond 1 m)
    assert s.spearman > 0.5 and s.mean_output_in_range < s.mean_output_far - 0.2
