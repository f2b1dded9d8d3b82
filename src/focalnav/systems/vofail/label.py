"""Label patches of a user's own VO run (``focalnav vofail label``): a VO trajectory (e.g. DSO
output), its reference (ground truth) and the camera images, in place of our simulated drives.

Association: every image's timestamp is its file name's stem read as a number (TUM
``1305031102.175304.png``; KITTI ``000042.png`` is pose 42, the timestamp
:func:`~focalnav.core.trajectory.read_poses` gives KITTI pose k), or for a recording given as
a source spec (``euroc:DIR``, ``tum:DIR``, ``video:clip.mp4``, ...) its frames' own times; images, VO poses and
reference poses are paired by nearest stamp within ``max_dt`` (evo's rule,
:func:`~focalnav.core.trajectory.associate`). With ``align="sim3"`` (default; a monocular VO
such as DSO has no metric scale) the whole VO trajectory is first fitted to the reference by
Umeyama with scale; ``"none"`` takes it as it is.

Labels of frame k (positions in metres, distance along the reference path):

- ``since-restart`` (the paper's): the VO, re-anchored to the reference pose at the last
  restart r (``T_ref(r) T_vo(r)^-1 T_vo(k)``), is ``e(k) = |p(k) - p_ref(k)|`` off; it is
  restarted at the first frame where e exceeds ``restart_m`` (5 m). Good when e < ``good_m`` (1 m).
- ``local``: the VO re-anchored at the last frame j at least ``window_m`` (5 m) of driving
  before k; good when that error < ``local_good_m`` (0.5 m). NaN (and not good) where the run
  has not yet driven ``window_m``.

Patches: without the camera's intrinsics and mounting the paper's back-projection of a later
position cannot be done, so each image gives one patch of ``patch_hw`` centred at
``row_fraction`` of its height (the ground about ``lead_m`` ahead for a forward camera), labelled
by the errors at the first frame ``lead_m`` of driving later (``lead_m`` = 0: the image's own
frame). Images without such a later frame get no patch.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.trajectory import FORMATS, associate, poses_se3, read_poses, umeyama

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".pgm", ".ppm", ".bmp", ".tif", ".tiff", ".npy")


@dataclass(frozen=True)
class OwnRunLabels:
    """Labelled patches of a user's VO run.

    Attributes
    ----------
    patches : ndarray (P, h, w), uint8 grey
    image_names : tuple of P str, the image file of each patch
    stamp_s : ndarray (P,), the image timestamps (s)
    target_stamp_s : ndarray (P,), the stamp of the frame the label is taken at (s)
    error_since_restart_m, error_local_m : ndarray (P,), m (local: NaN where undefined)
    good_since_restart, good_local : ndarray (P,), bool
    restarts : int, restarts of the since-restart VO over the whole run
    warnings : tuple of str (unmatched images, an empty class, undefined local labels)
    """

    patches: np.ndarray
    image_names: tuple[str, ...]
    stamp_s: np.ndarray
    target_stamp_s: np.ndarray
    error_since_restart_m: np.ndarray
    error_local_m: np.ndarray
    good_since_restart: np.ndarray
    good_local: np.ndarray
    restarts: int
    warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.patches)

    def summary(self) -> dict:
        """Counts and class balance of both labels (JSON-ready)."""
        def balance(good: np.ndarray, defined: np.ndarray) -> dict:
            n = int(defined.sum())
            g = int((good & defined).sum())
            return {"n": n, "good": g, "poor": n - g, "good_fraction": round(g / n, 4) if n else None}
        ok = np.isfinite(self.error_local_m)
        return {"patches": len(self), "restarts": self.restarts,
                "since_restart": balance(self.good_since_restart, np.ones(len(self), bool)),
                "local": balance(self.good_local, ok), "warnings": list(self.warnings)}


def _stamp(path: Path) -> float:
    try:
        return float(path.stem)
    except ValueError:
        raise InputError(f"{path}: image file names must be their timestamps (e.g. 1305031102.175304.png,"
                         " or 000042.png for KITTI pose 42)") from None


def reanchored_errors(ref_se3: np.ndarray, vo_se3: np.ndarray, anchor: np.ndarray) -> np.ndarray:
    """|position of the VO re-anchored at frame anchor[k] - reference position| at each frame k:
    ``T_ref(a) T_vo(a)^-1 T_vo(k)`` vs ``T_ref(k)``. ``ref_se3``, ``vo_se3`` (N, 4, 4);
    ``anchor`` (N,) int, < 0 gives NaN."""
    a = np.asarray(anchor, int)
    out = np.full(len(a), np.nan)
    ok = a >= 0
    rel = np.linalg.inv(vo_se3[a[ok]]) @ vo_se3[ok]
    p = (ref_se3[a[ok]] @ rel)[:, :3, 3]
    out[ok] = np.linalg.norm(p - ref_se3[ok][:, :3, 3], axis=1)
    return out


def since_restart_errors(ref_se3: np.ndarray, vo_se3: np.ndarray, restart_m: float) -> tuple[np.ndarray, int]:
    """(errors (N,) m, restarts): the VO re-anchored at frame 0 and again at every frame where
    its error exceeds ``restart_m``."""
    n = len(ref_se3)
    err = np.zeros(n)
    anchor, restarts = 0, 0
    for k in range(n):
        e = float(reanchored_errors(ref_se3[[anchor, k]], vo_se3[[anchor, k]], np.array([0, 0]))[1])
        if e > restart_m:
            anchor, restarts, e = k, restarts + 1, 0.0
        err[k] = e
    return err, restarts


def label_own_run(trajectory: str | Path, reference: str | Path, images: str | Path, *, fmt: str = "tum",
                  reference_fmt: str | None = None, max_dt: float = 0.02, align: str = "sim3",
                  restart_m: float = 5.0, good_m: float = 1.0, window_m: float = 5.0, local_good_m: float = 0.5,
                  lead_m: float = 5.0, patch_hw: tuple[int, int] = (16, 96), row_fraction: float = 0.75) -> OwnRunLabels:
    """Labelled patches of a user's VO run (module docstring). Files: ``trajectory`` (VO) and
    ``reference`` in ``fmt`` / ``reference_fmt`` (tum, kitti, euroc); ``images`` a folder (stamps
    from the file names), or a recording's source spec (``euroc:DIR``, ``tum:DIR``,
    ``kitti:DIR:00``, ``video:clip.mp4``, ``bag:run.bag:/camera``; :mod:`focalnav.io`) whose own
    frame times are the stamps, read one frame at a time."""
    from focalnav.core.imageio import load_image

    rfmt = reference_fmt or fmt
    for f in (fmt, rfmt):
        if f not in FORMATS:
            raise InputError(f"unknown trajectory format {f!r} (known: {', '.join(FORMATS)})")
    if align not in ("sim3", "none"):
        raise InputError(f"align must be 'sim3' or 'none', got {align!r}")
    for name, v in (("restart_m", restart_m), ("good_m", good_m), ("window_m", window_m),
                    ("local_good_m", local_good_m)):
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a number > 0 m, got {v!r}")
    if not (np.isfinite(lead_m) and lead_m >= 0):
        raise InputError(f"lead_m must be a number >= 0 m, got {lead_m!r}")
    if not 0 <= row_fraction <= 1:
        raise InputError(f"row_fraction must be in [0, 1], got {row_fraction!r}")
    h, w = (int(v) for v in patch_hw)
    if h < 4 or w < 4:
        raise InputError(f"patch must be at least 4 x 4 px, got {h} x {w}")
    def cut(img: np.ndarray, what: object) -> np.ndarray:
        if img.shape[0] < h or img.shape[1] < w:
            raise InputError(f"{what}: image of {img.shape[0]} x {img.shape[1]} px is smaller than a patch"
                             f" of {h} x {w} px")
        r0 = int(np.clip(round(row_fraction * img.shape[0] - h / 2), 0, img.shape[0] - h))
        c0 = (img.shape[1] - w) // 2
        return np.clip(np.rint(img[r0:r0 + h, c0:c0 + w]), 0, 255).astype(np.uint8)

    from focalnav.io import has_frame_times, is_source_spec, iter_images, parse_source

    frames = None
    if has_frame_times(images):  # a recording (euroc:, tum:, kitti:, video:, bag:): its own frame times
        frames = iter_images(images)  # opened (a bad spec named) now, decoded one frame at a time below
        folder = Path(images)
    else:
        folder = parse_source(images).path if is_source_spec(images) else Path(images)  # images:DIR
        if not folder.is_dir():
            raise InputError(f"images folder {folder} does not exist or is not a folder")
        files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise InputError(f"images folder {folder} holds no images ({', '.join(IMAGE_SUFFIXES)})")
        files = sorted(files, key=_stamp)  # by time, not by name ("10.0.png" sorts before "2.0.png")
        stamps = np.array([_stamp(p) for p in files])
        if len(np.unique(stamps)) != len(stamps):
            raise InputError(f"images folder {folder}: two image files have the same timestamp")
    vo, ref = read_poses(trajectory, fmt), read_poses(reference, rfmt)
    warnings = [*vo.warnings, *ref.warnings]
    ri, vi = associate(ref, vo, max_dt=max_dt)
    order = np.argsort(ref.timestamps[ri], kind="stable")
    ri, vi = ri[order], vi[order]
    if len(ri) < 2:
        raise InputError(f"only {len(ri)} pose(s) of {trajectory} match {reference} within {max_dt} s")
    t = ref.timestamps[ri]
    ref_se3 = poses_se3(ref.positions_xyz[ri], ref.quat_wxyz[ri])
    vo_p = vo.positions_xyz[vi]
    if align == "sim3":
        r, tr, c = umeyama(vo_p, ref.positions_xyz[ri], with_scale=True)
        vo_se3 = poses_se3(vo_p, vo.quat_wxyz[vi])
        vo_se3[:, :3, :3] = r @ vo_se3[:, :3, :3]
        vo_se3[:, :3, 3] = c * vo_p @ r.T + tr
    else:
        vo_se3 = poses_se3(vo_p, vo.quat_wxyz[vi])
    path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ref_se3[:, :3, 3], axis=0), axis=1))])
    e_restart, restarts = since_restart_errors(ref_se3, vo_se3, restart_m)
    back = np.searchsorted(path, path - window_m + 1e-12, side="right") - 1
    back[path < window_m - 1e-12] = -1
    e_local = reanchored_errors(ref_se3, vo_se3, back)
    if frames is not None:  # every frame's patch (small) is cut as it is read; the images are not kept
        stamp_list, names, cuts = [], [], []
        for frame in frames:
            cuts.append(cut(frame.image, frame.name))
            stamp_list.append(frame.t_s)
            names.append(frame.name)
        if not cuts:
            raise InputError(f"{images}: the recording holds no image frames")
        stamps = np.array(stamp_list)
        order = np.argsort(stamps, kind="stable")
        stamps, cuts = stamps[order], [cuts[i] for i in order]
        files = [Path(names[i]) for i in order]
        if len(np.unique(stamps)) != len(stamps):
            raise InputError(f"{images}: two frames of the recording have the same timestamp")
    # images -> nearest associated frame; the label comes from lead_m of driving later
    j = np.clip(np.searchsorted(t, stamps), 1, len(t) - 1)
    near = np.where(np.abs(t[j - 1] - stamps) <= np.abs(t[j] - stamps), j - 1, j)
    matched = np.abs(t[near] - stamps) <= max_dt
    if (~matched).any():
        warnings.append(f"{int((~matched).sum())} of {len(files)} images have no pose within {max_dt} s"
                        f" (first: {files[int(np.flatnonzero(~matched)[0])].name}); they get no patch")
    target = np.searchsorted(path, path[near] + lead_m - 1e-12, side="left")
    has_target = matched & (target < len(t))
    if (matched & ~has_target).any():
        warnings.append(f"{int((matched & ~has_target).sum())} images lie less than {lead_m:g} m before the end of"
                        " the run; they get no patch")
    keep = np.flatnonzero(has_target)
    if len(keep) == 0:
        raise InputError(f"no image of {folder} has a pose within {max_dt} s and {lead_m:g} m of driving after it")
    patches = np.empty((len(keep), h, w), np.uint8)
    for i, k in enumerate(keep):
        patches[i] = cuts[k] if frames is not None else cut(load_image(files[k]), files[k])
    tk = target[keep]
    er, el = e_restart[tk], e_local[tk]
    good_r, good_l = er < good_m, np.isfinite(el) & (el < local_good_m)
    if np.isnan(el).any():
        warnings.append(f"{int(np.isnan(el).sum())} patches have no local label (less than {window_m:g} m driven"
                        " before their target); good_local is False there")
    for name, g, defined in (("since-restart", good_r, np.ones(len(keep), bool)), ("local", good_l, np.isfinite(el))):
        if defined.any() and (g[defined].all() or not g[defined].any()):
            warnings.append(f"the {name} label is one class only ({'good' if g[defined].any() else 'poor'}) on"
                            " this run: the patches cannot train or test a classifier alone")
    return OwnRunLabels(patches, tuple(files[k].name for k in keep), stamps[keep], t[tk], er, el, good_r, good_l,
                        restarts, tuple(warnings))


def write_own_run_labels(labels: OwnRunLabels, out: str | Path, *, overwrite: bool = False,
                         settings: dict | None = None) -> tuple[Path, Path]:
    """Write ``<out>.npz`` (patches and labels) and ``<out>.json`` (summary and ``settings``)
    atomically; an existing file is refused unless ``overwrite``. ``out`` without suffix (a
    ``.npz`` suffix is dropped)."""
    from focalnav.core.output import Outputs

    base = Path(out)
    if base.suffix.lower() == ".npz":
        base = base.with_suffix("")
    npz, js = base.with_name(base.name + ".npz"), base.with_name(base.name + ".json")
    arrays = {"patches": labels.patches, "image_names": np.array(labels.image_names, dtype=str),
              "stamp_s": labels.stamp_s, "target_stamp_s": labels.target_stamp_s,
              "error_since_restart_m": labels.error_since_restart_m, "error_local_m": labels.error_local_m,
              "good_since_restart": labels.good_since_restart, "good_local": labels.good_local}
    with Outputs(files=[npz, js], overwrite=overwrite) as outputs:
        outputs.write_npz(npz, arrays)
        outputs.write_json(js, {**labels.summary(), "settings": settings or {}})
    return npz, js


__all__ = ["IMAGE_SUFFIXES", "OwnRunLabels", "label_own_run", "reanchored_errors", "since_restart_errors",
           "write_own_run_labels"]
