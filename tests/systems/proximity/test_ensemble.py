"""EnsembleNet: the mean of member networks, plain and mirrored, in batch and step mode."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.learn import LayerRecurrentNet
from focalnav.systems.proximity.approach import Approach, ApproachCourse, network_outputs
from focalnav.systems.proximity.ensemble import ensemble_nets
from focalnav.systems.proximity.train import TrainedProximityNet


def _net(side: str, seed: int, mask: str = "1111") -> TrainedProximityNet:
    n_in = 10 * mask.count("1")
    net = LayerRecurrentNet.create(n_in, 3, 1, rng=np.random.default_rng(seed))
    return TrainedProximityNet(net=net, side=side, mask=mask, n_hidden=3, sample=seed, lead=3, trainer="trainbr",
                               train_mse=0.0, test_mse=(), mean_test_mse=float("nan"), epochs=0, train_s=0.0,
                               n_train_sequences=0)


def _mirror_by_hand(x: np.ndarray) -> np.ndarray:
    # 4 feature types x 2 rows x 5 columns: reverse the columns (independent of features.mirror)
    return x.reshape(*x.shape[:-1], 4, 2, 5)[..., ::-1].reshape(x.shape)


def test_ensemble_is_the_mean_of_plain_and_mirrored_members() -> None:
    sets = [[_net(s, 10 * k + i, mask="1111" if i != 1 else "1010") for i, s in enumerate(("left", "centre", "right"))]
            for k in range(2)]
    x = np.random.default_rng(5).uniform(0, 1, (1, 30, 40))
    ens = ensemble_nets(sets, mirrored=True)
    assert [e.side for e in ens] == ["left", "centre", "right"] and all(len(e.members) == 4 for e in ens)

    def out(m, inp):
        keep = np.concatenate([np.arange(10 * k, 10 * k + 10) for k in range(4) if m.mask[k] == "1"])
        return m.net.forward(inp[..., keep])[0, :, 0]

    xm = _mirror_by_hand(x)
    want_left = np.mean([out(s[0], x) for s in sets] + [out(s[2], xm) for s in sets], axis=0)
    want_centre = np.mean([out(s[1], x) for s in sets] + [out(s[1], xm) for s in sets], axis=0)
    a = Approach(ApproachCourse("c", "wall", (0.0, 0.0, 0.0), 1.0, 1.0), np.arange(30) / 50.0,
                 np.ones((30, 3)), x[0].astype(np.float32))
    got = network_outputs(ens, a)
    np.testing.assert_allclose(got[:, 0], want_left, atol=1e-6)
    np.testing.assert_allclose(got[:, 1], want_centre, atol=1e-6)
    # step mode (the closed loop) gives the batch result; members keep separate states even
    # where one network serves two streams (centre plain + mirrored)
    for e in ens:
        e.net.reset()
    stepped = np.array([[float(e.net.step(x[0, t])[0]) for e in ens] for t in range(30)])
    np.testing.assert_allclose(stepped, got, atol=1e-6)
    # without mirroring, one set is just the set
    plain = ensemble_nets(sets[:1], mirrored=False)
    np.testing.assert_allclose(network_outputs(plain, a), network_outputs(sets[0], a), atol=1e-9)


def test_ensemble_refuses_bad_sets() -> None:
    with pytest.raises(InputError, match="at least one"):
        ensemble_nets([])
    with pytest.raises(InputError, match="left, centre, right"):
        ensemble_nets([[_net("left", 0), _net("left", 1), _net("right", 2)]])


def test_ensemble_network_file_round_trip(tmp_path) -> None:
    import json

    from focalnav.systems.proximity.networks import load_network_set, save_network_set

    sets = [[_net(s, 20 + 3 * k + i) for i, s in enumerate(("left", "centre", "right"))] for k in range(2)]
    ens = ensemble_nets(sets)
    path = save_network_set(ens, tmp_path / "nets.json", setup="v2", produced_by="test")
    doc = json.loads(path.read_text())
    assert doc["version"] == 2 and [len(s["members"]) for s in doc["sides"]] == [4, 4, 4]
    back = load_network_set(path)
    x = np.random.default_rng(9).uniform(0, 1, (25, 40)).astype(np.float32)
    a = Approach(ApproachCourse("c", "wall", (0.0, 0.0, 0.0), 1.0, 1.0), np.arange(25) / 50.0, np.ones((25, 3)), x)
    np.testing.assert_allclose(network_outputs(back.networks, a), network_outputs(ens, a), atol=1e-12)
    doc["sides"][0]["members"][0]["mirrored"] = True  # an edit the checksum must catch
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="checksum"):
        load_network_set(path)


def test_version_2_file_with_bad_structure_is_refused(tmp_path) -> None:
    import copy
    import json

    from focalnav.systems.proximity import networks as pn

    sets = [[_net(s, 40 + i) for i, s in enumerate(("left", "centre", "right"))]]
    good = json.loads(pn.save_network_set(ensemble_nets(sets), tmp_path / "good.json", setup="v2").read_text())

    def refused(edit, match: str) -> None:
        doc = copy.deepcopy(good)
        edit(doc)
        body = {k: v for k, v in doc.items() if k != "sha256"}
        path = tmp_path / "bad.json"
        path.write_text(json.dumps({**body, "sha256": pn._digest(body)}))  # a valid checksum: the structure is wrong
        with pytest.raises(InputError, match=match) as err:
            pn.load_network_set(path)
        assert str(path) in str(err.value)

    refused(lambda d: d["sides"].pop(), "expected 3 sides")
    refused(lambda d: d["sides"][1].update(members=[]), "side 1 has no members")
    refused(lambda d: d["sides"][2]["members"][0].pop("network"), "members need 'network' and 'mirrored'")
    refused(lambda d: d["sides"][0]["members"][1].update(mirrored="false"), "'mirrored' must be true or false")
    refused(lambda d: d["sides"][0]["members"][0]["network"]["net"]["params"].pop(), "params must have shape")
    refused(lambda d: d["sides"][0]["members"][0]["network"].update(mask="1000"), "takes 40 inputs, not 10")
    refused(lambda d: d["sides"].reverse(), "left, centre, right")
    refused(lambda d: d.update(error="1"), "error level must be an integer 0-3")
    refused(lambda d: d.update(setup="v9"), "unknown feature set-up")
