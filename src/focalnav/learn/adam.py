"""A plain gradient trainer for comparison with trainbr: full-batch Adam on MSE + weight decay.

Loss, in the scaled target space (as trainbr)::

    L(w) = E_D / n_err + weight_decay * w'w,    E_D = sum e^2, e = t_scaled - y_scaled

Its gradient ``2 J'e / n_err + 2 weight_decay w`` uses J'e from the same forward-in-time
(RTRL) sensitivities as trainbr (without forming J'J). One epoch is one Adam step on all
sequences (full batch; Adam's usual beta1 = 0.9, beta2 = 0.999, eps = 1e-8). ``rng`` is used only
to perturb nothing unless ``init_noise`` > 0 (the starting weights are the net's own), so results
are reproducible bit for bit.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.progress import ProgressLog
from focalnav.core.rng import RngLike, as_generator
from focalnav.learn.recurrent import LayerRecurrentNet
from focalnav.learn.trainbr import _rtrl, _sse, _training_setup

__all__ = ["AdamResult", "train_adam"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class AdamResult:
    """Outcome of :func:`train_adam`.

    Attributes
    ----------
    net : LayerRecurrentNet, the last iterate
    params : ndarray of shape (n_params,)
    loss : ndarray of shape (epochs + 1,), L(w) before each step and after the last
    mse : ndarray of shape (epochs + 1,), E_D / n_err (scaled target space)
    stop_reason : "epochs" or "callback"
    epochs : int, steps taken
    n_err : int
    """

    net: LayerRecurrentNet
    params: np.ndarray
    loss: np.ndarray
    mse: np.ndarray
    stop_reason: str
    epochs: int
    n_err: int

    @property
    def final_mse(self) -> float:
        return float(self.mse[-1])


def train_adam(net: LayerRecurrentNet, X: np.ndarray, Y: np.ndarray, *, epochs: int = 500,
               lr: float = 0.01, weight_decay: float = 1e-4, rng: RngLike = None,
               init_noise: float = 0.0, beta1: float = 0.9, beta2: float = 0.999,
               eps: float = 1e-8, lengths: np.ndarray | None = None, configure: bool = True,
               callback: Callable[[int, np.ndarray, float], Any] | None = None) -> AdamResult:
    """Train ``net`` by full-batch Adam on ``L(w)`` (module docstring).

    Parameters
    ----------
    net : LayerRecurrentNet, initial weights
    X : ndarray of shape (S, T, n_in), input units
    Y : ndarray of shape (S, T, n_out), target units
    epochs : int >= 0; lr > 0; weight_decay >= 0
    rng : Generator, int or None; draws the optional ``init_noise`` (std) added to the weights
    lengths, configure : as in :func:`focalnav.learn.trainbr.trainbr`
    callback : callable(epoch, params, loss) -> bool, optional; True stops training
    """
    if isinstance(epochs, bool) or not isinstance(epochs, (int, np.integer)) or epochs < 0:
        raise InputError(f"epochs must be a non-negative integer, got {epochs!r}")
    if not (np.isfinite(lr) and lr > 0):
        raise InputError(f"lr must be a positive number, got {lr!r}")
    if not (np.isfinite(weight_decay) and weight_decay >= 0):
        raise InputError(f"weight_decay must be >= 0, got {weight_decay!r}")
    if not (0 <= beta1 < 1 and 0 <= beta2 < 1 and eps > 0 and init_noise >= 0):
        raise InputError("need 0 <= beta1, beta2 < 1, eps > 0 and init_noise >= 0")
    net, Xs, Ts, valid, n_err = _training_setup(net, X, Y, lengths, configure)
    gen = as_generator(rng)
    w = np.array(net.params, dtype=np.float64, copy=True)
    if init_noise > 0:
        w = w + init_noise * gen.standard_normal(w.shape)
    m = np.zeros_like(w)
    v = np.zeros_like(w)
    losses: list[float] = []
    mses: list[float] = []
    reason = "epochs"
    done = 0
    progress = ProgressLog(logger, f"adam ({len(w)} parameters, {Xs.shape[0]} sequences)",
                           max(int(epochs), 1), unit="epochs")
    for epoch in range(1, int(epochs) + 1):
        out = _rtrl(net, w, Xs, Ts, valid, "grad")
        E_D = out["E_D"]
        losses.append(E_D / n_err + weight_decay * float(w @ w))
        mses.append(E_D / n_err)
        g = 2.0 * out["Jte"] / n_err + 2.0 * weight_decay * w
        m = beta1 * m + (1 - beta1) * g
        v = beta2 * v + (1 - beta2) * g * g
        mhat = m / (1 - beta1 ** epoch)
        vhat = v / (1 - beta2 ** epoch)
        w = w - lr * mhat / (np.sqrt(vhat) + eps)
        done = epoch
        progress.update(done, f"loss {losses[-1]:.4g}")
        if callback is not None and callback(epoch, w.copy(), losses[-1]):
            reason = "callback"
            break
    progress.finish(f"stopped by {reason}")
    E_D = _sse(net, w, Xs, Ts, valid)
    losses.append(E_D / n_err + weight_decay * float(w @ w))
    mses.append(E_D / n_err)
    loss_a, mse_a = np.asarray(losses), np.asarray(mses)
    for a in (loss_a, mse_a, w):
        a.setflags(write=False)
    return AdamResult(net=net.with_params(w), params=w, loss=loss_a, mse=mse_a,
                      stop_reason=reason, epochs=done, n_err=n_err)
