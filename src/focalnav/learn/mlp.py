"""A small feed-forward network (one tanh hidden layer, linear output) and its trainers.

The network, in the *scaled* space (inputs and targets mapped to [-1, 1] per column by
``mapminmax`` fitted on the training data, as MATLAB's ``feedforwardnet`` does)::

    a = tanh(W1 x + b1)          hidden layer, n_hidden tansig neurons
    y = W2 a + b2                output layer, purelin

The stereo paper's mapping net is 2-4-2 (pixel (u, v) of the left image -> (u, v) of the
right image). Flat parameter vector (length ``n_hidden * (n_in + 1) + n_out * (n_hidden + 1)``;
22 for 2-4-2), matrices row-major::

    W1 (n_hidden, n_in), b1 (n_hidden,), W2 (n_out, n_hidden), b2 (n_out,)

Trainers (full batch, loss = mean squared error in the scaled target space, ``E / (S n_out)``):

- ``"bp"``: back-propagation, gradient descent with momentum and an adaptive learning rate
  (MATLAB ``traingdx``: lr *= 1.05 after a step that lowers the loss, else the step is undone,
  lr *= 0.7 and the momentum is reset; momentum 0.9).
- ``"rprop"``: resilient propagation (Riedmiller & Braun 1993, MATLAB ``trainrp`` defaults:
  delta0 0.07, increase 1.2, decrease 0.5, delta_max 50, no weight backtracking: Rprop-).
- ``"lm"``: Levenberg-Marquardt with the Jacobian from back-propagation (MATLAB ``trainlm``,
  the default trainer of ``feedforwardnet``: mu 0.001, times 0.1 after a step that lowers the
  loss, times 10 and retry otherwise, up to mu_max 1e10). Much faster to reach sub-pixel fits
  on a 22-weight net than gradient descent.

Both stop at ``epochs``, or when the loss falls below ``goal``, or when the gradient norm falls
below ``min_grad``. Same initial weights (Nguyen-Widrow from ``rng``), same result, bit for bit.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import InputError
from focalnav.core.rng import RngLike, as_generator
from focalnav.learn.recurrent import _gain_offset, mapminmax_fit

__all__ = ["METHODS", "MLP", "MLPTrainResult", "n_mlp_params", "train_mlp"]

FORMAT = "focalnav.MLP"
FORMAT_VERSION = 1
#: Training methods of :func:`train_mlp`.
METHODS = ("bp", "rprop", "lm")


def n_mlp_params(n_in: int, n_hidden: int, n_out: int) -> int:
    """Weights and biases of an ``n_in``-``n_hidden``-``n_out`` net (22 for 2-4-2)."""
    return n_hidden * (n_in + 1) + n_out * (n_hidden + 1)


def check_format(d: Any, fmt: str, version: int, source: str) -> None:
    """InputError naming ``source`` unless ``d`` is a dict with ``format`` ``fmt`` and
    ``format_version`` ``version`` (the JSON files of focalnav.learn.mlp and systems.stereo)."""
    if not isinstance(d, dict) or d.get("format") != fmt:
        raise InputError(f"{source}: not a {fmt} file")
    if d.get("format_version") != version:
        raise InputError(f"{source}: unsupported format_version {d.get('format_version')!r}")


def _positive_int(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise InputError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


def _frozen(a: Any) -> np.ndarray:
    out = np.array(a, dtype=np.float64, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class MLP:
    """A one-hidden-layer tanh/linear network with ``mapminmax`` input/output scaling.

    Attributes
    ----------
    n_in, n_hidden, n_out : int
    params : ndarray of shape (n_params,), float64, flat weights (module docstring)
    in_min, in_max : ndarray of shape (n_in,), float64, input range mapped to [-1, 1]
    out_min, out_max : ndarray of shape (n_out,), float64, target range mapped to [-1, 1]
    """

    n_in: int
    n_hidden: int
    n_out: int
    params: np.ndarray
    in_min: np.ndarray
    in_max: np.ndarray
    out_min: np.ndarray
    out_max: np.ndarray

    def __post_init__(self) -> None:
        for name in ("n_in", "n_hidden", "n_out"):
            object.__setattr__(self, name, _positive_int(name, getattr(self, name)))
        p = check_real_array(self.params, "MLP.params", ndim=1)
        if p.shape[0] != n_mlp_params(self.n_in, self.n_hidden, self.n_out):
            raise InputError(f"MLP.params: expected {n_mlp_params(self.n_in, self.n_hidden, self.n_out)}"
                             f" values for a {self.n_in}-{self.n_hidden}-{self.n_out} net, got {p.shape[0]}")
        object.__setattr__(self, "params", _frozen(p))
        for name, n in (("in_min", self.n_in), ("in_max", self.n_in), ("out_min", self.n_out),
                        ("out_max", self.n_out)):
            object.__setattr__(self, name, _frozen(check_real_array(getattr(self, name), f"MLP.{name}",
                                                                      shape=(n,))))

    # ---------------------------------------------------------------- construction
    @classmethod
    def create(cls, n_in: int, n_hidden: int, n_out: int, *, rng: RngLike = None) -> MLP:
        """Nguyen-Widrow initial weights (``initnw``: each hidden row a random direction of
        magnitude ``0.7 n_hidden^(1/n_in)``, biases spread over that range; output weights
        uniform in [-1, 1] / sqrt(n_hidden)), identity scaling (ranges [-1, 1])."""
        n_in, n_hidden, n_out = (_positive_int(k, v) for k, v in
                                 (("n_in", n_in), ("n_hidden", n_hidden), ("n_out", n_out)))
        gen = as_generator(rng)
        mag = 0.7 * n_hidden ** (1.0 / n_in)
        w1 = gen.uniform(-1.0, 1.0, (n_hidden, n_in))
        norms = np.linalg.norm(w1, axis=1, keepdims=True)
        w1 = mag * w1 / np.where(norms > 0, norms, 1.0)
        b1 = (mag * np.linspace(-1.0, 1.0, n_hidden) * np.where(w1[:, 0] >= 0, 1.0, -1.0)
              if n_hidden > 1 else np.zeros(1))
        w2 = gen.uniform(-1.0, 1.0, (n_out, n_hidden)) / np.sqrt(n_hidden)
        b2 = gen.uniform(-1.0, 1.0, n_out) / np.sqrt(n_hidden)
        params = np.concatenate([w1.ravel(), b1, w2.ravel(), b2])
        return cls(n_in, n_hidden, n_out, params, -np.ones(n_in), np.ones(n_in), -np.ones(n_out),
                   np.ones(n_out))

    @property
    def n_params(self) -> int:
        return n_mlp_params(self.n_in, self.n_hidden, self.n_out)

    def with_params(self, params: np.ndarray) -> MLP:
        return MLP(self.n_in, self.n_hidden, self.n_out, params, self.in_min, self.in_max,
                   self.out_min, self.out_max)

    def configure(self, X: np.ndarray, Y: np.ndarray) -> MLP:
        """A copy whose scaling is fitted on inputs ``X`` (S, n_in) and targets ``Y`` (S, n_out)."""
        X, Y = self._check_xy(X, Y)
        imin, imax = mapminmax_fit(X)
        omin, omax = mapminmax_fit(Y)
        return MLP(self.n_in, self.n_hidden, self.n_out, self.params, imin, imax, omin, omax)

    def unpack(self, params: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """(W1, b1, W2, b2) views of ``params`` (default: the net's)."""
        p = self.params if params is None else params
        n, k, o = self.n_hidden, self.n_in, self.n_out
        i = 0
        w1 = p[i:i + n * k].reshape(n, k)
        i += n * k
        b1 = p[i:i + n]
        i += n
        w2 = p[i:i + o * n].reshape(o, n)
        i += o * n
        return w1, b1, w2, p[i:i + o]

    # ---------------------------------------------------------------- evaluation
    def _scales(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        gi, oi = _gain_offset(self.in_min, self.in_max)
        go, oo = _gain_offset(self.out_min, self.out_max)
        return gi, oi, go, oo

    def scale_inputs(self, X: np.ndarray) -> np.ndarray:
        gi, oi, _, _ = self._scales()
        return gi * (np.asarray(X, float) - oi) - 1.0

    def scale_targets(self, Y: np.ndarray) -> np.ndarray:
        _, _, go, oo = self._scales()
        return go * (np.asarray(Y, float) - oo) - 1.0

    def unscale_targets(self, Ys: np.ndarray) -> np.ndarray:
        _, _, go, oo = self._scales()
        return (np.asarray(Ys, float) + 1.0) / go + oo

    def forward_scaled(self, Xs: np.ndarray, params: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(outputs (S, n_out), hidden activations (S, n_hidden)) in the scaled space."""
        w1, b1, w2, b2 = self.unpack(params)
        # contiguous transposes: NumPy's matmul is ~20x slower on a strided (4, 2) operand
        a = np.tanh(Xs @ np.ascontiguousarray(w1.T) + b1)
        return a @ np.ascontiguousarray(w2.T) + b2, a

    def forward(self, X: np.ndarray) -> np.ndarray:
        """Outputs in target units for inputs ``X`` of shape (S, n_in) (or (n_in,)) in input units."""
        arr = check_real_array(X, "MLP inputs")
        single = arr.ndim == 1
        arr = np.atleast_2d(arr).astype(np.float64)
        if arr.ndim != 2 or arr.shape[1] != self.n_in:
            raise InputError(f"MLP inputs: expected shape (S, {self.n_in}), got {np.shape(X)}")
        y = self.unscale_targets(self.forward_scaled(self.scale_inputs(arr))[0])
        return y[0] if single else y

    __call__ = forward

    def jacobian(self, X: np.ndarray) -> np.ndarray:
        """d output / d input in units, shape (S, n_out, n_in), for inputs (S, n_in)."""
        X = np.atleast_2d(np.asarray(X, np.float64))
        gi, _, go, _ = self._scales()
        w1, _, w2, _ = self.unpack()
        _, a = self.forward_scaled(self.scale_inputs(X))
        g = 1.0 - a * a  # (S, n)
        # dy_s/dx_s = W2 diag(g) W1; units: dy = dy_s / go, dx_s = gi dx
        js = np.stack([(g * w2[o]) @ w1 for o in range(self.n_out)], axis=1)
        return js * gi[None, None, :] / go[None, :, None]

    # ---------------------------------------------------------------- I/O
    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "format_version": FORMAT_VERSION, "n_in": self.n_in,
                "n_hidden": self.n_hidden, "n_out": self.n_out, "params": self.params.tolist(),
                "in_min": self.in_min.tolist(), "in_max": self.in_max.tolist(),
                "out_min": self.out_min.tolist(), "out_max": self.out_max.tolist()}

    @classmethod
    def from_dict(cls, d: Any, *, source: str = "network data") -> MLP:
        """Inverse of :meth:`to_dict`; a foreign or malformed mapping raises InputError naming ``source``."""
        check_format(d, FORMAT, FORMAT_VERSION, source)
        try:
            return cls(d["n_in"], d["n_hidden"], d["n_out"], d["params"], d["in_min"], d["in_max"],
                       d["out_min"], d["out_max"])
        except KeyError as exc:
            raise InputError(f"{source}: missing field {exc.args[0]!r}") from None
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from None

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    # ---------------------------------------------------------------- helpers
    def _check_xy(self, X: Any, Y: Any) -> tuple[np.ndarray, np.ndarray]:
        X = check_real_array(X, "training inputs", ndim=2).astype(np.float64)
        Y = check_real_array(Y, "training targets", ndim=2).astype(np.float64)
        if X.shape[1] != self.n_in or Y.shape[1] != self.n_out:
            raise InputError(f"training data: expected inputs (S, {self.n_in}) and targets"
                             f" (S, {self.n_out}), got {X.shape} and {Y.shape}")
        if X.shape[0] != Y.shape[0] or X.shape[0] == 0:
            raise InputError(f"training data: need as many input as target rows (and at least one),"
                             f" got {X.shape[0]} and {Y.shape[0]}")
        return X, Y


@dataclass(frozen=True, eq=False)
class MLPTrainResult:
    """Outcome of :func:`train_mlp`.

    Attributes
    ----------
    net : MLP, the trained network (last accepted weights)
    method : "bp", "rprop" or "lm"
    mse : ndarray of shape (epochs + 1,), scaled-space MSE before each epoch and at the end
    epochs : int, epochs run
    stop_reason : "epochs", "goal", "min_grad" or "mu_max" (lm: no step lowers the loss)
    seconds : float, wall time of the training loop (s)
    """

    net: MLP
    method: str
    mse: np.ndarray
    epochs: int
    stop_reason: str
    seconds: float

    @property
    def final_mse(self) -> float:
        return float(self.mse[-1])


def _loss_grad(net: MLP, w: np.ndarray, Xs: np.ndarray, Ts: np.ndarray) -> tuple[float, np.ndarray]:
    """Scaled-space MSE and its gradient by back-propagation."""
    y, a = net.forward_scaled(Xs, w)
    e = y - Ts  # (S, o)
    m = e.size
    _, _, w2, _ = net.unpack(w)
    dy = 2.0 * e / m
    g_w2 = dy.T @ a
    g_b2 = dy.sum(axis=0)
    da = (dy @ w2) * (1.0 - a * a)
    g_w1 = da.T @ Xs
    g_b1 = da.sum(axis=0)
    return float((e * e).sum() / m), np.concatenate([g_w1.ravel(), g_b1, g_w2.ravel(), g_b2])


def _jacobian(net: MLP, w: np.ndarray, Xs: np.ndarray, Ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Errors e (S * n_out,) ordered (sample, output) and J = de/dw (S * n_out, n_params)."""
    y, a = net.forward_scaled(Xs, w)
    _, _, w2, _ = net.unpack(w)
    S, n, k, o = Xs.shape[0], net.n_hidden, net.n_in, net.n_out
    g = 1.0 - a * a
    J = np.zeros((S, o, net.n_params))
    d = w2[None, :, :] * g[:, None, :]  # (S, o, n): dy_j / dz_n
    J[:, :, :n * k] = (d[:, :, :, None] * Xs[:, None, None, :]).reshape(S, o, n * k)
    J[:, :, n * k:n * k + n] = d
    base = n * k + n
    for j in range(o):
        J[:, j, base + j * n:base + (j + 1) * n] = a
        J[:, j, base + o * n + j] = 1.0
    return (y - Ts).ravel(), J.reshape(S * o, -1)


def _stop_reason(loss: float, grad: np.ndarray, goal: float, min_grad: float) -> str | None:
    """"goal" or "min_grad" when training should stop before the next epoch, else None."""
    if loss <= goal:
        return "goal"
    if np.linalg.norm(grad) < min_grad:
        return "min_grad"
    return None


def train_mlp(net: MLP, X: np.ndarray, Y: np.ndarray, *, method: str = "bp", epochs: int = 5000,
              goal: float = 0.0, min_grad: float = 1e-10, lr: float = 0.01, momentum: float = 0.9,
              lr_inc: float = 1.05, lr_dec: float = 0.7, max_perf_inc: float = 1.04,
              delta0: float = 0.07, delta_inc: float = 1.2, delta_dec: float = 0.5,
              delta_max: float = 50.0, configure: bool = True) -> MLPTrainResult:
    """Train ``net`` on inputs ``X`` (S, n_in) and targets ``Y`` (S, n_out), in their units.

    Parameters
    ----------
    method : "bp" (``traingdx``), "rprop" (``trainrp``) or "lm" (``trainlm``); module docstring
    epochs : int >= 0
    goal : stop when the scaled-space MSE is <= goal
    min_grad : stop when the gradient norm falls below it
    lr, momentum, lr_inc, lr_dec, max_perf_inc : ``traingdx`` settings (MATLAB defaults)
    delta0, delta_inc, delta_dec, delta_max : ``trainrp`` settings (MATLAB defaults)
    configure : fit the ``mapminmax`` scaling on (X, Y) first (else keep the net's)
    """
    if method not in METHODS:
        raise InputError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if isinstance(epochs, bool) or not isinstance(epochs, (int, np.integer)) or epochs < 0:
        raise InputError(f"epochs must be a non-negative integer, got {epochs!r}")
    for name, v in (("lr", lr), ("delta0", delta0), ("delta_max", delta_max)):
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a positive number, got {v!r}")
    if not (0 <= momentum < 1 and 0 < lr_dec < 1 < lr_inc and 0 < delta_dec < 1 < delta_inc):
        raise InputError("need 0 <= momentum < 1, 0 < lr_dec < 1 < lr_inc and 0 < delta_dec < 1 < delta_inc")
    X, Y = net._check_xy(X, Y)
    if configure:
        net = net.configure(X, Y)
    Xs, Ts = net.scale_inputs(X), net.scale_targets(Y)
    w = np.array(net.params, dtype=np.float64, copy=True)
    start = time.perf_counter()
    loss, g = _loss_grad(net, w, Xs, Ts)
    history = [loss]
    reason = "epochs"
    done = 0
    if method == "bp":
        step = np.zeros_like(w)
        rate = float(lr)
        for epoch in range(1, int(epochs) + 1):
            stop = _stop_reason(loss, g, goal, min_grad)
            if stop:
                reason = stop
                break
            step = momentum * step - (1.0 - momentum) * rate * g if epoch > 1 else -rate * g
            w_new = w + step
            loss_new, g_new = _loss_grad(net, w_new, Xs, Ts)
            if loss_new > loss * max_perf_inc:
                rate *= lr_dec  # reject: keep w, reset momentum
                step = np.zeros_like(w)
            else:
                if loss_new < loss:
                    rate *= lr_inc
                w, loss, g = w_new, loss_new, g_new
            history.append(loss)
            done = epoch
    elif method == "lm":
        mu = 1e-3
        for epoch in range(1, int(epochs) + 1):
            stop = _stop_reason(loss, g, goal, min_grad)
            if stop:
                reason = stop
                break
            e, J = _jacobian(net, w, Xs, Ts)
            JtJ, Jte = J.T @ J, J.T @ e
            eye = np.eye(len(w))
            while True:
                w_new = w - np.linalg.solve(JtJ + mu * eye, Jte)
                loss_new, g_new = _loss_grad(net, w_new, Xs, Ts)
                if loss_new < loss:
                    mu = max(mu * 0.1, 1e-20)
                    w, loss, g = w_new, loss_new, g_new
                    break
                mu *= 10.0
                if mu > 1e10:
                    break
            history.append(loss)
            done = epoch
            if mu > 1e10:
                reason = "mu_max"
                break
    else:
        delta = np.full_like(w, float(delta0))
        g_prev = np.zeros_like(w)
        for epoch in range(1, int(epochs) + 1):
            stop = _stop_reason(loss, g, goal, min_grad)
            if stop:
                reason = stop
                break
            s = g * g_prev
            delta = np.where(s > 0, np.minimum(delta * delta_inc, delta_max),
                             np.where(s < 0, delta * delta_dec, delta))
            g_eff = np.where(s < 0, 0.0, g)
            w = w - np.sign(g_eff) * delta
            g_prev = g_eff
            loss, g = _loss_grad(net, w, Xs, Ts)
            history.append(loss)
            done = epoch
    seconds = time.perf_counter() - start
    mse = np.asarray(history)
    mse.setflags(write=False)
    return MLPTrainResult(net.with_params(w), method, mse, done, reason, seconds)
