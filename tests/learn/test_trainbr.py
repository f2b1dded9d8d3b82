"""trainbr: through-time Jacobian vs finite differences, hyperparameter formulas, MacKay fixed point."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.learn.recurrent import LayerRecurrentNet, phase_lead, trim_inputs
from focalnav.learn.trainbr import (
    bayesian_linear_regression,
    initial_hyperparameters,
    jacobian_through_time,
    lm_step,
    normal_equations,
    trainbr,
    update_hyperparameters,
)


def _fd_jacobian(net, p, X, Y, h=1e-6):
    cols = []
    for i in range(len(p)):
        pp, pm = p.copy(), p.copy()
        pp[i] += h
        pm[i] -= h
        cols.append((jacobian_through_time(net, pp, X, Y)[0] - jacobian_through_time(net, pm, X, Y)[0]) / (2 * h))
    return np.stack(cols, axis=1)


@pytest.mark.parametrize(("n_in", "n_hidden", "n_out", "S", "T", "seed"),
                         [(3, 4, 1, 2, 8, 0), (2, 3, 2, 3, 6, 1), (1, 5, 1, 1, 12, 2)])
def test_jacobian_matches_finite_differences(n_in, n_hidden, n_out, S, T, seed):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(S, T, n_in))
    Y = rng.normal(size=(S, T, n_out))
    net = LayerRecurrentNet.create(n_in, n_hidden, n_out, rng=seed, X=X, Y=Y)
    p = net.params + 0.3 * rng.normal(size=net.n_params)  # away from the init, LW matters
    e, J = jacobian_through_time(net, p, X, Y)
    assert e.shape == (S * T * n_out,)
    assert J.shape == (S * T * n_out, net.n_params)
    Jfd = _fd_jacobian(net, p, X, Y)
    np.testing.assert_allclose(J, Jfd, rtol=1e-5, atol=1e-5 * np.abs(Jfd).max())
    # errors are in the scaled target space, ordered (s, t, o)
    ys = net.scale_targets(Y) - net.scale_targets(net.with_params(p).forward(X))
    np.testing.assert_allclose(e, ys.reshape(-1), atol=1e-12)


def test_normal_equations_match_full_jacobian_with_padding():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(3, 11, 2))
    Y = rng.normal(size=(3, 11, 1))
    lengths = np.array([11, 7, 4])
    net = LayerRecurrentNet.create(2, 4, 1, rng=3, X=X, Y=Y)
    e, J = jacobian_through_time(net, None, X, Y, lengths=lengths)
    JtJ, Jte, E_D = normal_equations(net, None, X, Y, lengths=lengths, chunk=3)
    np.testing.assert_allclose(JtJ, J.T @ J, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Jte, J.T @ e, rtol=1e-12, atol=1e-12)
    assert E_D == pytest.approx(float(e @ e), rel=1e-12)
    # padding rows are zero
    assert np.all(e.reshape(3, 11)[1, 7:] == 0) and np.all(J.reshape(3, 11, -1)[2, 4:] == 0)


def test_initial_hyperparameters_hand_computed():
    # gamma = 5, beta = (20 - 5) / (2 * 3) = 2.5, alpha = 5 / (2 * 4) = 0.625
    assert initial_hyperparameters(5, 20, 3.0, 4.0) == pytest.approx((0.625, 2.5, 5.0))
    # n_err <= gamma -> beta = 1; E_W = 0 -> alpha = 1
    assert initial_hyperparameters(5, 4, 3.0, 0.0) == pytest.approx((1.0, 1.0, 5.0))


def test_update_hyperparameters_hand_computed():
    JtJ = np.diag([4.0, 1.0])
    alpha, beta = 2.0, 0.5
    # gamma = 2 - 2 * (1 / (0.5*4 + 2) + 1 / (0.5*1 + 2)) = 2 - 2 * (0.25 + 0.4) = 0.7
    a, b, g = update_hyperparameters(JtJ, alpha, beta, 10, E_D=3.0, E_W=0.5)
    assert g == pytest.approx(0.7)
    assert a == pytest.approx(0.7 / (2 * 0.5))
    assert b == pytest.approx((10 - 0.7) / (2 * 3.0))
    # non-diagonal J'J: same as the trace of the explicit inverse
    rng = np.random.default_rng(0)
    M = rng.normal(size=(6, 4))
    JtJ = M.T @ M
    _, _, g = update_hyperparameters(JtJ, 0.3, 1.7, 6, 1.0, 1.0)
    assert g == pytest.approx(4 - 0.3 * np.trace(np.linalg.inv(1.7 * JtJ + 0.3 * np.eye(4))))


def test_lm_step_formula():
    JtJ = np.array([[2.0, 0.5], [0.5, 1.0]])
    Jte = np.array([1.0, -2.0])
    w = np.array([0.3, 0.1])
    dw = lm_step(JtJ, Jte, w, alpha=0.2, beta=3.0, mu=0.05)
    expected = -np.linalg.inv(3.0 * JtJ + 0.25 * np.eye(2)) @ (3.0 * Jte + 0.2 * w)
    np.testing.assert_allclose(dw, expected, rtol=1e-12)


def _mackay(A, y, iters=2000):
    """Independent evidence-optimal ridge regression: MacKay's closed-form iteration.

    With E_D = 1/2 |e|^2 and E_W = 1/2 |w|^2: w = (A'A + r I)^-1 A'y with r = alpha/beta,
    gamma = sum lam_i / (lam_i + r) over the eigenvalues of A'A, alpha = gamma / |w|^2,
    beta = (n - gamma) / |e|^2.
    """
    lam, V = np.linalg.eigh(A.T @ A)
    b = V.T @ (A.T @ y)
    r = 1.0
    for _ in range(iters):
        w = V @ (b / (lam + r))
        gamma = float(np.sum(lam / (lam + r)))
        r_new = (gamma / (w @ w)) / ((len(y) - gamma) / np.sum((y - A @ w) ** 2))
        if abs(r_new - r) < 1e-15 * r:
            break
        r = r_new
    return w, gamma, r


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_linear_fixed_point_is_evidence_optimal_ridge(seed):
    rng = np.random.default_rng(seed)
    n, p = 60, 8
    A = rng.normal(size=(n, p))
    w_true = rng.normal(size=p) * np.array([1, 1, 1, 0.1, 0.1, 0.05, 0, 0])
    y = A @ w_true + 0.4 * rng.normal(size=n)
    res = bayesian_linear_regression(A, y, epochs=500, min_grad=0.0)
    w_ref, gamma_ref, r_ref = _mackay(A, y)
    np.testing.assert_allclose(res.w, w_ref, rtol=1e-7, atol=1e-9)
    assert res.gamma[-1] == pytest.approx(gamma_ref, rel=1e-7)
    assert res.alpha[-1] / res.beta[-1] == pytest.approx(r_ref, rel=1e-6)
    # trainbr's E_W = w'w (no 1/2): alpha = gamma / (2 w'w)
    assert res.alpha[-1] == pytest.approx(res.gamma[-1] / (2 * res.E_W[-1]), rel=1e-12)
    assert res.beta[-1] == pytest.approx((n - res.gamma[-1]) / (2 * res.E_D[-1]), rel=1e-12)


def test_history_follows_the_formulas():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(30, 4))
    y = A @ rng.normal(size=4) + 0.3 * rng.normal(size=30)
    res = bayesian_linear_regression(A, y, w0=0.1 * np.ones(4), epochs=5, min_grad=0.0)
    lam = np.linalg.eigvalsh(A.T @ A)
    a0, b0, g0 = initial_hyperparameters(4, 30, res.E_D[0], res.E_W[0])
    assert (res.alpha[0], res.beta[0], res.gamma[0]) == pytest.approx((a0, b0, g0))
    for i in range(1, res.epochs + 1):
        g = 4 - res.alpha[i - 1] * np.sum(1 / (res.beta[i - 1] * lam + res.alpha[i - 1]))
        assert res.gamma[i] == pytest.approx(g, rel=1e-10)
        assert res.alpha[i] == pytest.approx(g / (2 * res.E_W[i]), rel=1e-10)
        assert res.beta[i] == pytest.approx((30 - g) / (2 * res.E_D[i]), rel=1e-10)
        assert res.F[i] == pytest.approx(res.beta[i] * res.E_D[i] + res.alpha[i] * res.E_W[i])
    assert res.mu[1] == pytest.approx(0.005 * 0.1)  # first step accepted at once


def _filter_data(S=4, T=120, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(S, T, 1))
    y = np.zeros_like(u)
    for t in range(1, T):
        y[:, t] = 0.8 * y[:, t - 1] + 0.2 * u[:, t]
    return u, y + 0.01 * rng.normal(size=y.shape)


def test_trainbr_fits_first_order_filter_and_is_reproducible():
    u, y = _filter_data()
    net = LayerRecurrentNet.create(1, 4, 1, rng=0)
    r1 = trainbr(net, u, y, epochs=40)
    # reproducible: a second, shorter run from the same start retraces the first's objective
    # epoch for epoch (an earlier version trained twice for 40 epochs and compared the results)
    r2 = trainbr(net, u, y, epochs=8)
    assert r2.epochs == 8 and r1.epochs > 8
    np.testing.assert_array_equal(r2.F, r1.F[:9])
    np.testing.assert_array_equal(trainbr(net, u, y, epochs=8).params, r2.params)
    assert r1.F.shape == (r1.epochs + 1,)
    ys = r1.net.forward(u)
    mse = float(np.mean((ys - y) ** 2))
    assert mse < 0.05 * float(np.var(y))
    assert r1.mse < r1.E_D[0] / r1.n_err
    assert 0 < r1.gamma[-1] < r1.net.n_params
    # the filter needs the recurrence: a test sequence it never saw
    ut, yt = _filter_data(S=2, seed=9)
    assert float(np.mean((r1.net.forward(ut) - yt) ** 2)) < 0.1 * float(np.var(yt))


def test_trainbr_with_phase_lead_and_callback():
    u, y = _filter_data(S=2, T=60)
    seen = []
    res = trainbr(LayerRecurrentNet.create(1, 3, 1, rng=1), trim_inputs(u, 3), phase_lead(y, 3),
                  epochs=10, callback=lambda ep, w, F: seen.append(ep) or ep == 3)
    assert res.stop_reason == "callback" and seen == [1, 2, 3] and res.epochs == 3


def test_trainbr_bad_input():
    net = LayerRecurrentNet.create(2, 3, 1, rng=0)
    X = np.zeros((2, 5, 2))
    Y = np.zeros((2, 5, 1))
    Xn = X.copy()
    Xn[0, 0, 0] = np.nan
    with pytest.raises(InputError):
        trainbr(net, Xn, Y)
    Yn = Y.copy()
    Yn[1, 2, 0] = np.nan
    with pytest.raises(InputError):
        trainbr(net, X, Yn)
    with pytest.raises(InputError):
        trainbr(net, X, np.zeros((2, 4, 1)))
    with pytest.raises(InputError):
        trainbr(net, np.zeros((2, 5, 3)), Y)
    with pytest.raises(InputError):
        trainbr(net, X, Y, epochs=-1)
    with pytest.raises(InputError):
        trainbr(net, X, Y, mu_dec=2.0)
    with pytest.raises(InputError):
        jacobian_through_time(net, np.zeros(3), X, Y)
    with pytest.raises(InputError):
        bayesian_linear_regression(np.zeros((3, 2)), np.zeros(4))
