"""The feed-forward MLP: gradients and Jacobians against finite differences, trainers, I/O."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.learn.mlp import MLP, _jacobian, _loss_grad, n_mlp_params, train_mlp


def _data(n: int = 30, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform([0, 200], [640, 480], (n, 2))
    Y = np.c_[X[:, 0] - 0.2 * (X[:, 1] - 150), X[:, 1] + 0.01 * X[:, 0]]
    return X, Y


def test_sizes_and_forward_shapes() -> None:
    assert n_mlp_params(2, 4, 2) == 22
    net = MLP.create(2, 4, 2, rng=1)
    assert net.params.shape == (22,) and not net.params.flags.writeable
    assert net(np.zeros((5, 2))).shape == (5, 2) and net(np.zeros(2)).shape == (2,)


def test_gradient_and_lm_jacobian_match_finite_differences() -> None:
    X, Y = _data()
    net = MLP.create(2, 4, 2, rng=3).configure(X, Y)
    Xs, Ts = net.scale_inputs(X), net.scale_targets(Y)
    w = net.params.copy()
    loss, g = _loss_grad(net, w, Xs, Ts)
    e, J = _jacobian(net, w, Xs, Ts)
    assert np.isclose(loss, np.mean(e ** 2))
    eps = 1e-6
    num_g = np.empty_like(w)
    num_J = np.empty_like(J)
    for i in range(len(w)):
        d = np.zeros_like(w)
        d[i] = eps
        num_g[i] = (_loss_grad(net, w + d, Xs, Ts)[0] - _loss_grad(net, w - d, Xs, Ts)[0]) / (2 * eps)
        num_J[:, i] = (_jacobian(net, w + d, Xs, Ts)[0] - _jacobian(net, w - d, Xs, Ts)[0]) / (2 * eps)
    np.testing.assert_allclose(g, num_g, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(J, num_J, rtol=1e-5, atol=1e-8)


def test_input_jacobian_matches_finite_differences() -> None:
    X, Y = _data()
    net = train_mlp(MLP.create(2, 4, 2, rng=0), X, Y, method="lm", epochs=20).net
    p = X[:4]
    J = net.jacobian(p)
    eps = 1e-4
    for k in range(2):
        d = np.zeros(2)
        d[k] = eps
        num = (net(p + d) - net(p - d)) / (2 * eps)
        np.testing.assert_allclose(J[:, :, k], num, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("method", ["bp", "rprop", "lm"])
def test_trainers_reduce_the_error_and_are_deterministic(method: str) -> None:
    X, Y = _data()
    epochs = {"bp": 3000, "rprop": 1500, "lm": 60}[method]
    a = train_mlp(MLP.create(2, 4, 2, rng=5), X, Y, method=method, epochs=epochs)
    b = train_mlp(MLP.create(2, 4, 2, rng=5), X, Y, method=method, epochs=epochs)
    assert a.mse[-1] < 0.05 * a.mse[0]
    np.testing.assert_array_equal(a.net.params, b.net.params)
    rms = np.sqrt(np.mean(np.sum((a.net(X) - Y) ** 2, axis=1)))
    assert rms < {"bp": 6.0, "rprop": 6.0, "lm": 0.5}[method]


def test_goal_stops_training_and_json_round_trip() -> None:
    X, Y = _data()
    res = train_mlp(MLP.create(2, 4, 2, rng=0), X, Y, method="lm", epochs=500, goal=1e-4)
    assert res.stop_reason == "goal" and res.final_mse <= 1e-4 and res.epochs < 500
    back = MLP.from_dict(res.net.to_dict())
    np.testing.assert_array_equal(back(X), res.net(X))


def test_bad_input() -> None:
    net = MLP.create(2, 4, 2)
    X, Y = _data()
    with pytest.raises(InputError, match="method"):
        train_mlp(net, X, Y, method="quickprop")
    with pytest.raises(InputError, match="NaN"):
        train_mlp(net, np.where(X > 600, np.nan, X), Y)
    with pytest.raises(InputError, match="targets"):
        train_mlp(net, X, Y[:, :1])
    with pytest.raises(InputError, match="as many"):
        train_mlp(net, X, Y[:-1])
    with pytest.raises(InputError, match="shape"):
        net(np.zeros((3, 3)))
    with pytest.raises(InputError, match=r"not a focalnav\.MLP"):
        MLP.from_dict({"format": "other"})
    with pytest.raises(InputError, match="expected 22"):
        MLP(2, 4, 2, np.zeros(21), -np.ones(2), np.ones(2), -np.ones(2), np.ones(2))
