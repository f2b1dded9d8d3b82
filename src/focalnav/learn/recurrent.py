"""Layer-recurrent network with MATLAB ``layrecnet`` semantics (one hidden tanh layer, one delay).

The network, in the *scaled* space (inputs and targets mapped to [-1, 1] by ``mapminmax``)::

    a1(t) = tanh(IW p(t) + LW a1(t-1) + b1),   a1(0) = 0
    y(t)  = LW2 a1(t) + b2                      (linear output, no output recurrence)

Scaling (MATLAB ``mapminmax`` with ymin = -1, ymax = 1, fitted per row on the training data)::

    x_scaled = (ymax - ymin) * (x - xmin) / (xmax - xmin) + ymin

A row that is constant on the training data (xmax == xmin) gets gain 1 and offset ymin, so it is
passed through unchanged (``x_scaled = x``), as MATLAB does. :meth:`LayerRecurrentNet.forward` and
:meth:`LayerRecurrentNet.step` take inputs in input units and return outputs in target units
(the output scaling is reversed).

Flat parameter vector (length ``n_params = N*n_in + N*N + N + n_out*N + n_out``; 649 for
40 inputs, N = 12, 1 output), in this order, matrices row-major (C order)::

    IW  (N, n_in)    input weights of the hidden layer
    LW  (N, N)       recurrent weights, LW[i, j] multiplies a1_j(t-1)
    b1  (N,)         hidden biases
    LW2 (n_out, N)   output weights
    b2  (n_out,)     output biases

(This is our own documented layout, not MATLAB's ``getwb`` order.)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.imageio import write_npz
from focalnav.core.rng import RngLike, as_generator

FORMAT = "focalnav.LayerRecurrentNet"
FORMAT_VERSION = 1


def n_params_for(n_in: int, n_hidden: int, n_out: int) -> int:
    """Number of weights and biases of a layer-recurrent net (649 for 40, 12, 1)."""
    return n_hidden * n_in + n_hidden * n_hidden + n_hidden + n_out * n_hidden + n_out


def _check_sizes(n_in: Any, n_hidden: Any, n_out: Any) -> tuple[int, int, int]:
    out = []
    for name, v in (("n_in", n_in), ("n_hidden", n_hidden), ("n_out", n_out)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise InputError(f"{name} must be a positive integer, got {v!r}")
        out.append(int(v))
    return out[0], out[1], out[2]


def mapminmax_fit(data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-row (last axis) minimum and maximum of ``data`` over all other axes.

    Parameters
    ----------
    data : ndarray of shape (..., n), finite

    Returns
    -------
    xmin, xmax : ndarray of shape (n,), float64
    """
    flat = np.asarray(data, dtype=np.float64).reshape(-1, np.shape(data)[-1])
    if flat.shape[0] == 0:
        raise InputError("cannot fit the scaling on an empty data set")
    return flat.min(axis=0), flat.max(axis=0)


def _gain_offset(xmin: np.ndarray, xmax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``mapminmax`` gain and offset: x_scaled = gain * (x - offset) - 1; constant rows pass."""
    rng = xmax - xmin
    const = ~(rng > 0) | ~np.isfinite(rng)
    gain = np.where(const, 1.0, 2.0 / np.where(const, 1.0, rng))
    offset = np.where(const, -1.0, xmin)
    return gain, offset


def nguyen_widrow(n_in: int, n_hidden: int, n_out: int, *, rng: RngLike = None) -> np.ndarray:
    """Nguyen-Widrow initial parameters (flat layout of the module docstring).

    Variant (documented, since MATLAB's exact ``initnw`` behaviour for ``layrecnet`` is not
    verified): the hidden layer's inputs are the scaled inputs and the delayed hidden state, all
    taken to range over [-1, 1]; each hidden neuron's concatenated weight row [IW_i, LW_i] gets a
    random direction (uniform in [-1, 1], normalised) and magnitude ``0.7 * N**(1/(n_in + N))``;
    the biases are ``magnitude * linspace(-1, 1, N) * sign(first weight)`` as in ``initnw``.
    The linear output layer gets uniform values in [-1, 1] (``rands``, as MATLAB uses for layers
    whose transfer function has an unbounded active range) scaled by ``1/sqrt(N)`` so that the
    initial output stays in the target range.

    Returns
    -------
    params : ndarray of shape (n_params,), float64
    """
    n_in, n, n_out = _check_sizes(n_in, n_hidden, n_out)
    gen = as_generator(rng)
    fan = n_in + n
    mag = 0.7 * n ** (1.0 / fan)
    w = gen.uniform(-1.0, 1.0, size=(n, fan))
    norms = np.linalg.norm(w, axis=1, keepdims=True)
    w = mag * w / np.where(norms > 0, norms, 1.0)
    b1 = mag * np.linspace(-1.0, 1.0, n) * np.where(w[:, 0] >= 0, 1.0, -1.0) if n > 1 else np.zeros(1)
    lw2 = gen.uniform(-1.0, 1.0, size=(n_out, n)) / np.sqrt(n)
    b2 = gen.uniform(-1.0, 1.0, size=n_out) / np.sqrt(n)
    return np.concatenate([w[:, :n_in].ravel(), w[:, n_in:].ravel(), b1, lw2.ravel(), b2])


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class StepOperations:
    """Arithmetic of one :meth:`LayerRecurrentNet.step` (what an MCU has to execute).

    Attributes
    ----------
    macs : int, multiply-accumulates (input scaling, input and recurrent weights, output layer,
        output unscaling)
    adds : int, bias additions
    tanh : int, hyperbolic tangents (one per hidden unit)
    """

    macs: int
    adds: int
    tanh: int


def step_operations(n_in: int, n_hidden: int, n_out: int = 1) -> StepOperations:
    """Operation counts of one step of a ``n_in``-``n_hidden``-``n_out`` layer-recurrent net."""
    n_in, n_hidden, n_out = _check_sizes(n_in, n_hidden, n_out)
    macs = (n_in                    # input mapminmax: one multiply-add per input
            + n_hidden * n_in       # input weights
            + n_hidden * n_hidden   # one-step recurrence
            + n_out * n_hidden      # output layer
            + n_out)                # output unscaling
    return StepOperations(macs=macs, adds=n_hidden + n_out, tanh=n_hidden)


class LayerRecurrentNet:
    """A ``layrecnet``-style network: weights (flat vector) plus input/target scaling.

    The weights and scaling are read-only; :meth:`with_params` and :meth:`configure` return new
    networks. The only mutable state is the hidden state used by :meth:`step`.

    Parameters
    ----------
    n_in, n_hidden, n_out : int
        Sizes (n_hidden is the paper's N).
    params : ndarray of shape (n_params,), float64
        Flat weights (layout in the module docstring).
    input_min, input_max : ndarray of shape (n_in,), input units
        ``mapminmax`` range of the inputs (default -1, 1: identity scaling).
    target_min, target_max : ndarray of shape (n_out,), target units
        ``mapminmax`` range of the targets (default -1, 1).
    """

    def __init__(self, n_in: int, n_hidden: int, n_out: int, params: np.ndarray, *,
                 input_min: np.ndarray | None = None, input_max: np.ndarray | None = None,
                 target_min: np.ndarray | None = None, target_max: np.ndarray | None = None):
        self.n_in, self.n_hidden, self.n_out = _check_sizes(n_in, n_hidden, n_out)
        self.params = _readonly(_as_vector(params, self.n_params, "params"))
        self.input_min = _readonly(_as_vector(-np.ones(self.n_in) if input_min is None else input_min, self.n_in, "input_min"))
        self.input_max = _readonly(_as_vector(np.ones(self.n_in) if input_max is None else input_max, self.n_in, "input_max"))
        self.target_min = _readonly(_as_vector(-np.ones(self.n_out) if target_min is None else target_min, self.n_out, "target_min"))
        self.target_max = _readonly(_as_vector(np.ones(self.n_out) if target_max is None else target_max, self.n_out, "target_max"))
        self._in_gain, self._in_off = _gain_offset(self.input_min, self.input_max)
        self._out_gain, self._out_off = _gain_offset(self.target_min, self.target_max)
        self._state: np.ndarray | None = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def create(cls, n_in: int, n_hidden: int, n_out: int = 1, *, rng: RngLike = None,
               X: np.ndarray | None = None, Y: np.ndarray | None = None) -> LayerRecurrentNet:
        """A new network with Nguyen-Widrow weights (seeded by ``rng``).

        With ``X`` (S, T, n_in) and ``Y`` (S, T, n_out) the scaling is fitted on them, else it is
        the identity until :meth:`configure` is called.
        """
        net = cls(n_in, n_hidden, n_out, nguyen_widrow(n_in, n_hidden, n_out, rng=rng))
        if X is not None or Y is not None:
            if X is None or Y is None:
                raise InputError("give both X and Y to fit the scaling, or neither")
            net = net.configure(X, Y)
        return net

    @property
    def n_params(self) -> int:
        """Length of the flat parameter vector."""
        return n_params_for(self.n_in, self.n_hidden, self.n_out)

    def with_params(self, params: np.ndarray) -> LayerRecurrentNet:
        """A copy with other weights (same scaling)."""
        return LayerRecurrentNet(self.n_in, self.n_hidden, self.n_out, params,
                                 input_min=self.input_min, input_max=self.input_max,
                                 target_min=self.target_min, target_max=self.target_max)

    def configure(self, X: np.ndarray, Y: np.ndarray, *,
                  lengths: np.ndarray | None = None) -> LayerRecurrentNet:
        """A copy whose ``mapminmax`` scaling is fitted on training inputs and targets.

        Parameters
        ----------
        X : ndarray of shape (S, T, n_in), input units
        Y : ndarray of shape (S, T, n_out), target units
        lengths : ndarray of shape (S,), int, optional
            Valid steps of each sequence; steps beyond are padding and are ignored.
        """
        X = self.check_inputs(X)
        Y = check_targets(Y, X.shape[:2], self.n_out)
        valid = valid_mask(lengths, X.shape[0], X.shape[1])
        xmin, xmax = mapminmax_fit(X[valid])
        tmin, tmax = mapminmax_fit(Y[valid])
        return LayerRecurrentNet(self.n_in, self.n_hidden, self.n_out, self.params,
                                 input_min=xmin, input_max=xmax, target_min=tmin, target_max=tmax)

    # ------------------------------------------------------------------ weights and scaling
    def unpack(self, params: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """(IW (N, n_in), LW (N, N), b1 (N,), LW2 (n_out, N), b2 (n_out,)) views of ``params``."""
        p = self.params if params is None else params
        n, k, o = self.n_hidden, self.n_in, self.n_out
        i0 = n * k
        i1 = i0 + n * n
        i2 = i1 + n
        i3 = i2 + o * n
        return (p[:i0].reshape(n, k), p[i0:i1].reshape(n, n), p[i1:i2],
                p[i2:i3].reshape(o, n), p[i3:i3 + o])

    def scale_inputs(self, X: np.ndarray) -> np.ndarray:
        """Inputs (..., n_in) in input units -> scaled space."""
        return self._in_gain * (np.asarray(X, dtype=np.float64) - self._in_off) - 1.0

    def scale_targets(self, Y: np.ndarray) -> np.ndarray:
        """Targets (..., n_out) in target units -> scaled space."""
        return self._out_gain * (np.asarray(Y, dtype=np.float64) - self._out_off) - 1.0

    def unscale_targets(self, Ys: np.ndarray) -> np.ndarray:
        """Outputs (..., n_out) in the scaled space -> target units."""
        return (np.asarray(Ys, dtype=np.float64) + 1.0) / self._out_gain + self._out_off

    # ------------------------------------------------------------------ running
    def check_inputs(self, X: Any) -> np.ndarray:
        """Validate X: finite float array of shape (S, T, n_in), S, T >= 1."""
        try:
            X = np.asarray(X, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"inputs must be a numeric array: {exc}") from None
        if X.ndim != 3 or X.shape[2] != self.n_in or X.shape[0] < 1 or X.shape[1] < 1:
            raise InputError(f"inputs must have shape (S, T, {self.n_in}), got {X.shape}")
        if not np.all(np.isfinite(X)):
            raise InputError("inputs contain NaN or infinite values")
        return X

    def forward_scaled(self, Xs: np.ndarray, params: np.ndarray | None = None,
                       ) -> tuple[np.ndarray, np.ndarray]:
        """Run in the scaled space, vectorised over sequences.

        Parameters
        ----------
        Xs : ndarray of shape (S, T, n_in), scaled inputs
        params : ndarray of shape (n_params,), optional (default: the net's own)

        Returns
        -------
        Ys : ndarray of shape (S, T, n_out), scaled outputs
        A : ndarray of shape (S, T, N), hidden activations a1(t)
        """
        iw, lw, b1, lw2, b2 = self.unpack(params)
        S, T, _ = Xs.shape
        U = Xs @ iw.T + b1
        A = np.empty((S, T, self.n_hidden))
        a = np.zeros((S, self.n_hidden))
        lwt = lw.T
        for t in range(T):
            a = np.tanh(U[:, t] + a @ lwt)
            A[:, t] = a
        return A @ lw2.T + b2, A

    def forward(self, X: np.ndarray) -> np.ndarray:
        """Outputs for whole sequences, each started from a1(0) = 0.

        Parameters
        ----------
        X : ndarray of shape (S, T, n_in), input units

        Returns
        -------
        Y : ndarray of shape (S, T, n_out), target units
        """
        X = self.check_inputs(X)
        Ys, _ = self.forward_scaled(self.scale_inputs(X))
        return self.unscale_targets(Ys)

    def reset(self) -> None:
        """Zero the hidden state used by :meth:`step` (a1(0) = 0)."""
        self._state = None

    def step(self, x: np.ndarray) -> np.ndarray:
        """One time step, as on the MCU.

        Parameters
        ----------
        x : ndarray of shape (n_in,) or (B, n_in), input units (B parallel streams)

        Returns
        -------
        y : ndarray of shape (n_out,) or (B, n_out), target units
        """
        x = np.asarray(x, dtype=np.float64)
        if x.ndim not in (1, 2) or x.shape[-1] != self.n_in:
            raise InputError(f"step input must have shape ({self.n_in},) or (B, {self.n_in}), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise InputError("step input contains NaN or infinite values")
        iw, lw, b1, lw2, b2 = self.unpack()
        if self._state is None or self._state.shape[:-1] != x.shape[:-1]:
            if self._state is not None:
                raise InputError(f"step input batch shape changed from {self._state.shape[:-1]} to {x.shape[:-1]}; call reset()")
            self._state = np.zeros((*x.shape[:-1], self.n_hidden))
        a = np.tanh(self.scale_inputs(x) @ iw.T + b1 + self._state @ lw.T)
        self._state = a
        return self.unscale_targets(a @ lw2.T + b2)

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": FORMAT_VERSION, "n_in": self.n_in,
                "n_hidden": self.n_hidden, "n_out": self.n_out,
                "params": self.params.tolist(), "input_min": self.input_min.tolist(),
                "input_max": self.input_max.tolist(), "target_min": self.target_min.tolist(),
                "target_max": self.target_max.tolist()}

    @classmethod
    def from_dict(cls, d: Any, *, source: str = "network data") -> LayerRecurrentNet:
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise InputError(f"{source}: not a {FORMAT} file")
        if d.get("version") != FORMAT_VERSION:
            raise InputError(f"{source}: unsupported version {d.get('version')!r}")
        try:
            return cls(int(d["n_in"]), int(d["n_hidden"]), int(d["n_out"]),
                       np.asarray(d["params"], dtype=np.float64),
                       input_min=np.asarray(d["input_min"], dtype=np.float64),
                       input_max=np.asarray(d["input_max"], dtype=np.float64),
                       target_min=np.asarray(d["target_min"], dtype=np.float64),
                       target_max=np.asarray(d["target_max"], dtype=np.float64))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{source}: bad network data ({type(exc).__name__}: {exc})") from None

    def to_json(self) -> str:
        """JSON text (floats written with full precision, so a round trip is exact)."""
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str, *, source: str = "JSON text") -> LayerRecurrentNet:
        try:
            d = json.loads(text)
        except (json.JSONDecodeError, TypeError) as exc:
            raise InputError(f"{source}: not valid JSON ({exc})") from None
        return cls.from_dict(d, source=source)

    def save(self, path: str | Path) -> Path:
        """Write to ``path``: ``.json`` (text) or ``.npz`` (arrays, no pickle)."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".json":
            path.write_text(self.to_json(), encoding="utf-8")
        elif suffix == ".npz":
            d = self.to_dict()
            write_npz(path, {k: np.asarray(v) for k, v in d.items()})
        else:
            raise InputError(f"{path}: network files must end in .json or .npz")
        return path

    @classmethod
    def load(cls, path: str | Path) -> LayerRecurrentNet:
        """Read a file written by :meth:`save`; a missing or corrupt file raises InputError."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: network file not found")
        suffix = path.suffix.lower()
        if suffix == ".json":
            from focalnav.core.textio import read_text

            return cls.from_json(read_text(path, what="network file"), source=str(path))
        if suffix == ".npz":
            from focalnav.core.imageio import check_npz_headers

            check_npz_headers(path)  # a crafted member header must not allocate terabytes
            try:
                with np.load(path, allow_pickle=False) as z:
                    d: dict[str, Any] = {}
                    for k in z.files:
                        v = z[k]
                        d[k] = v.item() if v.ndim == 0 else v
            except Exception as exc:  # zipfile/format errors of every kind
                raise InputError(f"{path}: not a valid NPZ network file ({type(exc).__name__}: {exc})") from None
            return cls.from_dict(d, source=str(path))
        raise InputError(f"{path}: network files must end in .json or .npz")

    def __repr__(self) -> str:
        return (f"LayerRecurrentNet(n_in={self.n_in}, n_hidden={self.n_hidden}, "
                f"n_out={self.n_out}, n_params={self.n_params})")


def _as_vector(v: Any, n: int, name: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numeric") from None
    if a.shape != (n,):
        raise InputError(f"{name} must have shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} contains NaN or infinite values")
    return a


def check_targets(Y: Any, st: tuple[int, int], n_out: int) -> np.ndarray:
    """Validate targets: finite float array of shape (S, T, n_out) matching the inputs."""
    try:
        Y = np.asarray(Y, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"targets must be a numeric array: {exc}") from None
    if Y.shape != (*st, n_out):
        raise InputError(f"targets must have shape {(*st, n_out)}, got {Y.shape}")
    if not np.all(np.isfinite(Y)):
        raise InputError("targets contain NaN or infinite values")
    return Y


def valid_mask(lengths: Any, S: int, T: int) -> np.ndarray:
    """(S, T) bool mask of valid steps from per-sequence lengths (None: all valid)."""
    if lengths is None:
        return np.ones((S, T), dtype=bool)
    lengths = np.asarray(lengths)
    if lengths.shape != (S,) or not np.issubdtype(lengths.dtype, np.integer):
        raise InputError(f"lengths must be {S} integers, got shape {lengths.shape} dtype {lengths.dtype}")
    if np.any(lengths < 1) or np.any(lengths > T):
        raise InputError(f"lengths must lie in [1, {T}]")
    return np.arange(T)[None, :] < lengths[:, None]


def phase_lead(Y: np.ndarray, steps: int = 3) -> np.ndarray:
    """Targets that lead by ``steps``: ``y_target(t) = y(t + steps)``, the last steps dropped.

    Parameters
    ----------
    Y : ndarray of shape (S, T, n_out) or (T, n_out); time is axis -2
    steps : int >= 0

    Returns
    -------
    ndarray of shape (S, T - steps, n_out) or (T - steps, n_out). Pair it with
    :func:`trim_inputs` (``X[..., :T - steps, :]``) so that input p(t) meets y(t + steps).
    """
    Y = np.asarray(Y)
    steps = _check_steps(steps, Y)
    return Y[..., steps:, :]


def trim_inputs(X: np.ndarray, steps: int = 3) -> np.ndarray:
    """Inputs matching :func:`phase_lead`: the last ``steps`` time steps dropped (axis -2)."""
    X = np.asarray(X)
    steps = _check_steps(steps, X)
    return X[..., :X.shape[-2] - steps, :]


def _check_steps(steps: Any, a: np.ndarray) -> int:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise InputError(f"steps must be a non-negative integer, got {steps!r}")
    if a.ndim < 2:
        raise InputError(f"expected an array of shape (..., T, n), got {a.shape}")
    if a.shape[-2] <= steps:
        raise InputError(f"sequences of {a.shape[-2]} steps are too short for a lead of {steps}")
    return int(steps)
