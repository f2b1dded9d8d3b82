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
def _rows(path: Path, what: str, delimiter: str | None, skip_header: bool) -> tuple[list[list[float]], list[int]]:
    """The numeric rows of a text file and their 1-based line numbers (comments, blank lines and
    with ``skip_header`` a first non-numeric line skipped)."""
    from focalnav.core.textio import read_text

    text = read_text(path, what=f"{what} file")
    rows, lines = [], []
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
        lines.append(lineno)
    if not rows:
        raise InputError(f"{path}: no poses in the {what} file")
    return rows, lines


@dataclass(frozen=True, eq=False)
class PoseFile:
    """The poses of a trajectory file as they stand, in file order (duplicate or unsorted
    timestamps kept, as evo keeps them), with the line each came from.

    Attributes
    ----------
    path : Path; fmt : str
    timestamps : (N,) s; positions_xyz : (N, 3) m; quat_wxyz : (N, 4) unit (w, x, y, z)
    lines : (N,) int, 1-based file line of each pose
    warnings : tuple of str, duplicate / unsorted timestamps, naming file lines
    """

    path: Path
    fmt: str
    timestamps: np.ndarray
    positions_xyz: np.ndarray
    quat_wxyz: np.ndarray
    lines: np.ndarray
    warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.timestamps)


def _order_warnings(path: Path, t: np.ndarray, lines: np.ndarray) -> tuple[str, ...]:
    """Warnings naming the file lines of duplicate and of decreasing timestamps."""
    if len(t) < 2:
        return ()
    d = np.diff(t)
    out = []
    for mask, what in ((d == 0, "duplicate timestamps"), (d < 0, "timestamps going back in time")):
        k = np.flatnonzero(mask)
        if len(k):
            shown = ", ".join(f"{lines[i + 1]} (after line {lines[i]}, t = {t[i + 1]!r})" for i in k[:3])
            more = f" and {len(k) - 3} more" if len(k) > 3 else ""
            out.append(f"{path}: {len(k)} {what}: line {shown}{more}; kept in file order as evo does "
                       f"(each matched to the nearest stamp)")
    return tuple(out)


def read_poses(path: str | Path, fmt: str = "tum") -> PoseFile:
    """Read a trajectory file in ``fmt`` (``tum``, ``kitti``, ``euroc``; see the module doc)
    without requiring increasing timestamps (see :class:`PoseFile`). KITTI poses get
    timestamp k (s) for pose k."""
    path = Path(path)
    if fmt not in FORMATS:
        raise InputError(f"unknown trajectory format {fmt!r} (known: {', '.join(FORMATS)})")
    if fmt == "tum":
        rows, lines = _rows(path, "TUM", None, False)
        bad = [i for i, r in enumerate(rows) if len(r) != 8]
        if bad:
            raise InputError(f"{path}:{lines[bad[0]]}: TUM lines need 8 numbers (t tx ty tz qx qy qz qw), "
                             f"this one has {len(rows[bad[0]])}")
        a = np.array(rows)
        t, p, q = a[:, 0], a[:, 1:4], a[:, [7, 4, 5, 6]]
    elif fmt == "kitti":
        rows, lines = _rows(path, "KITTI", None, False)
        bad = [i for i, r in enumerate(rows) if len(r) != 12]
        if bad:
            raise InputError(f"{path}:{lines[bad[0]]}: KITTI lines need 12 numbers (3 x 4 pose), "
                             f"this one has {len(rows[bad[0]])}")
        m = np.array(rows).reshape(-1, 3, 4)
        t = np.arange(len(m), dtype=float)
        p = m[:, :, 3]
        q = np.array([quat_wxyz_from_matrix(_orthonormal(r)) for r in m[:, :, :3]])
    else:
        rows, lines = _rows(path, "EuRoC", ",", True)
        bad = [i for i, r in enumerate(rows) if len(r) < 8]
        if bad:
            raise InputError(f"{path}:{lines[bad[0]]}: EuRoC lines need at least 8 numbers "
                             f"(t[ns] px py pz qw qx qy qz), this one has {len(rows[bad[0]])}")
        a = np.array([r[:8] for r in rows])
        t, p, q = a[:, 0] * 1e-9, a[:, 1:4], a[:, 4:8]
    ln = np.asarray(lines, int)
    bad_rows = ~(np.isfinite(t) & np.isfinite(p).all(axis=1) & np.isfinite(q).all(axis=1))
    if bad_rows.any():
        raise InputError(f"{path}:{ln[np.flatnonzero(bad_rows)[0]]}: NaN or infinite value in the pose")
    norms = np.linalg.norm(q, axis=1)
    if (norms < 1e-9).any():
        raise InputError(f"{path}:{ln[np.flatnonzero(norms < 1e-9)[0]]}: zero-length quaternion")
    off = np.abs(norms - 1.0) > 1e-12
    q = q.copy()
    q[off] = q[off] / norms[off, None]
    return PoseFile(path, fmt, t, p, q, ln, _order_warnings(path, t, ln))


def read_trajectory(path: str | Path, fmt: str = "tum") -> Trajectory:
    """Read a trajectory file in ``fmt`` (``tum``, ``kitti``, ``euroc``; see the module doc)
    as a :class:`Trajectory`: timestamps must be strictly increasing (the error names the file
    line; :func:`read_poses` keeps duplicates as evo does). KITTI pose k gets timestamp k (s).
    """
    pf = read_poses(path, fmt)
    t = pf.timestamps
    if len(t) > 1 and not (np.diff(t) > 0).all():
        k = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise InputError(f"{pf.path}:{pf.lines[k + 1]}: timestamps must be strictly increasing "
                         f"({t[k + 1]!r} after {t[k]!r} on line {pf.lines[k]})")
    return Trajectory(t, pf.positions_xyz, pf.quat_wxyz)


def _orthonormal(r: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(r)
    m = u @ vt
    if np.linalg.det(m) < 0:
        u[:, -1] *= -1
        m = u @ vt
    return m


def write_trajectory(path: str | Path, traj: Trajectory, fmt: str = "tum") -> Path:
    """Write ``traj`` to ``path`` in ``fmt`` (full float precision) atomically; returns the
    path. (Replaces an existing file: commands check their targets first,
    :func:`focalnav.core.output.check_targets`.)"""
    path = Path(path)
    from focalnav.core.output import write_text_atomic

    try:
        write_text_atomic(path, trajectory_text(traj, fmt))
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


def trajectory_text(traj: Trajectory, fmt: str = "tum") -> str:
    """``traj`` as the text of a ``fmt`` file (``tum``, ``kitti``, ``euroc``; full float
    precision, one pose per line, a trailing newline)."""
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
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------- association
def associate(ref, est, *, max_dt: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Pair poses by timestamp as evo's ``associate_trajectories`` (nearest time) does: each pose
    of the trajectory with fewer poses (``est`` when equal) is paired with the nearest-in-time
    pose of the other if within ``max_dt`` s (a pose of the longer one may serve several; ties go
    to the earlier stamp; when the longer one's stamps are unsorted, the first nearest in file
    order). ``ref``, ``est``: anything with ``timestamps`` (:class:`Trajectory`,
    :class:`PoseFile`). Returns index arrays (ref_idx, est_idx) in the shorter one's order.
    Raises when nothing matches."""
    if not (np.isfinite(max_dt) and max_dt >= 0):
        raise InputError(f"max_dt must be a number >= 0 s, got {max_dt}")
    rt = np.asarray(ref.timestamps, float)
    et = np.asarray(est.timestamps, float)
    if len(rt) == 0 or len(et) == 0:
        raise InputError("cannot associate an empty trajectory")
    est_longer = len(et) > len(rt)
    short, long_ = (rt, et) if est_longer else (et, rt)
    if (np.diff(long_) >= 0).all():
        j = np.searchsorted(long_, short, side="right")
        j = np.minimum(j, len(long_) - 1)
        diff_ub = long_[j] - short
        diff_lb = np.where(j > 0, short - long_[np.maximum(j - 1, 0)], np.inf)
        use_ub = (diff_ub <= max_dt) & (diff_ub < diff_lb)
        use_lb = ~use_ub & (diff_lb <= max_dt) & (diff_lb <= diff_ub)
        inside = (short >= long_[0] - max_dt) & (short <= long_[-1] + max_dt)
        ok = inside & (use_ub | use_lb)
        best = np.where(use_ub, j, j - 1)
    else:
        best = np.array([int(np.argmin(np.abs(long_ - s))) for s in short], int)
        ok = np.abs(long_[best] - short) <= max_dt
    si = np.flatnonzero(ok)
    li = best[ok].astype(int)
    if len(si) == 0:
        raise InputError(f"no timestamps of the two trajectories lie within {max_dt} s of each other "
                         f"(ref {rt.min():.3f}..{rt.max():.3f} s, est {et.min():.3f}..{et.max():.3f} s)")
    return (si, li) if est_longer else (li, si)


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
    segment_drift_pct : float, position-only segment drift: the mean difference of the
        displacements over segments, % of segment length (not the KITTI devkit's metric: see
        :func:`kitti_segment_errors`; NaN if the track is shorter than the shortest segment)
    n : int, poses compared
    alignment : Alignment
    kitti_t_err_pct, kitti_r_err_deg_per_m : float, the KITTI devkit's segment errors
        (:func:`kitti_segment_errors`; NaN unless asked for, or no segment fits)
    kitti_segments : int, segments averaged (0 unless asked for)
    notes : tuple of str, warnings met on the way (duplicate or unsorted stamps, with file lines)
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
    kitti_t_err_pct: float = math.nan
    kitti_r_err_deg_per_m: float = math.nan
    kitti_segments: int = 0
    notes: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, float | int | str | list]:
        out = {k: getattr(self, k) for k in ("ref_length_m", "est_length_m", "length_diff_pct",
                                              "mean_abs_error_m", "rmse_m", "max_error_m", "end_point_m",
                                              "end_point_pct", "segment_drift_pct", "n")}
        out["alignment"] = self.alignment.method
        out["alignment_scale"] = self.alignment.scale
        if self.alignment.note:
            out["alignment_note"] = self.alignment.note
        if self.kitti_segments:
            out.update(kitti_t_err_pct=self.kitti_t_err_pct, kitti_r_err_deg_per_m=self.kitti_r_err_deg_per_m,
                       kitti_segments=self.kitti_segments)
        if self.notes:
            out["warnings"] = list(self.notes)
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


KITTI_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)


def poses_se3(positions_xyz: np.ndarray, quat_wxyz: np.ndarray) -> np.ndarray:
    """4 x 4 pose matrices (N, 4, 4) from positions (N, 3) and unit quaternions (N, 4)."""
    p = np.asarray(positions_xyz, float)
    out = np.tile(np.eye(4), (len(p), 1, 1))
    out[:, :3, :3] = [matrix_from_quat_wxyz(q) for q in np.asarray(quat_wxyz, float)]
    out[:, :3, 3] = p
    return out


def kitti_segment_errors(ref_poses: np.ndarray, est_poses: np.ndarray, lengths: tuple[float, ...] = KITTI_LENGTHS,
                         *, step: int = 10) -> tuple[float, float, int]:
    """The KITTI odometry devkit's segment errors (``evaluate_odometry.cpp``, calcSequenceErrors).

    For first frames ``0, step, 2 step, ...`` and each length L, the last frame is the first
    whose reference path distance exceeds the first's by more than L; the pose error is
    ``inv(inv(E_f) E_l) (inv(R_f) R_l)`` (E estimate, R reference); its translation norm / L and
    its rotation angle / L are averaged over all such segments.

    Parameters
    ----------
    ref_poses, est_poses : (N, 4, 4) (or (N, 3, 4)) camera-to-world poses, paired row by row

    Returns
    -------
    (translation error %, rotation error deg/m, number of segments); NaN, NaN, 0 when no
    segment fits.
    """
    ref = np.asarray(ref_poses, float)
    est = np.asarray(est_poses, float)
    if ref.ndim != 3 or ref.shape[1:] not in ((4, 4), (3, 4)) or est.shape != ref.shape:
        raise InputError(f"kitti_segment_errors: need two (N, 4, 4) pose arrays of one shape, got "
                         f"{ref.shape} and {est.shape}")
    if ref.shape[1] == 3:
        pad = np.tile([0.0, 0.0, 0.0, 1.0], (len(ref), 1, 1))
        ref, est = np.concatenate([ref, pad], axis=1), np.concatenate([est, pad], axis=1)
    n = len(ref)
    dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ref[:, :3, 3], axis=0), axis=1))])
    first = np.arange(0, n, step)
    t_err, r_err = [], []
    for seg in lengths:
        # the devkit's lastFrameFromSegmentLength: the first i with dist[i] > dist[first] + L
        last = np.searchsorted(dist, dist[first] + seg, side="right")
        ok = last < n
        f, l_ = first[ok], last[ok]
        if not len(f):
            continue
        d_ref = np.linalg.inv(ref[f]) @ ref[l_]
        d_est = np.linalg.inv(est[f]) @ est[l_]
        err = np.linalg.inv(d_est) @ d_ref
        t_err.append(np.linalg.norm(err[:, :3, 3], axis=1) / seg)
        # the devkit's rotationError: acos(max(min(0.5 (trace - 1), 1), -1))
        tr = err[:, 0, 0] + err[:, 1, 1] + err[:, 2, 2]
        r_err.append(np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0)) / seg)
    if not t_err:
        return math.nan, math.nan, 0
    te, re = np.concatenate(t_err), np.concatenate(r_err)
    return 100.0 * float(te.mean()), math.degrees(float(re.mean())), len(te)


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


def evaluate_files(ref_path: str | Path, est_path: str | Path, *, ref_format: str = "tum",
                   est_format: str | None = None, align_method: str = "none", max_dt: float = 0.02,
                   planar: bool = False, kitti_segments: bool = False, fmt: str | None = None) -> TrackErrors:
    """What ``focalnav eval traj`` prints, computed as evo's ``evo_ape`` does: read both files
    (duplicate / unsorted stamps kept, with a note naming the file lines), associate by nearest
    timestamp within ``max_dt`` (:func:`associate`), align the 3-D positions (Umeyama, none /
    se3 / sim3), then for ``planar`` project both onto the x-y plane, and compare.

    ``est_format`` defaults to ``ref_format`` (``fmt``, if given, sets both). With
    ``kitti_segments`` the KITTI devkit's segment errors (:func:`kitti_segment_errors`) of the
    aligned 3-D poses are added (orientations from the files)."""
    if fmt is not None:
        ref_format = est_format = fmt
    ref = read_poses(ref_path, ref_format)
    est = read_poses(est_path, est_format or ref_format)
    ri, ei = associate(ref, est, max_dt=max_dt)
    if len(ri) < 2:
        raise InputError(f"only {len(ri)} pose pair(s) within --max-dt {max_dt} s; need at least 2")
    r3, e3 = ref.positions_xyz[ri], est.positions_xyz[ei]
    al = align(r3, e3, align_method)
    ea = al.apply(e3)
    cols = slice(0, 2) if planar else slice(0, 3)
    te = track_errors(r3[:, cols], ea[:, cols])
    extra: dict = {"alignment": al, "notes": ref.warnings + est.warnings}
    if kitti_segments:
        rp = poses_se3(r3, ref.quat_wxyz[ri])
        ep = poses_se3(e3, est.quat_wxyz[ei])
        # the alignment moves the estimated poses as a whole: rotation, scaled translation
        ep[:, :3, :3] = al.rotation @ ep[:, :3, :3]
        ep[:, :3, 3] = ea
        t_pct, r_dpm, n_seg = kitti_segment_errors(rp, ep)
        extra.update(kitti_t_err_pct=t_pct, kitti_r_err_deg_per_m=r_dpm, kitti_segments=n_seg)
    from dataclasses import replace

    return replace(te, **extra)


__all__ = ["ALIGNMENTS", "FORMATS", "KITTI_LENGTHS", "Alignment", "PoseFile", "TrackErrors", "Trajectory", "align",
           "associate", "evaluate_files", "interpolate_positions", "kitti_segment_errors", "path_length",
           "poses_se3", "read_poses", "read_trajectory", "segment_drift", "track_errors", "umeyama",
           "write_trajectory"]
