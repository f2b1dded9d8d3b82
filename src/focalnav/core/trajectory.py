"""Trajectories: TUM/KITTI/EuRoC files, Umeyama alignment, and track-error metrics.

A :class:`Trajectory` is timestamps, positions and (optionally) orientations. The metrics are
the ones the odometry paper reports (track length difference %, mean absolute error, end-point
distance in m and % of the track length) plus RMSE of the absolute position error (evo's APE
translation) and a KITTI-style segment drift.

File formats (the conventions evo uses, reimplemented here; evo itself is GPL and is never
imported by the package):

- TUM: ``timestamp tx ty tz qx qy qz qw`` per line, space separated, ``#`` comments.
- KITTI: 12 numbers per line, the 3 x 4 row-major pose matrix; no timestamps (frame index).
- EuRoC: CSV ``timestamp[ns], px, py, pz, qw, qx, qy, qz, ...`` with a header line.

Alignment (:func:`umeyama`) finds rotation R, translation t and scale c minimising
``mean || dst - (c R src + t) ||^2`` (Umeyama 1991). A point set whose covariance has rank < 2
(all points on a line, or one point) leaves the rotation about that line undetermined: it
raises :class:`~focalnav.core.errors.InputError` naming the problem, and
:func:`align` with ``fallback=True`` then aligns the first positions only (translation) and
says so in its result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import InputError
from focalnav.core.geometry import matrix_from_quat_wxyz, quat_wxyz_from_matrix

FORMATS = ("tum", "kitti", "euroc")
ALIGNMENTS = ("none", "se3", "sim3")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A timed sequence of poses.

    Attributes
    ----------
    timestamps : ndarray of shape (N,), float64, s, strictly increasing
    positions_xyz : ndarray of shape (N, 3), float64, m
    quat_wxyz : ndarray of shape (N, 4), float64, unit quaternions (w, x, y, z); identity when
        the source has no orientation
    """

    timestamps: np.ndarray
    positions_xyz: np.ndarray
    quat_wxyz: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        t = check_real_array(self.timestamps, "timestamps", ndim=1).astype(np.float64)
        n = len(t)
        p = check_real_array(self.positions_xyz, "positions_xyz", shape=(n, 3)).astype(np.float64)
        if self.quat_wxyz is None:
            q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        else:
            q = check_real_array(self.quat_wxyz, "quat_wxyz", shape=(n, 4)).astype(np.float64)
            norms = np.linalg.norm(q, axis=1)
            if n and (norms < 1e-9).any():
                raise InputError("quat_wxyz: zero-length quaternion")
            # quaternions already unit to rounding are kept bit for bit, so that writing and
            # reading a trajectory file is exact; others are normalised
            off = np.abs(norms - 1.0) > 1e-12
            q[off] = q[off] / norms[off, None]
        if n > 1 and not (np.diff(t) > 0).all():
            k = int(np.flatnonzero(np.diff(t) <= 0)[0])
            raise InputError(f"timestamps must be strictly increasing (row {k + 1}: {t[k + 1]} after {t[k]})")
        for name, arr in (("timestamps", t), ("positions_xyz", p), ("quat_wxyz", q)):
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return len(self.timestamps)

    @property
    def length_m(self) -> float:
        """Path length: sum of the distances between consecutive positions (m)."""
        return path_length(self.positions_xyz)


def path_length(positions: np.ndarray) -> float:
    """Sum of the distances between consecutive rows of ``positions`` (N, D) (m)."""
    p = np.asarray(positions, float)
    if len(p) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


# ---------------------------------------------------------------------------- file I/O
def _rows(path: Path, what: str, delimiter: str | None, skip_header: bool) -> np.ndarray:
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"cannot read {what} file {path}: {exc.strerror or exc}") from None
    rows = []
    first = True
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        if skip_header and first and not (s[0].isdigit() or s[0] in "+-."):
            first = False
            continue
        first = False
        parts = s.split(delimiter) if delimiter else s.split()
        try:
            rows.append([float(x) for x in parts if x.strip() != ""])
        except ValueError:
            raise InputError(f"{path}:{lineno}: not a number in {what} line {s[:60]!r}") from None
    if not rows:
        raise InputError(f"{path}: no poses in the {what} file")
    return rows


def read_trajectory(path: str | Path, fmt: str = "tum") -> Trajectory:
    """Read a trajectory file in ``fmt`` (``tum``, ``kitti``, ``euroc``; see the module doc).

    KITTI files have no timestamps: pose k gets timestamp k (s).
    """
    path = Path(path)
    if fmt not in FORMATS:
        raise InputError(f"unknown trajectory format {fmt!r} (known: {', '.join(FORMATS)})")
    if fmt == "tum":
        rows = _rows(path, "TUM", None, False)
        bad = [i for i, r in enumerate(rows) if len(r) != 8]
        if bad:
            raise InputError(f"{path}: TUM lines need 8 numbers (t tx ty tz qx qy qz qw); "
                             f"pose {bad[0] + 1} has {len(rows[bad[0]])}")
        a = np.array(rows)
        return Trajectory(a[:, 0], a[:, 1:4], a[:, [7, 4, 5, 6]])
    if fmt == "kitti":
        rows = _rows(path, "KITTI", None, False)
        bad = [i for i, r in enumerate(rows) if len(r) != 12]
        if bad:
            raise InputError(f"{path}: KITTI lines need 12 numbers (3 x 4 pose); "
                             f"pose {bad[0] + 1} has {len(rows[bad[0]])}")
        m = np.array(rows).reshape(-1, 3, 4)
        quats = np.array([quat_wxyz_from_matrix(_orthonormal(r)) for r in m[:, :, :3]])
        return Trajectory(np.arange(len(m), dtype=float), m[:, :, 3], quats)
    rows = _rows(path, "EuRoC", ",", True)
    bad = [i for i, r in enumerate(rows) if len(r) < 8]
    if bad:
        raise InputError(f"{path}: EuRoC lines need at least 8 numbers (t[ns] px py pz qw qx qy qz); "
                         f"pose {bad[0] + 1} has {len(rows[bad[0]])}")
    a = np.array([r[:8] for r in rows])
    return Trajectory(a[:, 0] * 1e-9, a[:, 1:4], a[:, 4:8])


def _orthonormal(r: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(r)
    m = u @ vt
    if np.linalg.det(m) < 0:
        u[:, -1] *= -1
        m = u @ vt
    return m


def write_trajectory(path: str | Path, traj: Trajectory, fmt: str = "tum") -> Path:
    """Write ``traj`` to ``path`` in ``fmt`` (full float precision); returns the path."""
    path = Path(path)
    if fmt not in FORMATS:
        raise InputError(f"unknown trajectory format {fmt!r} (known: {', '.join(FORMATS)})")
    lines = []
    if fmt == "tum":
        lines.append("# timestamp tx ty tz qx qy qz qw")
        for t, p, q in zip(traj.timestamps, traj.positions_xyz, traj.quat_wxyz, strict=True):
            lines.append(" ".join(repr(float(v)) for v in (t, *p, q[1], q[2], q[3], q[0])))
    elif fmt == "kitti":
        for p, q in zip(traj.positions_xyz, traj.quat_wxyz, strict=True):
            m = np.hstack([matrix_from_quat_wxyz(q), p[:, None]])
            lines.append(" ".join(repr(float(v)) for v in m.ravel()))
    else:
        lines.append("#timestamp [ns],p_x [m],p_y [m],p_z [m],q_w [],q_x [],q_y [],q_z []")
        for t, p, q in zip(traj.timestamps, traj.positions_xyz, traj.quat_wxyz, strict=True):
            lines.append(",".join([str(round(float(t) * 1e9)), *(repr(float(v)) for v in (*p, *q))]))
    try:
        path.write_text("\n".join(lines) + "\n")
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


# ---------------------------------------------------------------------------- association
def associate(ref: Trajectory, est: Trajectory, *, max_dt: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Pair poses by timestamp: for each ``est`` pose the nearest ``ref`` pose within ``max_dt``
    seconds. Returns index arrays (ref_idx, est_idx) of equal length (each ref pose used once
    at most, ordered by est time). Raises when nothing matches."""
    if len(ref) == 0 or len(est) == 0:
        raise InputError("cannot associate an empty trajectory")
    rt = ref.timestamps
    j = np.clip(np.searchsorted(rt, est.timestamps), 1, len(rt) - 1) if len(rt) > 1 else np.zeros(len(est), int)
    if len(rt) > 1:
        left = rt[j - 1]
        right = rt[j]
        j = np.where(np.abs(est.timestamps - left) <= np.abs(right - est.timestamps), j - 1, j)
    ok = np.abs(rt[j] - est.timestamps) <= max_dt
    ei = np.flatnonzero(ok)
    ri = j[ok]
    _, first = np.unique(ri, return_index=True)
    first.sort()
    ri, ei = ri[first], ei[first]
    if len(ri) == 0:
        raise InputError(f"no timestamps of the two trajectories lie within {max_dt} s of each other "
                         f"(ref {rt[0]:.3f}..{rt[-1]:.3f} s, est {est.timestamps[0]:.3f}.."
                         f"{est.timestamps[-1]:.3f} s)")
    return ri, ei


def interpolate_positions(traj: Trajectory, times: np.ndarray) -> np.ndarray:
    """Positions (M, 3) linearly interpolated at ``times`` (clamped to the ends)."""
    t = np.asarray(times, float)
    return np.stack([np.interp(t, traj.timestamps, traj.positions_xyz[:, k]) for k in range(3)], axis=1)


# ---------------------------------------------------------------------------- alignment
@dataclass(frozen=True)
class Alignment:
    """A similarity transform ``dst ~ scale * rotation @ src + translation``.

    Attributes
    ----------
    rotation : ndarray (D, D); translation : ndarray (D,); scale : float
    method : str, ``none``, ``se3``, ``sim3`` or ``origin`` (the degenerate fallback)
    note : str, why the fallback was used (empty otherwise)
    """

    rotation: np.ndarray
    translation: np.ndarray
    scale: float
    method: str
    note: str = ""

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform points (N, D)."""
        return self.scale * np.asarray(points, float) @ self.rotation.T + self.translation


def umeyama(src: np.ndarray, dst: np.ndarray, *, with_scale: bool = True) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares similarity (Umeyama 1991) mapping ``src`` onto ``dst``.

    Parameters
    ----------
    src, dst : ndarray of shape (N, D), corresponding points (rows)
    with_scale : bool, estimate the scale (Sim(3)); else scale 1 (SE(3))

    Returns
    -------
    rotation (D, D), translation (D,), scale : minimising mean || dst - (c R src + t) ||^2

    Raises
    ------
    InputError
        Shapes differ, fewer than 2 points, or the points are degenerate (collinear: the
        cross-covariance has rank < D - 1, so the rotation is not determined).
    """
    x = check_real_array(src, "src", ndim=2).astype(float)
    y = check_real_array(dst, "dst", ndim=2).astype(float)
    if x.shape != y.shape:
        raise InputError(f"umeyama: src {x.shape} and dst {y.shape} differ in shape")
    n, d = x.shape
    if n < 2:
        raise InputError(f"umeyama needs at least 2 point pairs, got {n}")
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    var_x = float((xc ** 2).sum() / n)
    cov = yc.T @ xc / n
    u, sv, vt = np.linalg.svd(cov)
    tol = 1e-9 * max(1.0, float(sv[0]) if len(sv) else 0.0)
    if var_x <= 1e-18 or np.sum(sv > tol) < d - 1:
        raise InputError(f"umeyama: degenerate point set (rank {int(np.sum(sv > tol))} of {d}: the points "
                         f"are collinear or coincide, so the rotation is not determined); use "
                         f"--align none or a track with turns")
    s = np.eye(d)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s[-1, -1] = -1
    r = u @ s @ vt
    c = float(np.trace(np.diag(sv) @ s) / var_x) if with_scale else 1.0
    t = my - c * r @ mx
    return r, t, c


def align(ref: np.ndarray, est: np.ndarray, method: str = "se3", *, fallback: bool = True) -> Alignment:
    """Align estimated positions ``est`` (N, D) onto ``ref`` (N, D) by ``method`` (``none``,
    ``se3``, ``sim3``). With ``fallback``, a degenerate (straight-line) track is aligned by
    translating its first position onto the reference's (method ``origin``, with a note);
    without, the degenerate case raises InputError."""
    if method not in ALIGNMENTS:
        raise InputError(f"unknown alignment {method!r} (known: {', '.join(ALIGNMENTS)})")
    ref = np.asarray(ref, float)
    est = np.asarray(est, float)
    d = ref.shape[1]
    if method == "none":
        return Alignment(np.eye(d), np.zeros(d), 1.0, "none")
    try:
        r, t, c = umeyama(est, ref, with_scale=method == "sim3")
    except InputError as exc:
        if not fallback:
            raise
        return Alignment(np.eye(d), ref[0] - est[0], 1.0, "origin",
                         note=f"{exc}; fell back to aligning the first positions")
    return Alignment(r, t, c, method)


# ---------------------------------------------------------------------------- metrics
@dataclass(frozen=True)
class TrackErrors:
    """How an estimated track compares with a reference (the odometry paper's Tables 1-2).

    Attributes
    ----------
    ref_length_m, est_length_m : float, path lengths (m)
    length_diff_pct : float, 100 (est - ref) / ref (%; negative: the estimate is short)
    mean_abs_error_m : float, mean Euclidean position error (m)
    rmse_m : float, root mean square position error (m; evo's APE translation RMSE)
    max_error_m : float
    end_point_m : float, distance between the last positions (m)
    end_point_pct : float, ``end_point_m`` as % of the reference length
    segment_drift_pct : float, KITTI-style mean translation error over segments (% of segment
        length; NaN if the track is shorter than the shortest segment)
    n : int, poses compared
    alignment : Alignment
    """

    ref_length_m: float
    est_length_m: float
    length_diff_pct: float
    mean_abs_error_m: float
    rmse_m: float
    max_error_m: float
    end_point_m: float
    end_point_pct: float
    segment_drift_pct: float
    n: int
    alignment: Alignment

    def as_dict(self) -> dict[str, float | int | str]:
        out = {k: getattr(self, k) for k in ("ref_length_m", "est_length_m", "length_diff_pct",
                                              "mean_abs_error_m", "rmse_m", "max_error_m", "end_point_m",
                                              "end_point_pct", "segment_drift_pct", "n")}
        out["alignment"] = self.alignment.method
        if self.alignment.note:
            out["alignment_note"] = self.alignment.note
        return out


def segment_drift(ref: np.ndarray, est: np.ndarray, lengths: tuple[float, ...] = (100, 200, 300, 400, 500, 600, 700, 800),
                  *, step: int = 10) -> float:
    """KITTI-style translation drift (%): for start poses every ``step`` poses and each segment
    length L, the end-point error of ``est`` relative to its start, in the reference's frame
    of that start (positions only: the displacement difference), divided by L; averaged over
    all segments that fit. NaN when the track is shorter than the shortest length."""
    ref = np.asarray(ref, float)
    est = np.asarray(est, float)
    if len(ref) < 2:
        return math.nan
    dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ref, axis=0), axis=1))])
    errs = []
    for i in range(0, len(ref), step):
        for seg in lengths:
            j = int(np.searchsorted(dist, dist[i] + seg))
            if j >= len(ref):
                continue
            d_ref = ref[j] - ref[i]
            d_est = est[j] - est[i]
            errs.append(float(np.linalg.norm(d_est - d_ref)) / seg)
    return 100.0 * float(np.mean(errs)) if errs else math.nan


def track_errors(ref: np.ndarray, est: np.ndarray, *, align_method: str = "none",
                 ref_length_m: float | None = None, est_length_m: float | None = None,
                 segment_lengths: tuple[float, ...] = (100, 200, 300, 400, 500, 600, 700, 800)) -> TrackErrors:
    """Errors of positions ``est`` (N, D) against ``ref`` (N, D), row k of one paired with row
    k of the other (see :func:`associate`). Lengths default to the path lengths of the given
    rows (pass the lengths of full-rate tracks when the rows are a subsample)."""
    ref = check_real_array(ref, "reference positions", ndim=2).astype(float)
    est = check_real_array(est, "estimated positions", ndim=2).astype(float)
    if ref.shape != est.shape:
        raise InputError(f"reference {ref.shape} and estimate {est.shape} differ in shape")
    if len(ref) < 2:
        raise InputError(f"need at least 2 paired poses, got {len(ref)}")
    al = align(ref, est, align_method)
    e = al.apply(est)
    err = np.linalg.norm(e - ref, axis=1)
    lr = path_length(ref) if ref_length_m is None else float(ref_length_m)
    le = path_length(e) if est_length_m is None else float(est_length_m) * al.scale
    nan = math.nan
    return TrackErrors(
        ref_length_m=lr, est_length_m=le,
        length_diff_pct=100.0 * (le - lr) / lr if lr > 0 else nan,
        mean_abs_error_m=float(err.mean()), rmse_m=float(np.sqrt((err ** 2).mean())),
        max_error_m=float(err.max()), end_point_m=float(err[-1]),
        end_point_pct=100.0 * float(err[-1]) / lr if lr > 0 else nan,
        segment_drift_pct=segment_drift(ref, e, segment_lengths), n=len(ref), alignment=al)


def evaluate_files(ref_path: str | Path, est_path: str | Path, *, fmt: str = "tum", align_method: str = "none",
                   max_dt: float = 0.02, planar: bool = False) -> TrackErrors:
    """What ``focalnav eval traj`` prints: read both files, associate by timestamp, align,
    compare. ``planar`` compares x, y only (the odometry paper's 2-D tracks)."""
    ref = read_trajectory(ref_path, fmt)
    est = read_trajectory(est_path, fmt)
    ri, ei = associate(ref, est, max_dt=max_dt)
    cols = slice(0, 2) if planar else slice(0, 3)
    return track_errors(ref.positions_xyz[ri, cols], est.positions_xyz[ei, cols], align_method=align_method)


__all__ = ["ALIGNMENTS", "FORMATS", "Alignment", "TrackErrors", "Trajectory", "align", "associate",
           "evaluate_files", "interpolate_positions", "path_length", "read_trajectory", "segment_drift",
           "track_errors", "umeyama", "write_trajectory"]
