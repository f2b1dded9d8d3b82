"""train_adam: gradient equals the finite-difference gradient, loss falls, reproducible."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.learn.adam import train_adam
from focalnav.learn.recurrent import LayerRecurrentNet
from focalnav.learn.trainbr import _prepare, _rtrl, _sse


def _data(S=3, T=80, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(S, T, 1))
    y = np.zeros_like(u)
    for t in range(1, T):
        y[:, t] = 0.7 * y[:, t - 1] + 0.3 * u[:, t]
    return u, y


def test_gradient_matches_finite_differences():
    u, y = _data(S=2, T=15)
    net = LayerRecurrentNet.create(1, 3, 1, rng=0).configure(u, y)
    Xs, Ts, valid = _prepare(net, u, y, None)
    w = net.params + 0.2
    g = 2.0 * _rtrl(net, w, Xs, Ts, valid, "grad")["Jte"]
    h = 1e-6
    fd = np.array([(_sse(net, w + h * np.eye(len(w))[i], Xs, Ts, valid)
                    - _sse(net, w - h * np.eye(len(w))[i], Xs, Ts, valid)) / (2 * h)
                   for i in range(len(w))])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7)


def test_adam_reduces_loss_and_is_reproducible():
    u, y = _data()
    net = LayerRecurrentNet.create(1, 4, 1, rng=0)
    r1 = train_adam(net, u, y, epochs=150, lr=0.02, weight_decay=1e-4, rng=0)
    r2 = train_adam(net, u, y, epochs=150, lr=0.02, weight_decay=1e-4, rng=0)
    np.testing.assert_array_equal(r1.params, r2.params)
    assert r1.loss.shape == r1.mse.shape == (151,)
    assert r1.final_mse < 0.2 * r1.mse[0]
    assert r1.stop_reason == "epochs" and r1.epochs == 150
    r3 = train_adam(net, u, y, epochs=5, init_noise=0.1, rng=1)
    r4 = train_adam(net, u, y, epochs=5, init_noise=0.1, rng=1)
    np.testing.assert_array_equal(r3.params, r4.params)


def test_adam_bad_input():
    u, y = _data(S=1, T=10)
    net = LayerRecurrentNet.create(1, 2, 1, rng=0)
    with pytest.raises(InputError):
        train_adam(net, u, y, epochs=3, lr=-1.0)
    with pytest.raises(InputError):
        train_adam(net, u, y, epochs=3, weight_decay=-1.0)
    bad = u.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(InputError):
        train_adam(net, bad, y, epochs=3)
    with pytest.raises(InputError):
        train_adam(net, u, y[:, :5], epochs=3)
