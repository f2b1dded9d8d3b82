"""Bayesian-regularised Levenberg-Marquardt training (MATLAB ``trainbr``) with through-time Jacobians.

Errors and Jacobians are taken in the *scaled target space* (targets mapped to [-1, 1] by the
network's ``mapminmax`` scaling), where the network computes: ``e = t_scaled - y_scaled`` and
``J = de/dw = -dy_scaled/dw``. For a single output this only rescales E_D by a constant, which
``beta`` absorbs; the weights that trainbr reaches do not depend on it.

The Jacobian of a recurrent net is computed forward in time (real-time recurrent learning): the
sensitivity ``D(t) = da1(t)/dw_hidden`` obeys::

    D(t) = diag(1 - a1(t)^2) (dz(t)/dw explicit + LW D(t-1)),   D(0) = 0

for all sequences at once (shape (S, N, P_hidden)), so the delay is not treated as an input.

trainbr (REFERENCE.md section 2, MacKay / Foresee-Hagan), E_D = sum e^2, E_W = w'w,
F = beta E_D + alpha E_W::

    init   gamma = n_params, beta = (n_err - gamma) / (2 E_D) (1 if <= 0),
           alpha = gamma / (2 E_W) (1 if E_W = 0, as MATLAB)
    step   dw = -(beta J'J + (mu + alpha) I)^-1 (beta J'e + alpha w)
           accept if F(w + dw) < F(w) and mu *= mu_dec, else mu *= mu_inc and retry while
           mu <= mu_max
    after an accepted step
           gamma = n_params - alpha trace((beta J'J + alpha I)^-1)
           alpha = gamma / (2 E_W), beta = (n_err - gamma) / (2 E_D)

As in MATLAB's ``trainbr.m``, ``J'J`` in the gamma update is the one the step was computed with
(at the old weights, with the old alpha and beta), while E_W and E_D are those of the new weights.
F is then recomputed with the new alpha and beta. The result is the last iterate.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.progress import ProgressLog
from focalnav.learn.recurrent import (
    LayerRecurrentNet,
    check_targets,
    phase_lead,
    trim_inputs,
    valid_mask,
)

__all__ = [
    "LinearBRResult",
    "TrainResult",
    "bayesian_linear_regression",
    "initial_hyperparameters",
    "jacobian_through_time",
    "lm_step",
    "normal_equations",
    "phase_lead",
    "trainbr",
    "trim_inputs",
    "update_hyperparameters",
]

logger = logging.getLogger(__name__)


# ---------------------------------------------------------------------- through-time Jacobian
def _rtrl(net: LayerRecurrentNet, params: np.ndarray, Xs: np.ndarray, Ts: np.ndarray,
          valid: np.ndarray, mode: str, chunk: int = 64) -> dict[str, Any]:
    """Forward-in-time sensitivities; ``mode`` is "J" (full J), "normal" (J'J, J'e) or "grad" (J'e).

    Rows are ordered (s, t, o) in "J" mode; invalid (padding) steps give zero rows and errors.
    """
    iw, lw, b1, lw2, b2 = net.unpack(params)
    S, T, k = Xs.shape
    n, o = net.n_hidden, net.n_out
    P = net.n_params
    n_iw, n_lw = n * k, n * n
    p_hid = n_iw + n_lw + n
    ar = np.arange(n)
    D_iw = np.zeros((S, n, n, k))
    D_lw = np.zeros((S, n, n, n))
    D_b = np.zeros((S, n, n))
    a = np.zeros((S, n))
    U = Xs @ iw.T + b1
    lwt = lw.T
    chunk = max(1, min(chunk, T))
    buf = np.empty((chunk, S, o, P))
    ebuf = np.empty((chunk, S, o))
    out: dict[str, Any] = {"E_D": 0.0}
    if mode == "J":
        Jfull = np.empty((T, S, o, P))
        efull = np.empty((T, S, o))
    elif mode == "normal":
        JtJ = np.zeros((P, P))
        Jte = np.zeros(P)
    else:
        Jte = np.zeros(P)
    fill = 0
    t0 = 0
    for t in range(T):
        a_prev = a
        a = np.tanh(U[:, t] + a_prev @ lwt)
        g = 1.0 - a * a  # (S, n)
        # D(t) = g * (LW D(t-1) + explicit)
        D_iw = np.matmul(lw, D_iw.reshape(S, n, n * k)).reshape(S, n, n, k)
        D_iw[:, ar, ar, :] += Xs[:, t, None, :]
        D_iw *= g[:, :, None, None]
        D_lw = np.matmul(lw, D_lw.reshape(S, n, n * n)).reshape(S, n, n, n)
        D_lw[:, ar, ar, :] += a_prev[:, None, :]
        D_lw *= g[:, :, None, None]
        D_b = np.matmul(lw, D_b)
        D_b[:, ar, ar] += 1.0
        D_b *= g[:, :, None]
        y = a @ lw2.T + b2  # (S, o)
        m = valid[:, t].astype(np.float64)
        row = buf[fill]
        # J = -dy/dw, zeroed on padding steps
        row[:, :, :n_iw] = np.matmul(lw2, D_iw.reshape(S, n, n_iw))
        row[:, :, n_iw:n_iw + n_lw] = np.matmul(lw2, D_lw.reshape(S, n, n_lw))
        row[:, :, n_iw + n_lw:p_hid] = np.matmul(lw2, D_b)
        row[:, :, p_hid:] = 0.0
        blk = row[:, :, p_hid:p_hid + o * n].reshape(S, o, o, n)
        blk[:, np.arange(o), np.arange(o), :] = a[:, None, :]
        row[:, np.arange(o), p_hid + o * n + np.arange(o)] = 1.0
        row *= -m[:, None, None]
        ebuf[fill] = (Ts[:, t] - y) * m[:, None]
        fill += 1
        if fill == chunk or t == T - 1:
            B = buf[:fill].reshape(-1, P)
            e = ebuf[:fill].reshape(-1)
            out["E_D"] += float(e @ e)
            if mode == "J":
                Jfull[t0:t0 + fill] = buf[:fill]
                efull[t0:t0 + fill] = ebuf[:fill]
            elif mode == "normal":
                JtJ += B.T @ B
                Jte += B.T @ e
            else:
                Jte += B.T @ e
            t0 += fill
            fill = 0
    if mode == "J":
        out["J"] = Jfull.transpose(1, 0, 2, 3).reshape(S * T * o, P)
        out["e"] = efull.transpose(1, 0, 2).reshape(S * T * o)
    elif mode == "normal":
        out["JtJ"] = JtJ
        out["Jte"] = Jte
    else:
        out["Jte"] = Jte
    return out


def _prepare(net: LayerRecurrentNet, X: Any, Y: Any, lengths: Any) -> tuple[np.ndarray, ...]:
    if not isinstance(net, LayerRecurrentNet):
        raise InputError(f"net must be a LayerRecurrentNet, got {type(net).__name__}")
    X = net.check_inputs(X)
    Y = check_targets(Y, X.shape[:2], net.n_out)
    valid = valid_mask(lengths, X.shape[0], X.shape[1])
    return net.scale_inputs(X), net.scale_targets(Y), valid


def _check_params(net: LayerRecurrentNet, params: Any) -> np.ndarray:
    p = np.asarray(net.params if params is None else params, dtype=np.float64)
    if p.shape != (net.n_params,) or not np.all(np.isfinite(p)):
        raise InputError(f"params must be {net.n_params} finite numbers, got shape {p.shape}")
    return p


def jacobian_through_time(net: LayerRecurrentNet, params: np.ndarray | None, X: np.ndarray,
                          Y: np.ndarray, *, lengths: np.ndarray | None = None,
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Errors and their full through-time Jacobian, in the scaled target space.

    Parameters
    ----------
    net : LayerRecurrentNet (its scaling is used; its weights unless ``params`` is given)
    params : ndarray of shape (n_params,) or None
    X : ndarray of shape (S, T, n_in), input units
    Y : ndarray of shape (S, T, n_out), target units
    lengths : ndarray of shape (S,), optional; padding steps give zero errors and rows

    Returns
    -------
    e : ndarray of shape (S*T*n_out,), ``t_scaled - y_scaled``, ordered (s, t, o) (C order)
    J : ndarray of shape (S*T*n_out, n_params), ``de/dw`` (rows in the order of ``e``)
    """
    p = _check_params(net, params)
    Xs, Ts, valid = _prepare(net, X, Y, lengths)
    out = _rtrl(net, p, Xs, Ts, valid, "J")
    return out["e"], out["J"]


def normal_equations(net: LayerRecurrentNet, params: np.ndarray | None, X: np.ndarray,
                     Y: np.ndarray, *, lengths: np.ndarray | None = None, chunk: int = 64,
                     ) -> tuple[np.ndarray, np.ndarray, float]:
    """``J'J`` (n_params, n_params), ``J'e`` (n_params,) and E_D, accumulated over time chunks.

    Same quantities as from :func:`jacobian_through_time`, without holding all of J (at most
    ``chunk * S * n_out`` rows at a time).
    """
    p = _check_params(net, params)
    Xs, Ts, valid = _prepare(net, X, Y, lengths)
    out = _rtrl(net, p, Xs, Ts, valid, "normal", chunk)
    return out["JtJ"], out["Jte"], out["E_D"]


def _sse(net: LayerRecurrentNet, params: np.ndarray, Xs: np.ndarray, Ts: np.ndarray,
         valid: np.ndarray) -> float:
    Ys, _ = net.forward_scaled(Xs, params)
    e = (Ts - Ys) * valid[:, :, None]
    return float(np.sum(e * e))


# ---------------------------------------------------------------------- trainbr building blocks
def initial_hyperparameters(n_params: int, n_err: int, E_D: float, E_W: float,
                            ) -> tuple[float, float, float]:
    """trainbr's initial (alpha, beta, gamma).

    gamma = n_params; beta = (n_err - gamma) / (2 E_D), reset to 1 if <= 0 (or E_D = 0);
    alpha = gamma / (2 E_W), or 1 if E_W = 0 (MATLAB's guard).
    """
    gamma = float(n_params)
    beta = (n_err - gamma) / (2.0 * E_D) if E_D > 0 else 1.0
    if not beta > 0 or not np.isfinite(beta):
        beta = 1.0
    alpha = gamma / (2.0 * E_W) if E_W > 0 else 1.0
    return alpha, beta, gamma


def update_hyperparameters(JtJ: np.ndarray | None, alpha: float, beta: float, n_err: int,
                           E_D: float, E_W: float, *, eigenvalues: np.ndarray | None = None,
                           ) -> tuple[float, float, float]:
    """trainbr's update after an accepted step: returns the new (alpha, beta, gamma).

    gamma = n_params - alpha trace((beta J'J + alpha I)^-1) (computed from the eigenvalues of
    J'J, which may be passed instead of ``JtJ``); alpha = gamma / (2 E_W) (1 if E_W = 0);
    beta = (n_err - gamma) / (2 E_D) (1 if E_D = 0).
    """
    lam = np.linalg.eigvalsh(JtJ) if eigenvalues is None else np.asarray(eigenvalues)
    lam = np.clip(lam, 0.0, None)
    gamma = float(lam.size - alpha * np.sum(1.0 / (beta * lam + alpha)))
    new_alpha = gamma / (2.0 * E_W) if E_W > 0 else 1.0
    new_beta = (n_err - gamma) / (2.0 * E_D) if E_D > 0 else 1.0
    return new_alpha, new_beta, gamma


def lm_step(JtJ: np.ndarray, Jte: np.ndarray, w: np.ndarray, alpha: float, beta: float,
            mu: float) -> np.ndarray:
    """dw = -(beta J'J + (mu + alpha) I)^-1 (beta J'e + alpha w)."""
    A = beta * JtJ + (mu + alpha) * np.eye(len(w))
    return -np.linalg.solve(A, beta * Jte + alpha * w)


def _training_setup(net, X, Y, lengths, configure: bool):
    """Shared by the trainers: check the net, fit its scaling if asked, scale and mask the data;
    returns (net, scaled inputs, scaled targets, valid-step mask, number of error terms)."""
    if not isinstance(net, LayerRecurrentNet):
        raise InputError(f"net must be a LayerRecurrentNet, got {type(net).__name__}")
    if configure:
        net = net.configure(X, Y, lengths=lengths)
    Xs, Ts, valid = _prepare(net, X, Y, lengths)
    return net, Xs, Ts, valid, int(valid.sum()) * net.n_out


def _solve_eig(V: np.ndarray, lam: np.ndarray, rhs: np.ndarray, beta: float, shift: float) -> np.ndarray:
    return -(V @ ((V.T @ rhs) / (beta * lam + shift)))


@dataclass(frozen=True)
class LinearBRResult:
    """Outcome of :func:`bayesian_linear_regression` (history arrays as in :class:`TrainResult`)."""

    w: np.ndarray
    F: np.ndarray
    E_D: np.ndarray
    E_W: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    mu: np.ndarray
    gradient: np.ndarray
    stop_reason: str
    epochs: int


def _trainbr_core(w0: np.ndarray, n_err: int, normal: Callable[[np.ndarray], tuple],
                  sse: Callable[[np.ndarray], float], *, epochs: int, mu: float, mu_dec: float,
                  mu_inc: float, mu_max: float, min_grad: float,
                  callback: Callable[..., Any] | None,
                  progress: ProgressLog | None = None) -> LinearBRResult:
    w = np.array(w0, dtype=np.float64, copy=True)
    JtJ, Jte, E_D = normal(w)
    E_W = float(w @ w)
    alpha, beta, gamma = initial_hyperparameters(len(w), n_err, E_D, E_W)
    F = beta * E_D + alpha * E_W
    hist: dict[str, list[float]] = {k: [] for k in ("F", "E_D", "E_W", "alpha", "beta", "gamma", "mu", "gradient")}

    def record(grad: float) -> None:
        for k, v in (("F", F), ("E_D", E_D), ("E_W", E_W), ("alpha", alpha), ("beta", beta),
                     ("gamma", gamma), ("mu", mu), ("gradient", grad)):
            hist[k].append(float(v))

    reason = "epochs"
    done = 0
    for epoch in range(1, epochs + 2):
        grad_vec = 2.0 * (beta * Jte + alpha * w)
        grad = float(np.linalg.norm(grad_vec))
        record(grad)
        if epoch == epochs + 1:
            break
        if grad < min_grad:
            reason = "min_grad"
            break
        if mu > mu_max:
            reason = "mu_max"
            break
        lam, V = np.linalg.eigh(JtJ)
        lam = np.clip(lam, 0.0, None)
        rhs = beta * Jte + alpha * w
        accepted = False
        while mu <= mu_max:
            dw = _solve_eig(V, lam, rhs, beta, mu + alpha)
            w2 = w + dw
            E_D2 = sse(w2)
            E_W2 = float(w2 @ w2)
            F2 = beta * E_D2 + alpha * E_W2
            if np.isfinite(F2) and F2 < F:
                w, E_D, E_W = w2, E_D2, E_W2
                mu = max(mu * mu_dec, 1e-20)
                accepted = True
                break
            mu = mu * mu_inc
        if not accepted:
            reason = "mu_max"
            done = epoch - 1
            break
        alpha, beta, gamma = update_hyperparameters(None, alpha, beta, n_err, E_D, E_W, eigenvalues=lam)
        F = beta * E_D + alpha * E_W
        done = epoch
        if progress is not None:
            progress.update(done, f"F {F:.4g}, mu {mu:.1e}")
        JtJ, Jte, E_D_new = normal(w)
        E_D = E_D_new
        if callback is not None and callback(epoch, w.copy(), F):
            reason = "callback"
            grad = float(np.linalg.norm(2.0 * (beta * Jte + alpha * w)))
            record(grad)
            break
    if progress is not None:
        progress.done = done
        progress.finish(f"stopped by {reason}")
    arrays = {k: np.asarray(v) for k, v in hist.items()}
    for v in arrays.values():
        v.setflags(write=False)
    w.setflags(write=False)
    return LinearBRResult(w=w, stop_reason=reason, epochs=done, **arrays)


def _check_options(epochs: Any, mu: float, mu_dec: float, mu_inc: float, mu_max: float,
                   min_grad: float) -> None:
    if isinstance(epochs, bool) or not isinstance(epochs, (int, np.integer)) or epochs < 0:
        raise InputError(f"epochs must be a non-negative integer, got {epochs!r}")
    for name, v in (("mu", mu), ("mu_max", mu_max)):
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a positive number, got {v!r}")
    if not 0 < mu_dec < 1:
        raise InputError(f"mu_dec must lie in (0, 1), got {mu_dec!r}")
    if not mu_inc > 1:
        raise InputError(f"mu_inc must be > 1, got {mu_inc!r}")
    if not min_grad >= 0:
        raise InputError(f"min_grad must be >= 0, got {min_grad!r}")


# ---------------------------------------------------------------------- results and trainers
@dataclass(frozen=True)
class TrainResult:
    """Outcome of :func:`trainbr`.

    History arrays have one entry per epoch, entry 0 being the initial state (before any step) and
    entry i the state after accepted step i (so length ``epochs + 1``); ``mu`` is the value that
    the next step starts from; ``gradient`` is |dF/dw| = |2 (beta J'e + alpha w)|. All quantities
    are in the scaled target space.

    Attributes
    ----------
    net : LayerRecurrentNet, the last iterate (with the scaling used in training)
    params : ndarray of shape (n_params,)
    F, E_D, E_W, alpha, beta, gamma, mu, gradient : ndarray of shape (epochs + 1,)
    stop_reason : "epochs", "min_grad", "mu_max" or "callback"
    epochs : int, accepted steps taken
    n_err : int, number of error terms (valid steps x outputs)
    """

    net: LayerRecurrentNet
    params: np.ndarray
    F: np.ndarray
    E_D: np.ndarray
    E_W: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    mu: np.ndarray
    gradient: np.ndarray
    stop_reason: str
    epochs: int
    n_err: int

    @property
    def mse(self) -> float:
        """Final mean squared error in the scaled target space (E_D / n_err)."""
        return float(self.E_D[-1] / self.n_err)


def trainbr(net: LayerRecurrentNet, X: np.ndarray, Y: np.ndarray, *, epochs: int = 1000,
            mu: float = 0.005, mu_dec: float = 0.1, mu_inc: float = 10.0, mu_max: float = 1e10,
            min_grad: float = 1e-7, lengths: np.ndarray | None = None, configure: bool = True,
            chunk: int = 64, callback: Callable[[int, np.ndarray, float], Any] | None = None,
            ) -> TrainResult:
    """Train ``net`` by Bayesian-regularised Levenberg-Marquardt (module docstring).

    Deterministic given the net's initial weights (no randomness inside).

    Parameters
    ----------
    net : LayerRecurrentNet, initial weights
    X : ndarray of shape (S, T, n_in), input units
    Y : ndarray of shape (S, T, n_out), target units (apply :func:`phase_lead` beforehand)
    lengths : ndarray of shape (S,), optional; padded steps are excluded from E_D and n_err
    configure : bool
        Fit the ``mapminmax`` scaling on (X, Y) first (as MATLAB's ``train`` does); else keep the
        net's scaling.
    chunk : int
        Time steps per block when accumulating J'J (memory ~ chunk * S * n_out * n_params).
    callback : callable(epoch, params, F) -> bool, optional; True stops training

    Returns
    -------
    TrainResult
    """
    _check_options(epochs, mu, mu_dec, mu_inc, mu_max, min_grad)
    net, Xs, Ts, valid, n_err = _training_setup(net, X, Y, lengths, configure)

    def normal(w: np.ndarray) -> tuple:
        out = _rtrl(net, w, Xs, Ts, valid, "normal", chunk)
        return out["JtJ"], out["Jte"], out["E_D"]

    core = _trainbr_core(net.params, n_err, normal, lambda w: _sse(net, w, Xs, Ts, valid),
                         epochs=int(epochs), mu=mu, mu_dec=mu_dec, mu_inc=mu_inc, mu_max=mu_max,
                         min_grad=min_grad, callback=callback,
                         progress=ProgressLog(logger, f"trainbr ({len(net.params)} parameters, {Xs.shape[0]} "
                                              "sequences)", max(int(epochs), 1), unit="epochs"))
    return TrainResult(net=net.with_params(core.w), params=core.w, F=core.F, E_D=core.E_D,
                       E_W=core.E_W, alpha=core.alpha, beta=core.beta, gamma=core.gamma,
                       mu=core.mu, gradient=core.gradient, stop_reason=core.stop_reason,
                       epochs=core.epochs, n_err=n_err)


def bayesian_linear_regression(A: np.ndarray, y: np.ndarray, *, w0: np.ndarray | None = None,
                               epochs: int = 1000, mu: float = 0.005, mu_dec: float = 0.1,
                               mu_inc: float = 10.0, mu_max: float = 1e10, min_grad: float = 1e-7,
                               ) -> LinearBRResult:
    """The trainbr loop (same code as :func:`trainbr`) on the linear model ``y ~ A w``.

    Here e = y - A w and J = -A is constant, so the fixed point of the alpha/beta/gamma iteration
    is MacKay's evidence-optimal ridge solution.

    Parameters
    ----------
    A : ndarray of shape (n, p), design matrix
    y : ndarray of shape (n,)
    w0 : ndarray of shape (p,), initial weights (default zeros)
    """
    A = np.asarray(A, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if A.ndim != 2 or y.shape != (A.shape[0],):
        raise InputError(f"A must be (n, p) and y (n,), got {A.shape} and {y.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(y))):
        raise InputError("A and y must be finite")
    w0 = np.zeros(A.shape[1]) if w0 is None else np.asarray(w0, dtype=np.float64)
    if w0.shape != (A.shape[1],):
        raise InputError(f"w0 must have shape ({A.shape[1]},), got {w0.shape}")
    _check_options(epochs, mu, mu_dec, mu_inc, mu_max, min_grad)
    JtJ = A.T @ A

    def sse(w: np.ndarray) -> float:
        e = y - A @ w
        return float(e @ e)

    def normal(w: np.ndarray) -> tuple:
        e = y - A @ w
        return JtJ, -(A.T @ e), float(e @ e)

    core = _trainbr_core(w0, A.shape[0], normal, sse, epochs=int(epochs), mu=mu, mu_dec=mu_dec,
                         mu_inc=mu_inc, mu_max=mu_max, min_grad=min_grad, callback=None)
    return core
