"""LayerRecurrentNet: sizes, scaling, forward == step-by-step, save/load, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.learn.recurrent import (
    LayerRecurrentNet,
    n_params_for,
    nguyen_widrow,
    phase_lead,
    trim_inputs,
)


def _data(S=3, T=9, n_in=4, n_out=2, seed=0):
    rng = np.random.default_rng(seed)
    return 5.0 * rng.normal(size=(S, T, n_in)) + 3.0, 2.0 * rng.normal(size=(S, T, n_out)) - 1.0


def _naive_forward(net, X):
    """The layrecnet equations written out one sequence and one step at a time."""
    iw, lw, b1, lw2, b2 = net.unpack()
    out = np.zeros((X.shape[0], X.shape[1], net.n_out))
    for s in range(X.shape[0]):
        a = np.zeros(net.n_hidden)
        for t in range(X.shape[1]):
            p = 2.0 * (X[s, t] - net.input_min) / (net.input_max - net.input_min) - 1.0
            a = np.tanh(iw @ p + lw @ a + b1)
            ys = lw2 @ a + b2
            out[s, t] = (ys + 1.0) * (net.target_max - net.target_min) / 2.0 + net.target_min
    return out


def test_n_params_paper():
    assert n_params_for(40, 12, 1) == 649
    assert LayerRecurrentNet.create(40, 12, 1, rng=0).n_params == 649
    assert nguyen_widrow(40, 12, 1, rng=0).shape == (649,)


def test_unpack_layout():
    net = LayerRecurrentNet(3, 2, 1, np.arange(n_params_for(3, 2, 1), dtype=float))
    iw, lw, b1, lw2, b2 = net.unpack()
    np.testing.assert_array_equal(iw, [[0, 1, 2], [3, 4, 5]])
    np.testing.assert_array_equal(lw, [[6, 7], [8, 9]])
    np.testing.assert_array_equal(b1, [10, 11])
    np.testing.assert_array_equal(lw2, [[12, 13]])
    np.testing.assert_array_equal(b2, [14])


def test_nguyen_widrow_seeded_and_magnitude():
    a = nguyen_widrow(40, 12, 1, rng=3)
    b = nguyen_widrow(40, 12, 1, rng=3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, nguyen_widrow(40, 12, 1, rng=4))
    net = LayerRecurrentNet(40, 12, 1, a)
    iw, lw, *_ = net.unpack()
    rows = np.linalg.norm(np.hstack([iw, lw]), axis=1)
    np.testing.assert_allclose(rows, 0.7 * 12 ** (1 / 52))


def test_mapminmax_scaling_and_constant_row():
    X, Y = _data()
    X[:, :, 1] = 7.5  # constant input passes through unchanged
    net = LayerRecurrentNet.create(4, 3, 2, rng=0, X=X, Y=Y)
    Xs = net.scale_inputs(X)
    for j in (0, 2, 3):
        assert Xs[:, :, j].min() == pytest.approx(-1.0)
        assert Xs[:, :, j].max() == pytest.approx(1.0)
    np.testing.assert_array_equal(Xs[:, :, 1], 7.5)
    np.testing.assert_allclose(net.unscale_targets(net.scale_targets(Y)), Y, rtol=1e-12, atol=1e-12)


def test_forward_matches_naive_and_step():
    X, Y = _data()
    net = LayerRecurrentNet.create(4, 5, 2, rng=1, X=X, Y=Y)
    out = net.forward(X)
    assert out.shape == (3, 9, 2)
    np.testing.assert_allclose(out, _naive_forward(net, X), rtol=1e-12, atol=1e-12)
    for s in range(X.shape[0]):
        net.reset()
        steps = np.array([net.step(X[s, t]) for t in range(X.shape[1])])
        np.testing.assert_allclose(steps, out[s], rtol=1e-12, atol=1e-12)
    net.reset()
    batched = np.array([net.step(X[:, t]) for t in range(X.shape[1])]).transpose(1, 0, 2)
    np.testing.assert_allclose(batched, out, rtol=1e-12, atol=1e-12)


def test_step_batch_change_needs_reset():
    net = LayerRecurrentNet.create(4, 3, 1, rng=0)
    net.step(np.zeros(4))
    with pytest.raises(InputError):
        net.step(np.zeros((2, 4)))
    net.reset()
    assert net.step(np.zeros((2, 4))).shape == (2, 1)


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_save_load_round_trip_exact(tmp_path, suffix):
    X, Y = _data()
    net = LayerRecurrentNet.create(4, 5, 2, rng=2, X=X, Y=Y)
    path = net.save(tmp_path / f"net{suffix}")
    back = LayerRecurrentNet.load(path)
    for name in ("params", "input_min", "input_max", "target_min", "target_max"):
        np.testing.assert_array_equal(getattr(back, name), getattr(net, name))
    np.testing.assert_array_equal(back.forward(X), net.forward(X))
    again = LayerRecurrentNet.from_json(net.to_json())
    np.testing.assert_array_equal(again.params, net.params)


def test_load_errors_name_the_file(tmp_path):
    missing = tmp_path / "nope.json"
    with pytest.raises(InputError, match=r"nope\.json"):
        LayerRecurrentNet.load(missing)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(InputError, match=r"bad\.json"):
        LayerRecurrentNet.load(bad)
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"format": "other"}), encoding="utf-8")
    with pytest.raises(InputError, match=r"wrong\.json"):
        LayerRecurrentNet.load(wrong)
    badnpz = tmp_path / "bad.npz"
    badnpz.write_bytes(b"garbage")
    with pytest.raises(InputError, match=r"bad\.npz"):
        LayerRecurrentNet.load(badnpz)
    d = LayerRecurrentNet.create(2, 2, 1, rng=0).to_dict()
    d["params"] = d["params"][:-1]
    short = tmp_path / "short.json"
    short.write_text(json.dumps(d), encoding="utf-8")
    with pytest.raises(InputError, match=r"short\.json"):
        LayerRecurrentNet.load(short)
    with pytest.raises(InputError):
        LayerRecurrentNet.create(2, 2, 1).save(tmp_path / "net.pkl")


def test_bad_inputs():
    net = LayerRecurrentNet.create(4, 3, 1, rng=0)
    with pytest.raises(InputError):
        net.forward(np.zeros((2, 5, 3)))
    with pytest.raises(InputError):
        net.forward(np.zeros((5, 4)))
    X = np.zeros((1, 5, 4))
    X[0, 2, 1] = np.nan
    with pytest.raises(InputError):
        net.forward(X)
    with pytest.raises(InputError):
        net.step(np.full(4, np.inf))
    with pytest.raises(InputError):
        LayerRecurrentNet(4, 3, 1, np.zeros(5))
    with pytest.raises(InputError):
        LayerRecurrentNet(0, 3, 1, np.zeros(5))
    with pytest.raises(InputError):
        net.configure(np.zeros((2, 5, 4)), np.zeros((2, 4, 1)))


def test_phase_lead():
    Y = np.arange(2 * 10).reshape(2, 10, 1).astype(float)
    X = -Y
    Yl = phase_lead(Y, 3)
    Xt = trim_inputs(X, 3)
    assert Yl.shape == Xt.shape == (2, 7, 1)
    np.testing.assert_array_equal(Yl[:, :, 0], Y[:, 3:, 0])  # y_target(t) = y(t + 3)
    np.testing.assert_array_equal(Xt, X[:, :7])
    np.testing.assert_array_equal(phase_lead(Y[0], 3), Y[0, 3:])
    with pytest.raises(InputError):
        phase_lead(Y, 10)
    with pytest.raises(InputError):
        phase_lead(Y, -1)
