"""Patch classifiers for predicting VO failure: a small ResNeXt-style CNN (PyTorch, optional
extra ``focalnav[torch]``) and two baselines (majority class; texture statistics + logistic
regression, NumPy only).

The CNN follows the VO-failure paper's Table I where it can on a CPU: ResNeXt split-transform-
merge blocks (1x1 reduce, grouped 3x3, 1x1 expand, residual), global average pooling, dropout
after the convolutions, label smoothing 0.1, Adam (lr 1e-4, weight decay 1e-4), and oversampling
of the minority class with added Gaussian noise. Inputs are grey uint8 patches (P, h, w);
labels are bool (True = good tracking). Models save as NPZ (``allow_pickle=False``) with a
JSON header that records what the model was trained on (:class:`ModelInfo`: label definition,
image size, camera, training courses, profile and a summary of the training patches' statistics);
files written before the header had it (format ``focalnav-vofail-cnn-1``) still load, with every
field "unknown".
"""

from __future__ import annotations

import json
import logging
import zipfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.config import from_mapping, param, validate
from focalnav.core.errors import ConfigError, FocalnavError, InputError
from focalnav.core.imageio import check_npz_headers, write_atomic
from focalnav.core.progress import ProgressLog
from focalnav.core.rng import as_generator


def _torch() -> Any:
    try:
        import torch
    except ImportError:
        raise FocalnavError("the VO-failure CNN needs PyTorch: pip install 'focalnav[torch]'") from None
    return torch


def _patches(x: object, what: str) -> np.ndarray:
    a = np.asarray(x)
    if a.ndim != 3 or min(a.shape[1:]) < 4:
        raise InputError(f"{what} must be patches of shape (P, h >= 4, w >= 4), got {a.shape}")
    if not np.issubdtype(a.dtype, np.number) or not np.isfinite(a).all():
        raise InputError(f"{what} must hold finite grey levels, got dtype {a.dtype} or NaN/inf")
    return a.astype(np.float32)


def _labels(y: object, n: int, what: str) -> np.ndarray:
    a = np.asarray(y)
    if a.shape != (n,) or not (a.dtype == bool or np.isin(a, (0, 1)).all()):
        raise InputError(f"{what} must be ({n},) booleans, got shape {a.shape} dtype {a.dtype}")
    return a.astype(bool)


# ------------------------------------------------------------------------------- baselines
def majority_predict(y_train: np.ndarray, n: int) -> np.ndarray:
    """The majority training label for ``n`` inputs: (n,) bool."""
    y = np.asarray(y_train, bool)
    if y.size == 0:
        raise InputError("majority_predict needs at least one training label")
    return np.full(n, bool(y.mean() >= 0.5))


def texture_features(patches: np.ndarray) -> np.ndarray:
    """Texture statistics (P, 6) of grey patches (P, h, w): mean, std, mean |d/dx|, mean |d/dy|,
    fraction of gradients above 10 grey levels, mean 3x3-block standard deviation."""
    x = _patches(patches, "patches")
    gx = np.abs(np.diff(x, axis=2))
    gy = np.abs(np.diff(x, axis=1))
    h3, w3 = (x.shape[1] // 3) * 3, (x.shape[2] // 3) * 3
    blocks = x[:, :h3, :w3].reshape(len(x), h3 // 3, 3, w3 // 3, 3).std(axis=(2, 4))
    return np.column_stack([x.mean(axis=(1, 2)), x.std(axis=(1, 2)), gx.mean(axis=(1, 2)), gy.mean(axis=(1, 2)),
                            ((gx[:, :-1, :] + gy[:, :, :-1]) > 10).mean(axis=(1, 2)), blocks.mean(axis=(1, 2))])


@dataclass(frozen=True)
class LogisticModel:
    """Logistic regression on standardised features: ``mean``, ``scale`` (F,), ``weights``
    (F,), ``bias``; p(good) = sigmoid(w . (f - mean) / scale + b)."""

    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray
    bias: float

    def predict_proba(self, features: np.ndarray) -> np.ndarray:
        z = ((np.asarray(features, float) - self.mean) / self.scale) @ self.weights + self.bias
        return 1.0 / (1.0 + np.exp(-z))


def fit_logistic(features: np.ndarray, y: np.ndarray, *, l2: float = 1e-3, iterations: int = 50,
                 balanced: bool = True) -> LogisticModel:
    """L2-regularised logistic regression by Newton's method (IRLS); ``balanced`` weights the
    classes equally. ``features`` (N, F), ``y`` (N,) bool."""
    f = np.asarray(features, float)
    if f.ndim != 2 or not np.isfinite(f).all():
        raise InputError(f"features must be finite, shape (N, F), got {f.shape}")
    yy = _labels(y, len(f), "y").astype(float)
    mean, scale = f.mean(axis=0), f.std(axis=0) + 1e-9
    z = np.column_stack([(f - mean) / scale, np.ones(len(f))])
    p1 = yy.mean()
    sw = np.where(yy > 0, 0.5 / max(p1, 1e-9), 0.5 / max(1 - p1, 1e-9)) if balanced else np.ones(len(f))
    w = np.zeros(z.shape[1])
    reg = l2 * len(f) * np.eye(z.shape[1])
    reg[-1, -1] = 0.0
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-z @ w))
        g = z.T @ (sw * (p - yy)) + reg @ w
        hess = (z * (sw * p * (1 - p))[:, None]).T @ z + reg + 1e-9 * np.eye(len(w))
        step = np.linalg.solve(hess, g)
        w -= step
        if np.abs(step).max() < 1e-10:
            break
    return LogisticModel(mean, scale, w[:-1], float(w[-1]))


# ------------------------------------------------------------------------------- the CNN
#: Percentiles of each patch statistic kept in a model's data summary.
SUMMARY_PERCENTILES = (1, 5, 50, 95, 99)
#: Names of the columns of :func:`patch_statistics`.
PATCH_STATISTICS = ("mean", "std", "grad_rms")
_FORMATS = ("focalnav-vofail-cnn-1", "focalnav-vofail-cnn-2")


def patch_statistics(patches: np.ndarray) -> np.ndarray:
    """(P, 3) statistics of grey patches (P, h, w), grey levels: mean, standard deviation and
    RMS gradient (sqrt of the mean of dx^2 + dy^2 over forward differences, grey levels per px,
    the patch's gradient energy)."""
    x = _patches(patches, "patches").astype(np.float64)
    gx = np.diff(x, axis=2)[:, :-1, :]
    gy = np.diff(x, axis=1)[:, :, :-1]
    return np.column_stack([x.mean(axis=(1, 2)), x.std(axis=(1, 2)),
                            np.sqrt((gx ** 2 + gy ** 2).mean(axis=(1, 2)))])


def summarise_patches(patches: np.ndarray) -> dict:
    """The data summary a model file keeps: ``n_patches`` and, per statistic of
    :func:`patch_statistics`, its :data:`SUMMARY_PERCENTILES` over the patches
    (``{"mean": {"p1": .., "p5": .., ...}, ...}``, grey levels)."""
    st = patch_statistics(patches)
    if len(st) == 0:
        raise InputError("cannot summarise zero patches")
    out: dict = {"n_patches": len(st)}
    for j, name in enumerate(PATCH_STATISTICS):
        out[name] = {f"p{q}": round(float(np.percentile(st[:, j], q)), 4) for q in SUMMARY_PERCENTILES}
    return out


@dataclass(frozen=True)
class ModelInfo:
    """What a model was trained on, saved in its file ("unknown" / None / () where not known,
    e.g. in a file of format ``focalnav-vofail-cnn-1``).

    Attributes
    ----------
    label : str, the label's name (``since-restart``, ``local``)
    label_definition : str, in words (what "good" means)
    image_hw : (H, W) px of the training images, or None
    camera : dict or None: ``f_px``, ``pp_px`` (cx, cy), ``height_m``, ``pitch_deg``, ``baseline_m``
    training_courses : tuple of int, course seeds of the training patches
    profile : str, the experiment profile (``quick`` = a smoke model, ``full``)
    data_summary : dict or None, :func:`summarise_patches` of the training patches
    """

    label: str = "unknown"
    label_definition: str = "unknown"
    image_hw: tuple[int, int] | None = None
    camera: dict | None = None
    training_courses: tuple[int, ...] = ()
    profile: str = "unknown"
    data_summary: dict | None = None

    @property
    def is_smoke(self) -> bool:
        """True for a quick-profile (smoke-test) model."""
        return self.profile == "quick"

    def as_dict(self) -> dict:
        d = asdict(self)
        d["image_hw"] = None if self.image_hw is None else list(self.image_hw)
        d["training_courses"] = list(self.training_courses)
        return d

    @classmethod
    def from_dict(cls, d: object) -> ModelInfo:
        if not isinstance(d, dict):
            raise InputError(f"model info must be a JSON object, got {type(d).__name__}")
        unknown = sorted(set(d) - set(cls.__dataclass_fields__))
        if unknown:
            raise InputError(f"model info has unknown keys {unknown}")
        hw = d.get("image_hw")
        # type(v) is int: JSON true / false are Python ints and are no image size or course seed
        if hw is not None and not (isinstance(hw, list) and len(hw) == 2 and all(type(v) is int and v > 0 for v in hw)):
            raise InputError(f"model info image_hw must be two positive integers, got {hw!r}")
        courses = d.get("training_courses", [])
        if not (isinstance(courses, list) and all(type(v) is int for v in courses)):
            raise InputError(f"model info training_courses must be integers, got {courses!r}")
        summary = d.get("data_summary")
        if summary is not None:
            try:
                for name in PATCH_STATISTICS:
                    lo, hi = float(summary[name]["p1"]), float(summary[name]["p99"])
                    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                        raise ValueError(f"{name} p1..p99 = {lo}..{hi}")
            except (KeyError, TypeError, ValueError) as exc:
                raise InputError(f"model info data_summary is malformed: {exc}") from None
        return cls(label=str(d.get("label", "unknown")), label_definition=str(d.get("label_definition", "unknown")),
                   image_hw=None if hw is None else (hw[0], hw[1]), camera=d.get("camera"),
                   training_courses=tuple(courses), profile=str(d.get("profile", "unknown")), data_summary=summary)


@dataclass(frozen=True)
class CNNConfig:
    """The CNN and its training (paper Table I where given)."""

    width: int = param(32, "channels after the stem", ge=4, le=512)
    cardinality: int = param(8, "groups of the grouped 3x3 convolutions", ge=1, le=64)
    blocks: int = param(2, "ResNeXt blocks (each halves the resolution, doubles the width)", ge=1, le=5)
    dropout: float = param(0.2, "dropout after the convolutions and before the classifier", ge=0, lt=1)
    label_smoothing: float = param(0.1, "label smoothing (paper 0.1)", ge=0, lt=1)
    lr: float = param(1e-4, "Adam learning rate (paper 1e-4)", gt=0)
    weight_decay: float = param(1e-4, "Adam weight decay (paper 1e-4)", ge=0)
    epochs: int = param(10, "training epochs", ge=1, le=10000)
    batch_size: int = param(64, "mini-batch size", ge=1, le=65536)
    oversample_noise: float = param(4.0, "Gaussian noise on oversampled minority patches (grey levels)", ge=0)
    seed: int = param(0, "initialisation, shuffling and noise seed", ge=0)
    augment: bool = param(False, "augment each batch: random left-right flip and a brightness gain in "
                                 "[1 - gain_jitter, 1 + gain_jitter] (the courses' sun level varies)")
    gain_jitter: float = param(0.2, "brightness gain jitter of the augmentation (fraction)", ge=0, lt=1)
    offset_jitter: float = param(0.0, "augmentation: a grey-level offset drawn from [-offset_jitter, "
                                      "+offset_jitter] added after the gain (0: none; v6's photometric jitter)",
                                 ge=0, le=128)
    gamma_jitter: float = param(0.0, "augmentation: a gamma exp(u), u uniform in [-log(1 + gamma_jitter), "
                                     "+log(1 + gamma_jitter)], applied to x / 255 before the gain (0: none)",
                                ge=0, le=4)
    cosine_lr: bool = param(False, "cosine learning-rate decay to zero over the training (else constant)")
    keep_best: bool = param(False, "keep the weights of the epoch with the best validation balanced accuracy "
                                   "(early stopping; else the last epoch's)")
    min_epoch: int = param(1, "early stopping considers epochs >= this one only (a first epoch that rates "
                              "everything one class can score well on a lopsided validation set)", ge=1, le=10000)
    members: int = param(1, "independently initialised networks trained on the same data whose p(good) is "
                            "averaged (member 0 is the single network of the same seed)", ge=1, le=64)
    flip_average: bool = param(False, "average p(good) of each patch and its left-right mirror at prediction "
                                      "(the training flips patches, so both are in-distribution)")

    def __post_init__(self) -> None:
        validate(self)
        if self.width % self.cardinality:
            raise InputError(f"CNNConfig.width ({self.width}) must be a multiple of cardinality ({self.cardinality})")


def _build(cfg: CNNConfig) -> Any:
    torch = _torch()
    nn = torch.nn

    class Block(nn.Module):
        def __init__(self, cin: int, cout: int) -> None:
            super().__init__()
            mid = cout // 2
            groups = max(1, min(cfg.cardinality, mid))
            while mid % groups:
                groups -= 1
            self.body = nn.Sequential(
                nn.Conv2d(cin, mid, 1, bias=False), nn.BatchNorm2d(mid), nn.ReLU(),
                nn.Conv2d(mid, mid, 3, stride=2, padding=1, groups=groups, bias=False), nn.BatchNorm2d(mid), nn.ReLU(),
                nn.Conv2d(mid, cout, 1, bias=False), nn.BatchNorm2d(cout))
            self.skip = nn.Sequential(nn.Conv2d(cin, cout, 1, stride=2, bias=False), nn.BatchNorm2d(cout))
            self.drop = nn.Dropout2d(cfg.dropout)

        def forward(self, x: Any) -> Any:
            return self.drop(torch.relu(self.body(x) + self.skip(x)))

    layers: list = [nn.Conv2d(1, cfg.width, 3, padding=1, bias=False), nn.BatchNorm2d(cfg.width), nn.ReLU()]
    c = cfg.width
    for _ in range(cfg.blocks):
        layers.append(Block(c, 2 * c))
        c *= 2
    layers += [nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Dropout(cfg.dropout), nn.Linear(c, 2)]
    return nn.Sequential(*layers)


@dataclass(frozen=True)
class TrainedCNN:
    """A trained CNN: ``config``, ``state`` (name -> float32 array), ``patch_shape`` (h, w),
    the training curve ``train_loss`` / ``val_accuracy`` per epoch (NaN without validation), and
    ``info`` (:class:`ModelInfo`, what it was trained on; set with :meth:`with_info`)."""

    config: CNNConfig
    state: dict
    patch_shape: tuple[int, int]
    train_loss: tuple[float, ...]
    val_accuracy: tuple[float, ...]
    info: ModelInfo = field(default_factory=ModelInfo)
    val_balanced_accuracy: tuple[float, ...] = ()
    kept_epoch: int = 0
    #: states of members 1.. of an ensemble (``config.members`` > 1); member 0 is ``state``
    members: tuple[dict, ...] = ()
    #: kept epoch of each member (early stopping), member 0 first
    member_kept_epochs: tuple[int, ...] = ()

    def with_info(self, info: ModelInfo) -> TrainedCNN:
        """This model with ``info`` recorded (saved by :meth:`save`)."""
        if not isinstance(info, ModelInfo):
            raise InputError(f"info must be a ModelInfo, got {type(info).__name__}")
        return replace(self, info=info)

    def module(self, member: int = 0) -> Any:
        """The network of ensemble member ``member`` (0 = ``state``) in eval mode."""
        torch = _torch()
        net = _build(self.config)
        state = self.state if member == 0 else self.members[member - 1]
        net.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in state.items()})
        net.eval()
        return net

    def predict_proba(self, patches: np.ndarray, *, batch_size: int = 512) -> np.ndarray:
        """p(good) (P,) of grey patches (P, h, w) of the training patch shape: the mean over the
        ensemble members (and, with ``config.flip_average``, over each patch and its mirror)."""
        torch = _torch()
        x = _patches(patches, "patches")
        if x.shape[1:] != self.patch_shape:
            raise InputError(f"patches must be {self.patch_shape}, got {x.shape[1:]}")
        views = [x, np.ascontiguousarray(x[:, :, ::-1])] if self.config.flip_average else [x]
        total = np.zeros(len(x))
        for m in range(1 + len(self.members)):
            net = self.module(m)
            with torch.no_grad():
                for v in views:
                    for i in range(0, len(x), batch_size):
                        xb = torch.from_numpy((v[i:i + batch_size] - 128.0) / 64.0)[:, None]
                        total[i:i + batch_size] += torch.softmax(net(xb), dim=1)[:, 1].numpy()
        return total / ((1 + len(self.members)) * len(views))

    def save(self, path: str | Path) -> Path:
        """Write an NPZ file (no pickle): the weights and a JSON header."""
        header = json.dumps({"format": _FORMATS[-1], "config": asdict(self.config), "info": self.info.as_dict(),
                             "patch_shape": list(self.patch_shape), "train_loss": list(self.train_loss),
                             "val_accuracy": [None if np.isnan(v) else v for v in self.val_accuracy],
                             "val_balanced_accuracy": [None if np.isnan(v) else v
                                                       for v in self.val_balanced_accuracy],
                             "kept_epoch": int(self.kept_epoch),
                             "member_kept_epochs": [int(v) for v in self.member_kept_epochs]})
        arrays = {f"w:{k}": np.asarray(v) for k, v in self.state.items()}
        for j, st in enumerate(self.members, start=1):
            arrays.update({f"m{j}:{k}": np.asarray(v) for k, v in st.items()})
        # atomic: an interrupted save never leaves a half-written model where a good one was
        return write_atomic(path, lambda fh: np.savez(fh, __header__=np.frombuffer(header.encode(), np.uint8),
                                                      **arrays))


def load_cnn(path: str | Path) -> TrainedCNN:
    """Read a model written by :meth:`TrainedCNN.save`; a missing, corrupt or foreign file
    raises InputError naming the file."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"model file {path} is a folder, not a model file")
    if not path.is_file():
        raise InputError(f"model file {path} does not exist")
    # checked first: numpy reads any non-zip file as a raw .npy and blames pickling
    if not zipfile.is_zipfile(path):
        raise InputError(f"model file {path} is not an NPZ archive: expected a focalnav VO-failure CNN"
                         " written by TrainedCNN.save (safetensors and other formats are not read)")
    check_npz_headers(path)  # a crafted header must not allocate terabytes
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(bytes(z["__header__"]).decode())
            state = {k[2:]: np.array(z[k]) for k in z.files if k.startswith("w:")}
            extra: dict[int, dict] = {}
            for k in z.files:
                head, _, name = k.partition(":")
                if len(head) > 1 and head[0] == "m" and head[1:].isdigit() and name:
                    extra.setdefault(int(head[1:]), {})[name] = np.array(z[k])
        if header.get("format") not in _FORMATS:
            raise ValueError("not a focalnav VO-failure CNN")
        # format 1 files predate the info: every field stays "unknown"
        try:
            info = ModelInfo.from_dict(header["info"]) if "info" in header else ModelInfo()
        except InputError as exc:
            raise InputError(f"model file {path}: {exc}") from None
        shape = header["patch_shape"]
        if (not isinstance(shape, list) or len(shape) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) and 0 < v <= 4096 for v in shape)):
            raise InputError(f"model file {path}: patch_shape must be two positive integers"
                             f" (rows, cols), got {shape!r}")
        members = tuple(extra[j] for j in sorted(extra))
        if sorted(extra) != list(range(1, len(extra) + 1)):
            raise InputError(f"model file {path}: ensemble members must be numbered 1..{len(extra)},"
                             f" got {sorted(extra)}")
        bad = sorted(k for st in (state, *members) for k, v in st.items()
                     if not (np.issubdtype(v.dtype, np.number) and np.all(np.isfinite(v))))
        if bad:
            raise InputError(f"model file {path}: weight {bad[0]!r} holds NaN, infinite or"
                             " non-numeric values")
        try:  # from_mapping: wrongly typed or unknown fields are refused, not stored
            cfg = from_mapping(CNNConfig, header["config"])
        except ConfigError as exc:
            raise InputError(f"model file {path}: config {exc}") from None
        if len(members) != cfg.members - 1:
            raise InputError(f"model file {path}: the config says {cfg.members} ensemble members, the file holds"
                             f" {1 + len(members)}")
        model = TrainedCNN(cfg, state, tuple(header["patch_shape"]), tuple(header["train_loss"]),
                           tuple(np.nan if v is None else v for v in header["val_accuracy"]), info,
                           tuple(np.nan if v is None else float(v) for v in header.get("val_balanced_accuracy", [])),
                           int(header.get("kept_epoch", 0)), members,
                           tuple(int(v) for v in header.get("member_kept_epochs", [])))
        for m in range(1 + len(members)):
            model.module(m)  # the weights must fit the architecture
    except FocalnavError:
        raise
    except Exception as exc:  # zip, JSON, key or shape errors: all mean a corrupt file
        raise InputError(f"model file {path} is corrupt or not a focalnav VO-failure CNN: {exc}") from None
    return model


def oversample(x: np.ndarray, y: np.ndarray, rng: np.random.Generator, noise: float) -> tuple[np.ndarray, np.ndarray]:
    """Balance classes by drawing minority patches again (with replacement) plus Gaussian noise
    of ``noise`` grey levels. ``x`` (N, h, w) float32, ``y`` (N,) bool."""
    n1 = int(y.sum())
    n0 = len(y) - n1
    if n0 == 0 or n1 == 0 or n0 == n1:
        return x, y
    minority = n1 < n0
    idx = np.flatnonzero(y == minority)
    extra = rng.choice(idx, abs(n0 - n1), replace=True)
    xe = x[extra] + rng.normal(0.0, noise, x[extra].shape).astype(np.float32)
    return np.concatenate([x, np.clip(xe, 0, 255)]), np.concatenate([y, y[extra]])


def augment_batch(x: np.ndarray, rng: np.random.Generator, gain_jitter: float, *, offset_jitter: float = 0.0,
                  gamma_jitter: float = 0.0) -> np.ndarray:
    """A training batch ``x`` (B, h, w) float32 grey levels, each patch (with ``gamma_jitter``
    > 0 first put through a gamma 255 (x / 255)^g, log g uniform in +-log(1 + gamma_jitter))
    scaled by a brightness gain drawn uniformly from [1 - gain_jitter, 1 + gain_jitter], shifted
    by an offset uniform in +-``offset_jitter`` grey levels (if > 0), clipped to 0..255, then
    half of them (each with probability 0.5) flipped left-right; a new array (B, h, w) float32.
    The draws are B gains, then B offsets and B gammas (only where enabled), then B flips, so
    with both new jitters 0 the draws (and the batch) are v5's."""
    gain = rng.uniform(1.0 - gain_jitter, 1.0 + gain_jitter, len(x)).astype(np.float32)
    offset = rng.uniform(-offset_jitter, offset_jitter, len(x)).astype(np.float32) if offset_jitter > 0 else None
    if gamma_jitter > 0:
        lg = np.log1p(gamma_jitter)
        g = np.exp(rng.uniform(-lg, lg, len(x))).astype(np.float32)
        x = 255.0 * (np.clip(x, 0, 255) / np.float32(255.0)) ** g[:, None, None]
    out = x * gain[:, None, None]
    if offset is not None:
        out = out + offset[:, None, None]
    out = np.clip(out, 0, 255).astype(np.float32, copy=False)
    flip = rng.random(len(x)) < 0.5
    out[flip] = out[flip, :, ::-1]
    return out


def group_balanced_accuracy(y: np.ndarray, p_good: np.ndarray, groups: np.ndarray | None) -> float:
    """Balanced accuracy of ``p_good`` against ``y`` (N,): over all patches with ``groups``
    None, else the mean over the groups (e.g. validation courses, (N,) ids) of each group's
    balanced accuracy (a group with one class contributes that class's recall), so that a model
    failing on one course cannot hide behind a large other one."""
    if groups is None:
        return classification_metrics(y, p_good)["balanced_accuracy"]
    g = np.asarray(groups)
    if g.shape != np.shape(y):
        raise InputError(f"groups must have shape {np.shape(y)}, got {g.shape}")
    return float(np.mean([classification_metrics(y[g == k], p_good[g == k])["balanced_accuracy"]
                          for k in np.unique(g)]))


def _train_member(x: np.ndarray, y: np.ndarray, xv, yv, groups, cfg: CNNConfig, member: int):
    """Train one network (member ``member`` of the ensemble; member 0 is seeded by ``cfg.seed``
    alone). Returns (state, losses, val accuracies, val balanced accuracies, kept epoch)."""
    torch = _torch()
    rng = as_generator(cfg.seed) if member == 0 else np.random.default_rng([cfg.seed, member])
    x, y = oversample(x, y, rng, cfg.oversample_noise)
    losses, accs, bals = [], [], []
    best = (-np.inf, None, 0)
    with torch.random.fork_rng():
        torch.manual_seed(cfg.seed + 100_003 * member)
        net = _build(cfg)
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        steps = cfg.epochs * int(np.ceil(len(x) / cfg.batch_size))
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(steps, 1)) if cfg.cosine_lr else None
        lossf = torch.nn.CrossEntropyLoss(label_smoothing=cfg.label_smoothing)
        yt = torch.from_numpy(y.astype(np.int64))
        what = f"CNN training ({len(x)} patches" + (f", member {member + 1}/{cfg.members})" if cfg.members > 1 else ")")
        progress = ProgressLog(logging.getLogger(__name__), what, max(cfg.epochs, 1), unit="epochs")
        single = replace(cfg, members=1)
        for epoch in range(cfg.epochs):
            net.train()
            order = rng.permutation(len(x))
            total = 0.0
            for i in range(0, len(x), cfg.batch_size):
                b = order[i:i + cfg.batch_size]
                if len(b) < 2:
                    continue
                xb = augment_batch(x[b], rng, cfg.gain_jitter, offset_jitter=cfg.offset_jitter,
                                   gamma_jitter=cfg.gamma_jitter) if cfg.augment else x[b]
                opt.zero_grad()
                loss = lossf(net(torch.from_numpy((xb - 128.0) / 64.0)[:, None]), yt[b])
                loss.backward()
                opt.step()
                if sched is not None:
                    sched.step()
                total += float(loss.detach()) * len(b)
            losses.append(total / len(x))
            state = {k: v.detach().numpy().copy() for k, v in net.state_dict().items()}
            if xv is not None:
                p = TrainedCNN(single, state, x.shape[1:], (), ()).predict_proba(xv)
                accs.append(classification_metrics(yv, p)["accuracy"])
                bals.append(group_balanced_accuracy(yv, p, groups))
                if cfg.keep_best and epoch + 1 >= cfg.min_epoch and bals[-1] > best[0]:
                    best = (bals[-1], state, epoch + 1)
            else:
                accs.append(float("nan"))
                bals.append(float("nan"))
            progress.update(epoch + 1, f"loss {losses[-1]:.4f}, validation accuracy {accs[-1]:.3f}, "
                                       f"balanced {bals[-1]:.3f}")
        progress.finish()
    if best[1] is not None:
        return best[1], losses, accs, bals, best[2]
    return state, losses, accs, bals, len(losses)


def train_cnn(x_train: np.ndarray, y_train: np.ndarray, x_val: np.ndarray | None = None,
              y_val: np.ndarray | None = None, config: CNNConfig | None = None, *,
              val_groups: np.ndarray | None = None) -> TrainedCNN:
    """Train the CNN on patches ``x_train`` (N, h, w) grey levels with labels ``y_train`` (N,)
    bool (True = good), validating on ``x_val``/``y_val`` each epoch if given; with
    ``val_groups`` ((N_val,) ids, e.g. the validation course of each patch) the early-stopping
    score is the mean of the groups' balanced accuracies (:func:`group_balanced_accuracy`).
    ``config.members`` > 1 trains that many networks (an ensemble; the curves are their mean).
    One thread."""
    torch = _torch()
    cfg = config or CNNConfig()
    x = _patches(x_train, "x_train")
    y = _labels(y_train, len(x), "y_train")
    if len(x) < 2:
        raise InputError(f"x_train needs at least 2 patches, got {len(x)}")
    xv = yv = None
    if x_val is not None:
        xv = _patches(x_val, "x_val")
        yv = _labels(y_val, len(xv), "y_val")
        if xv.shape[1:] != x.shape[1:]:
            raise InputError(f"x_val patches {xv.shape[1:]} differ from x_train's {x.shape[1:]}")
        if val_groups is not None and np.shape(val_groups) != (len(xv),):
            raise InputError(f"val_groups must have shape ({len(xv)},), got {np.shape(val_groups)}")
    elif val_groups is not None:
        raise InputError("val_groups needs x_val and y_val")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        runs = [_train_member(x, y, xv, yv, val_groups, cfg, m) for m in range(cfg.members)]
    finally:
        torch.set_num_threads(threads)
    mean = [tuple(float(v) for v in np.mean([r[j] for r in runs], axis=0)) for j in (1, 2, 3)]
    return TrainedCNN(cfg, runs[0][0], tuple(x.shape[1:]), mean[0], mean[1], val_balanced_accuracy=mean[2],
                      kept_epoch=runs[0][4], members=tuple(r[0] for r in runs[1:]),
                      member_kept_epochs=tuple(r[4] for r in runs))


def classification_metrics(y_true: np.ndarray, p_good: np.ndarray) -> dict[str, float]:
    """accuracy, balanced_accuracy, roc_auc (NaN with one class) and the confusion counts
    tp, fn, fp, tn (positive = good) of probabilities ``p_good`` (N,) against ``y_true`` (N,)."""
    y = np.asarray(y_true, bool)
    p = np.asarray(p_good, float)
    if p.shape != y.shape or not np.isfinite(p).all():
        raise InputError(f"p_good must be finite with shape {y.shape}, got {p.shape}")
    pred = p >= 0.5
    tp, fn = int((pred & y).sum()), int((~pred & y).sum())
    fp, tn = int((pred & ~y).sum()), int((~pred & ~y).sum())
    tpr = tp / (tp + fn) if tp + fn else np.nan
    tnr = tn / (tn + fp) if tn + fp else np.nan
    npos, nneg = int(y.sum()), int((~y).sum())
    if npos and nneg:
        from scipy.stats import rankdata

        r = rankdata(p)
        auc = (r[y].sum() - npos * (npos + 1) / 2) / (npos * nneg)
    else:
        auc = np.nan
    return {"accuracy": float((pred == y).mean()) if len(y) else np.nan,
            "balanced_accuracy": float(np.nanmean([tpr, tnr])), "roc_auc": float(auc),
            "tp": tp, "fn": fn, "fp": fp, "tn": tn}
