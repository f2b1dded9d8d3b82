"""The VO-failure pipeline, part 3: labelled patches of distant places, their labels and the
split of the road into train, validation and test places.

Follows ``predicting-vo-failure-offroad`` (Sec. III):

- :func:`cut_patches` samples the true pose every ``sample_m``, back-projects the vehicle's
  position into the left images ``back_step_m`` apart up to ``back_max_m`` back, cuts a
  ``patch_hw`` patch centred there (the paper's 100 x 600 px on 800 x 600 images scaled to our
  320 x 240, read as rows x cols: a band of ground around the future position), and labels it
  good when the VO error at the later time is below the label's threshold.
- Labels (:func:`label_errors`): ``local`` (default, a stated departure) is
  :func:`~focalnav.systems.vofail.restarts.windowed_errors`, the error of a VO started from
  the truth and run over the ``local_window_m`` (5 m) of driving that ends ``local_lead_m``
  (2.5 m) before the place -- while the camera was tracking the ground around it -- composed
  of the VO's own frame-to-frame motion, good below ``local_good_m`` (0.5 m);
  ``since-restart`` is the paper's, the error since the last restart, good below ``good_m``
  (1 m). Our feature VO drifts gradually instead of failing
  outright like DSO, so its error since a restart depends mostly on how far it has come since
  then, not on the place.
- :func:`split_by_place` puts whole blocks of road (by the patch's target position) into
  train, validation and test, so no place is in two splits (optionally dealt per region, with
  a guard band around held-out blocks).

Frames: world (x forward along the route, z up), camera (x right, y down, z forward), metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import InputError
from focalnav.core.rng import as_generator
from focalnav.systems.vofail.drive import DriveLog, VOFailConfig
from focalnav.systems.vofail.restarts import VORun, windowed_errors


def project_points(points_world: np.ndarray, cam2world: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection.

    Parameters
    ----------
    points_world : ndarray (N, 3), m, world frame
    cam2world : ndarray (4, 4), camera pose (camera x right, y down, z forward)
    K : ndarray (3, 3), intrinsics (px)

    Returns
    -------
    uv : ndarray (N, 2), (col, row) px (NaN behind the camera); depth : ndarray (N,), z (m)
    """
    p = check_real_array(points_world, "points_world", ndim=2).astype(float)
    m = check_real_array(cam2world, "cam2world", shape=(4, 4)).astype(float)
    k = check_real_array(K, "K", shape=(3, 3)).astype(float)
    if p.shape[1] != 3:
        raise InputError(f"points_world must have shape (N, 3), got {p.shape}")
    pc = (p - m[:3, 3]) @ m[:3, :3]
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (pc @ k.T)[:, :2] / z[:, None]
    uv[z <= 1e-6] = np.nan
    return uv, z


@dataclass(frozen=True)
class PatchSet:
    """Labelled patches.

    Attributes
    ----------
    patches : ndarray (P, h, w), uint8, grey patches centred on the back-projected position
    uv : ndarray (P, 2), (col, row) px of the centre in the source image
    source_frame, target_frame : ndarray (P,), int, the earlier image and the later frame
    target_path_m : ndarray (P,), distance along the route of the later position (m)
    back_m : ndarray (P,), how far back the source image was (m)
    error_m : ndarray (P,), VO error at the later time (m)
    good : ndarray (P,), bool, error_m < good_m
    sub_id : ndarray (P,), int, sub-trajectory of the later time
    region : tuple of P str, ground region at the later position
    """

    patches: np.ndarray
    uv: np.ndarray
    source_frame: np.ndarray
    target_frame: np.ndarray
    target_path_m: np.ndarray
    back_m: np.ndarray
    error_m: np.ndarray
    good: np.ndarray
    sub_id: np.ndarray
    region: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.good)


def cut_patch(image: np.ndarray, center_uv: np.ndarray, h: int, w: int) -> np.ndarray:
    """(h, w) patch of ``image`` (H, W) centred on (col, row) ``center_uv``, edge-padded."""
    img = np.asarray(image)
    if img.ndim != 2:
        raise InputError(f"cut_patch needs a 2-D image, got shape {img.shape}")
    r0 = int(np.floor(center_uv[1] - (h - 1) / 2 + 0.5))
    c0 = int(np.floor(center_uv[0] - (w - 1) / 2 + 0.5))
    rows = np.clip(np.arange(r0, r0 + h), 0, img.shape[0] - 1)
    cols = np.clip(np.arange(c0, c0 + w), 0, img.shape[1] - 1)
    return img[np.ix_(rows, cols)]


def cut_patches(log: DriveLog, errors_m: np.ndarray, sub_id: np.ndarray, config: VOFailConfig | None = None, *,
                good_m: float | None = None) -> PatchSet:
    """Back-project true later positions into earlier left images and cut labelled patches.

    Parameters
    ----------
    log : DriveLog
    errors_m : ndarray (N,), VO error per frame (m), NaN where undefined (no patch is cut for
        such a target); sub_id : ndarray (N,), int
    good_m : float, a patch is good when the error at its target is below this (m);
        default ``config.label_good_m``
    """
    c = config or VOFailConfig()
    n = len(log.times_s)
    err = np.asarray(errors_m, float)
    if err.shape != (n,) or np.isinf(err).any():
        raise InputError(f"errors_m must be ({n},) finite or NaN values, got shape {err.shape}")
    thr = c.label_good_m if good_m is None else float(good_m)
    if not thr > 0:
        raise InputError(f"good_m must be > 0, got {good_m}")
    sub = np.asarray(sub_id)
    if sub.shape != (n,):
        raise InputError(f"sub_id must have shape ({n},), got {sub.shape}")
    path = log.path_m
    K = log.K
    H, W = log.left.shape[1:]
    samples = np.arange(0.0, path[-1] + 1e-9, c.sample_m)
    backs = np.arange(1, int(np.floor(c.back_max_m / c.back_step_m + 1e-9)) + 1) * c.back_step_m
    ground = np.column_stack([np.interp(samples, path, log.body_xyz[:, i]) for i in range(3)])
    target = np.clip(np.searchsorted(path, samples - 1e-9), 0, n - 1)
    out: dict[str, list] = {k: [] for k in ("patches", "uv", "src", "tgt", "s", "back")}
    for j, s in enumerate(samples):
        if np.isnan(err[target[j]]):
            continue
        src_s = s - backs
        ok = src_s >= 0
        src = np.clip(np.searchsorted(path, src_s[ok] - 1e-9), 0, n - 1)
        for b, k in zip(backs[ok], src, strict=True):
            uv, z = project_points(ground[j:j + 1], log.cam2world[k], K)
            u, v = uv[0]
            if not (z[0] > 0.1 and 0 <= u <= W - 1 and 0 <= v <= H - 1):
                continue
            out["patches"].append(cut_patch(log.left[k], uv[0], c.patch_h, c.patch_w))
            out["uv"].append(uv[0])
            out["src"].append(k)
            out["tgt"].append(target[j])
            out["s"].append(s)
            out["back"].append(b)
    tgt = np.array(out["tgt"], int)
    e = err[tgt]
    return PatchSet(np.array(out["patches"], np.uint8).reshape(-1, c.patch_h, c.patch_w),
                    np.array(out["uv"], float).reshape(-1, 2), np.array(out["src"], int), tgt,
                    np.array(out["s"], float), np.array(out["back"], float), e, e < thr,
                    sub[tgt].astype(int), tuple(log.regions[t] for t in tgt))


def split_by_place(target_path_m: np.ndarray, *, block_m: float = 20.0,
                   fractions: tuple[float, float, float] = (0.6, 0.2, 0.2),
                   rng: np.random.Generator | int | None = 0, strata: np.ndarray | None = None,
                   guard_m: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Train/validation/test indices by road block: each ``block_m`` block of target positions
    goes whole into one split, so no place is in two splits. A last block spanning less than
    half a block (e.g. only the route's final sample) is merged into the one before it, so that
    no stratum's held-out place is a stub.

    Without ``strata`` the blocks are shuffled with ``rng`` and dealt by ``fractions``. With
    ``strata`` (P,) labels (e.g. the ground region of each patch) each block takes its most
    common label and the blocks of each stratum are shuffled and dealt separately: at least
    one block to test and (from three blocks on) one to validation where the stratum has them,
    so every split sees every kind of place. ``guard_m`` drops training and validation patches
    whose target is within that distance of a block of another split that is a test block (or,
    for training, a validation block): patches seen from afar show the ground a few metres
    either side of their target.

    Returns
    -------
    train, val, test : ndarray of int indices into ``target_path_m`` (P,)
    """
    s = check_real_array(target_path_m, "target_path_m", ndim=1).astype(float)
    f = np.asarray(fractions, float)
    if f.shape != (3,) or (f < 0).any() or not np.isclose(f.sum(), 1.0):
        raise InputError(f"fractions must be 3 non-negative numbers summing to 1, got {fractions}")
    if not block_m > 0:
        raise InputError(f"block_m must be > 0, got {block_m}")
    if not guard_m >= 0:
        raise InputError(f"guard_m must be >= 0, got {guard_m}")
    gen = as_generator(rng)
    block = np.floor(s / block_m).astype(int)
    if len(s) and block.max() > block.min() and s.max() - block.max() * block_m < block_m / 2:
        block[block == block.max()] -= 1  # a trailing stub (e.g. the route's last sample) joins its neighbour
    blocks = np.unique(block)
    split_of: dict[int, int] = {}
    if strata is None:
        order = gen.permutation(blocks)
        cuts = np.round(np.cumsum(f)[:2] * len(order)).astype(int)
        for i, part in enumerate(np.split(order, cuts)):
            split_of.update((int(b), i) for b in part)
    else:
        lab = np.asarray(strata)
        if lab.shape != s.shape:
            raise InputError(f"strata must have shape {s.shape}, got {lab.shape}")
        major = {}
        for b in blocks:
            vals, counts = np.unique(lab[block == b], return_counts=True)
            major[int(b)] = vals[np.argmax(counts)]
        for name in sorted(set(major.values()), key=str):
            mine = gen.permutation([b for b in major if major[b] == name])
            n = len(mine)
            n_test = max(1, round(float(f[2]) * n)) if f[2] > 0 else 0
            n_val = max(1 if n >= 3 else 0, round(float(f[1]) * n)) if f[1] > 0 else 0
            n_test, n_val = min(n_test, n), min(n_val, max(n - n_test, 0))
            for i, b in enumerate(mine):
                split_of[int(b)] = 2 if i < n_test else (1 if i < n_test + n_val else 0)
    which = np.array([split_of[int(b)] for b in block], int)
    if guard_m > 0:
        keep = np.ones(len(s), bool)
        for b, sp in split_of.items():
            if sp == 0:
                continue
            lo, hi = b * block_m, (b + 1) * block_m
            near = ((s >= lo - guard_m) & (s < lo)) | ((s >= hi) & (s < hi + guard_m))
            keep &= ~(near & (which < sp))  # train loses patches near val and test, val near test
        which = np.where(keep, which, -1)
    return tuple(np.flatnonzero(which == i) for i in range(3))  # type: ignore[return-value]


def lead_errors(errors_m: np.ndarray, path_m: np.ndarray, lead_m: float) -> np.ndarray:
    """Per-frame errors (N,) taken from the frame ``lead_m`` of driving earlier: at frame k the
    value of the last frame j with ``path_m[j] <= path_m[k] - lead_m`` (NaN where there is none).

    With :func:`windowed_errors` over ``w`` this labels a place by the VO error accumulated
    while the vehicle drove from ``lead_m + w`` to ``lead_m`` before it, i.e. while the camera
    was tracking the ground around the place (it tracks ground ~2.5-10 m ahead)."""
    e = np.asarray(errors_m, float)
    if e.ndim != 1 or np.isinf(e).any():
        raise InputError(f"errors_m must be (N,) finite or NaN values, got shape {e.shape}")
    s = check_real_array(path_m, "path_m", shape=e.shape).astype(float)
    if not lead_m >= 0:
        raise InputError(f"lead_m must be >= 0, got {lead_m}")
    if len(s) and (np.diff(s) < 0).any():
        raise InputError("path_m must be non-decreasing")
    j = np.searchsorted(s, s - lead_m + 1e-9, side="right") - 1
    out = np.full(len(e), np.nan)
    ok = j >= 0
    out[ok] = e[j[ok]]
    return out


def label_definition(label: str, config: VOFailConfig | None = None) -> str:
    """The label ``label`` (``since-restart`` or ``local``) in words, as a model file records it."""
    c = config or VOFailConfig()
    if label == "since-restart":
        return (f"good = VO position error since the last restart < {c.good_m:g} m at the place (the paper's label;"
                f" VO restarted from the truth at {c.threshold_m:g} m error)")
    if label == "local":
        return (f"good = VO position error accumulated over the {c.local_window_m:g} m driven up to"
                f" {c.local_lead_m:g} m before the place < {c.local_good_m:g} m (local-window label)")
    raise InputError(f"label must be 'since-restart' or 'local', got {label!r}")


def training_info(log: DriveLog, patches: np.ndarray, label: str, config: VOFailConfig | None = None, *,
                  courses: tuple[int, ...] = (), profile: str = "unknown"):
    """The :class:`~focalnav.learn.vofail_cnn.ModelInfo` of a model trained on ``patches``
    (P, h, w) cut from drives like ``log`` (image size and camera taken from it)."""
    from focalnav.learn.vofail_cnn import ModelInfo, summarise_patches

    c = config or VOFailConfig()
    cam = log.cam2world[0]
    # pitch of the optical axis (camera +z) below the horizon; height of the camera over the ground
    pitch = float(np.degrees(np.arcsin(np.clip(-cam[2, 2], -1, 1))))
    height = float(cam[2, 3] - log.body_xyz[0, 2])
    return ModelInfo(label=label, label_definition=label_definition(label, c),
                     image_hw=(int(log.left.shape[1]), int(log.left.shape[2])),
                     camera={"f_px": float(log.focal_px), "pp_px": [float(v) for v in log.principal_point],
                             "height_m": round(height, 4), "pitch_deg": round(pitch, 3),
                             "baseline_m": float(log.baseline_m)},
                     training_courses=tuple(int(v) for v in courses), profile=str(profile),
                     data_summary=summarise_patches(patches))


def label_errors(log: DriveLog, run: VORun, config: VOFailConfig | None = None) -> np.ndarray:
    """The per-frame error (N,) m the patch labels use. ``label="local"``: the
    :func:`windowed_errors` over ``local_window_m`` ending ``local_lead_m`` before the frame
    (:func:`lead_errors`); ``since-restart``: the error since the last restart at the frame."""
    c = config or VOFailConfig()
    if c.label == "since-restart":
        return run.restarts.errors_m
    w = windowed_errors(run.raw_cam2world, log.cam2world, log.path_m, c.local_window_m, run.restarted)
    return lead_errors(w, log.path_m, c.local_lead_m)


__all__ = ["PatchSet", "cut_patch", "cut_patches", "label_definition", "label_errors", "lead_errors", "project_points",
           "split_by_place", "training_info"]
