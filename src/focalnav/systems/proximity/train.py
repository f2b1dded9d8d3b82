"""Proximity system, part 2b: training the proximity networks (the paper's M-N study).

One network estimates one IR sensor's reading (m) from a masked selection of the 40 on-sensor
features (:func:`~focalnav.systems.proximity.features.mask_features`, masks like ``"1100"`` over the
feature types parallax, band-pass, static corners, dynamic corners). As in the paper (III-B):

- a ``layrecnet``-style recurrent network with ``n_hidden`` (N) tanh units
  (:class:`~focalnav.learn.LayerRecurrentNet`), trained by Bayesian-regularised
  Levenberg-Marquardt (:func:`~focalnav.learn.trainbr`; ``trainer="adam"`` for a fast stand-in);
- the targets lead the inputs by ``lead`` steps (default 3:
  :func:`~focalnav.learn.phase_lead` / :func:`~focalnav.learn.trim_inputs`), so the network
  predicts the reading 3 steps (60 ms at 50 Hz) ahead, covering the feature latency;
- training on the training trials plus their left-right mirrored copies (``augmented``), as
  variable-length sequences (zero-padded, ``lengths`` exclude the padding);
- test error: mean squared error (m^2) per test sequence (mirrored copies included when
  ``augmented``), and their mean.

The network's initial weights are drawn from ``SeedSequence(sample)`` (Nguyen-Widrow); the
trainers are deterministic, so the same arguments give the same network bit for bit.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.imageio import write_text_atomic
from focalnav.learn import LayerRecurrentNet, phase_lead, train_adam, trainbr, trim_inputs
from focalnav.systems.proximity.data import Dataset
from focalnav.systems.proximity.features import mask_features
from focalnav.systems.proximity.trial import ProximityTrial

#: Network sides and their IR column (data-set order left, centre, right).
SIDES = {"left": 0, "centre": 1, "right": 2}
TRAINERS = ("trainbr", "adam")
#: The 15 non-empty masks over (parallax, band-pass, static corners, dynamic corners).
ALL_MASKS = tuple(format(k, "04b") for k in range(15, 0, -1))


@dataclass(frozen=True, eq=False)
class TrainedProximityNet:
    """A trained proximity network and its errors.

    Attributes
    ----------
    net : LayerRecurrentNet (inputs: the masked features; output: the IR reading, m)
    side, mask, n_hidden, sample, lead, trainer : how it was made
    train_mse : float, m^2, pooled over the valid steps of the training sequences
    test_mse : tuple of float, m^2, one per test sequence
    mean_test_mse : float, m^2, mean of ``test_mse`` (NaN without test sequences)
    epochs : int, training epochs taken
    train_s : float, wall time of the training (s)
    n_train_sequences : int
    """

    net: LayerRecurrentNet
    side: str
    mask: str
    n_hidden: int
    sample: int
    lead: int
    trainer: str
    train_mse: float
    test_mse: tuple[float, ...]
    mean_test_mse: float
    epochs: int
    train_s: float
    n_train_sequences: int


TRAINED_FORMAT = "focalnav-trained-proximity-net"


def save_trained_net(model: TrainedProximityNet, path: str | Path) -> Path:
    """Write ``model`` (network and how it was made, errors included) as one JSON file,
    atomically: a reader never sees a half-written file."""
    # NaN allowed: mean_test_mse is NaN without test sequences
    return write_text_atomic(Path(path), json.dumps(trained_net_to_dict(model)))


def trained_net_to_dict(model: TrainedProximityNet) -> dict:
    """The JSON document of ``model`` (what :func:`save_trained_net` writes)."""
    meta = {f.name: getattr(model, f.name) for f in fields(model) if f.name != "net"}
    meta["test_mse"] = list(model.test_mse)
    return {"format": TRAINED_FORMAT, "version": 1, "net": model.net.to_dict(), **meta}


def load_trained_net(path: str | Path) -> TrainedProximityNet:
    """Read a file written by :func:`save_trained_net`; a missing or corrupt file raises
    InputError naming it."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: trained network file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: cannot read trained network ({exc})") from None
    return trained_net_from_dict(doc, source=str(path))


def trained_net_from_dict(doc, *, source: str = "trained network") -> TrainedProximityNet:
    """Inverse of :func:`trained_net_to_dict`; bad data raises InputError naming ``source``."""
    path = source
    if not isinstance(doc, dict) or doc.get("format") != TRAINED_FORMAT or doc.get("version") != 1:
        raise InputError(f"{path}: not a {TRAINED_FORMAT} file (version 1)")
    net = LayerRecurrentNet.from_dict(doc.get("net"), source=path)
    try:
        return TrainedProximityNet(
            net=net, side=str(doc["side"]), mask=str(doc["mask"]), n_hidden=int(doc["n_hidden"]),
            sample=int(doc["sample"]), lead=int(doc["lead"]), trainer=str(doc["trainer"]),
            train_mse=float(doc["train_mse"]), test_mse=tuple(float(v) for v in doc["test_mse"]),
            mean_test_mse=float(doc["mean_test_mse"]), epochs=int(doc["epochs"]),
            train_s=float(doc["train_s"]), n_train_sequences=int(doc["n_train_sequences"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: bad trained network data ({type(exc).__name__}: {exc})") from None


def _side(side: str) -> int:
    if side not in SIDES:
        raise InputError(f"side must be one of {sorted(SIDES)}, got {side!r}")
    return SIDES[side]


def sequences(trials: Sequence[ProximityTrial], *, mask: str, side: str, lead: int = 3
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Padded training arrays: X (S, T, n_in) masked features trimmed by ``lead``, Y (S, T, 1)
    that side's IR reading led by ``lead`` steps, lengths (S,) valid steps (int64)."""
    col = _side(side)
    if not trials:
        raise InputError("no trials to build sequences from")
    xs, ys = [], []
    for tr in trials:
        if len(tr) <= lead + 1:
            raise InputError(f"trial {tr.scenario_id} seed {tr.seed} has {len(tr)} steps, too short for lead {lead}")
        x = mask_features(np.asarray(tr.features, dtype=np.float64), mask)
        xs.append(trim_inputs(x, lead))
        ys.append(phase_lead(np.asarray(tr.ir[:, col:col + 1], dtype=np.float64), lead))
    lengths = np.array([len(x) for x in xs], dtype=np.int64)
    T = int(lengths.max())
    X = np.zeros((len(xs), T, xs[0].shape[1]))
    Y = np.zeros((len(xs), T, 1))
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        X[i, :len(x)] = x
        Y[i, :len(y)] = y
        Y[i, len(y):] = y[-1]  # padding (excluded by lengths; a real value keeps the scaling sane)
    return X, Y, lengths


def _per_sequence_mse(pred: np.ndarray, Y: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    valid = np.arange(Y.shape[1])[None, :] < lengths[:, None]
    err = np.where(valid, (pred[..., 0] - Y[..., 0]) ** 2, 0.0)
    return err.sum(axis=1) / lengths


def evaluate(model: TrainedProximityNet, trials: Sequence[ProximityTrial]) -> np.ndarray:
    """MSE (m^2) of ``model`` on each trial (its side's reading, ``lead`` steps ahead)."""
    X, Y, lengths = sequences(trials, mask=model.mask, side=model.side, lead=model.lead)
    return _per_sequence_mse(model.net.forward(X), Y, lengths)


def predict(model: TrainedProximityNet, trial: ProximityTrial) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, sensor, estimate) for plots: times (s) of the predicted readings, the sensor's
    reading at those times and the network's estimate of it (made ``lead`` steps earlier)."""
    X, Y, _ = sequences([trial], mask=model.mask, side=model.side, lead=model.lead)
    out = model.net.forward(X)[0, :, 0]
    t = np.asarray(trial.timestamps)[model.lead:]
    return t, Y[0, :, 0], out


def _true_led(trials: Sequence[ProximityTrial], col: int, lead: int) -> list[np.ndarray]:
    """Each trial's noise-free distance along the IR ray (m, inf: nothing within the cutoff),
    led like the targets."""
    return [phase_lead(np.asarray(tr.ir_true[:, col:col + 1], dtype=np.float64), lead)[:, 0] for tr in trials]


def constant_predictor(trials: Sequence[ProximityTrial], *, side: str, lead: int = 3) -> float:
    """The constant predictor of a side: the mean target (m) over the valid steps of
    ``trials`` (the training set), the baseline a network must beat."""
    _, Y, lengths = sequences(trials, mask="1000", side=side, lead=lead)
    valid = np.arange(Y.shape[1])[None, :] < lengths[:, None]
    return float(Y[..., 0][valid].mean())


@dataclass(frozen=True)
class ErrorSummary:
    """Errors of one predictor on a set of test trials (all m^2 but the fraction).

    Attributes
    ----------
    mean_mse : mean over the test sequences of each sequence's MSE (the paper's measure)
    in_range_mse : MSE pooled over the steps whose true distance is below ``in_range_m``
        (an obstacle within the IR range; NaN if there are none)
    in_range_fraction : share of the steps with the true distance below ``in_range_m``
    """

    mean_mse: float
    in_range_mse: float
    in_range_fraction: float


def error_summary(predictions: Sequence[np.ndarray], trials: Sequence[ProximityTrial], *, side: str,
                  lead: int = 3, in_range_m: float = 0.8) -> ErrorSummary:
    """:class:`ErrorSummary` of ``predictions`` (one (T_i - lead,) array of metres per trial,
    for the targets of :func:`sequences`) against ``trials``."""
    col = _side(side)
    _, Y, lengths = sequences(trials, mask="1000", side=side, lead=lead)
    if len(predictions) != len(trials):
        raise InputError(f"{len(predictions)} predictions for {len(trials)} trials")
    per_seq, err_in, n_in, n_all = [], 0.0, 0, 0
    for pred, y, n, true in zip(predictions, Y, lengths, _true_led(trials, col, lead), strict=True):
        pred = np.asarray(pred, dtype=np.float64).reshape(-1)
        if pred.shape != (n,):
            raise InputError(f"prediction of shape {pred.shape} for a sequence of {n} steps")
        e = (pred - y[:n, 0]) ** 2
        per_seq.append(float(e.mean()))
        near = true[:n] < in_range_m
        err_in += float(e[near].sum())
        n_in += int(near.sum())
        n_all += int(n)
    return ErrorSummary(mean_mse=float(np.mean(per_seq)), in_range_mse=err_in / n_in if n_in else float("nan"),
                        in_range_fraction=n_in / n_all)


def network_predictions(model: TrainedProximityNet, trials: Sequence[ProximityTrial]) -> list[np.ndarray]:
    """The network's estimates (m) per trial, aligned with the targets of :func:`sequences`."""
    X, _, lengths = sequences(trials, mask=model.mask, side=model.side, lead=model.lead)
    out = model.net.forward(X)[..., 0]
    return [out[i, :n] for i, n in enumerate(lengths)]


def train_proximity_nets(dataset: Dataset, *, mask: str = "1111", n_hidden: int = 12, sample: int = 0,
                         side: str = "left", epochs: int = 1000, trainer: str = "trainbr",
                         augmented: bool = True, lead: int = 3, callback=None) -> TrainedProximityNet:
    """Train one proximity network on ``dataset.train`` (+ mirrored copies when ``augmented``)
    and test it on ``dataset.test`` (likewise). See the module docstring.

    ``callback(epoch, params, F) -> bool`` is passed to the trainer (progress; True stops)."""
    _side(side)
    if trainer not in TRAINERS:
        raise InputError(f"trainer must be one of {TRAINERS}, got {trainer!r}")
    if isinstance(sample, bool) or not isinstance(sample, (int, np.integer)) or sample < 0:
        raise InputError(f"sample must be a non-negative integer, got {sample!r}")
    data = dataset.augmented() if augmented else dataset
    if not data.train:
        raise InputError("the data set has no training trials")
    X, Y, lengths = sequences(data.train, mask=mask, side=side, lead=lead)
    rng = np.random.default_rng(np.random.SeedSequence(int(sample)))
    net = LayerRecurrentNet.create(X.shape[2], n_hidden, 1, rng=rng)
    start = time.perf_counter()
    if trainer == "trainbr":
        res = trainbr(net, X, Y, epochs=epochs, lengths=lengths, callback=callback)
        trained, taken = res.net, res.epochs
    else:
        ares = train_adam(net, X, Y, epochs=epochs, lengths=lengths, callback=callback)
        trained, taken = ares.net, ares.epochs
    train_s = time.perf_counter() - start
    train_err = _per_sequence_mse(trained.forward(X), Y, lengths)
    train_mse = float((train_err * lengths).sum() / lengths.sum())
    model = TrainedProximityNet(net=trained, side=side, mask=mask, n_hidden=int(n_hidden), sample=int(sample),
                                lead=int(lead), trainer=trainer, train_mse=train_mse, test_mse=(),
                                mean_test_mse=float("nan"), epochs=int(taken), train_s=train_s,
                                n_train_sequences=len(data.train))
    if data.test:
        test = tuple(float(v) for v in evaluate(model, data.test))
        model = replace(model, test_mse=test, mean_test_mse=float(np.mean(test)))
    return model


__all__ = ["ALL_MASKS", "SIDES", "TRAINERS", "ErrorSummary", "TrainedProximityNet", "constant_predictor",
           "error_summary", "evaluate", "load_trained_net", "network_predictions", "predict", "save_trained_net",
           "sequences", "train_proximity_nets", "trained_net_from_dict", "trained_net_to_dict"]
