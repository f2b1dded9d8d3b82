"""Laser system, the ranging estimators: functions from a dot's pixel position to its distance,
through the nodes of a calibration table (:class:`~focalnav.systems.laser.calibration.Calibration`
fits them; its docstring describes the methods).

- :func:`lagrange_eval` -- the paper's global Lagrange polynomial (Algorithm 3, equation 1);
- :func:`local_lagrange_eval` -- piecewise Lagrange through the nodes around each interval;
- :func:`pchip_eval` -- monotone piecewise cubic Hermite (SciPy's PCHIP);
- :func:`triangulation_eval`, :func:`fit_triangulation` -- a pinhole camera's triangulation of a
  straight beam, ``D = 1 / (alpha x + beta) - d0``.
"""

from __future__ import annotations

import numpy as np

from focalnav.core.errors import InputError


def lagrange_eval(nodes_x: np.ndarray, nodes_y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Equation (1) / Algorithm 3: ``f(x) = sum_k y_k prod_{i != k} (x - x_i) / (x_k - x_i)``.

    Evaluated literally (no barycentric rewrite), so at a node the result is the node's value
    exactly; the products are formed as arrays, in chunks of queries (a 2000-node table costs
    about n^2 operations per query, not n^2 Python steps). ``x`` any shape; returns float64 of
    the same shape."""
    xs = np.asarray(nodes_x, np.float64)
    ys = np.asarray(nodes_y, np.float64)
    xq = np.asarray(x, np.float64)
    flat = xq.ravel()
    n = len(xs)
    denom = xs[:, None] - xs[None, :]  # (k, i): x_k - x_i
    np.fill_diagonal(denom, 1.0)
    out = np.empty(flat.shape)
    chunk = max(1, 2_000_000 // max(n * n, 1))
    with np.errstate(over="ignore", invalid="ignore"):
        for s in range(0, flat.size, chunk):
            q = flat[s:s + chunk]
            ratio = (q[:, None, None] - xs[None, None, :]) / denom[None]  # (q, k, i)
            idx = np.arange(n)
            ratio[:, idx, idx] = 1.0  # the i == k factor is left out
            out[s:s + chunk] = np.prod(ratio, axis=2) @ ys
    return out.reshape(xq.shape)


def local_lagrange_eval(nodes_x: np.ndarray, nodes_y: np.ndarray, x: np.ndarray, *,
                        order: int = 3) -> np.ndarray:
    """Piecewise Lagrange interpolation of degree ``order`` (<= n - 1): on interval
    ``[x_j, x_{j+1}]`` the polynomial through ``order + 1`` consecutive nodes that bracket it,
    as centred as the table's ends allow. Continuous; exact at the nodes."""
    xs = np.asarray(nodes_x, np.float64)
    ys = np.asarray(nodes_y, np.float64)
    xq = np.asarray(x, np.float64)
    n = len(xs)
    m = min(order, n - 1) + 1  # nodes per stencil
    j = np.clip(np.searchsorted(xs, xq, side="right") - 1, 0, n - 2)
    start = np.clip(j - (m - 2) // 2, 0, n - m)
    out = np.zeros(xq.shape)
    for k in range(m):
        xk = xs[start + k]
        term = ys[start + k].astype(np.float64)
        for i in range(m):
            if i != k:
                xi = xs[start + i]
                term = term * ((xq - xi) / (xk - xi))
        out = out + term
    return out


def pchip_eval(xs: np.ndarray, ys: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Monotone piecewise cubic Hermite interpolation through ``(xs, ys)`` (strictly
    increasing ``xs``): :class:`scipy.interpolate.PchipInterpolator`, the Fritsch-Carlson /
    Fritsch-Butland slopes (no overshoot between nodes, monotone wherever the table is)."""
    from scipy.interpolate import PchipInterpolator

    return PchipInterpolator(np.asarray(xs, np.float64), np.asarray(ys, np.float64),
                             extrapolate=False)(np.asarray(x, np.float64))


def triangulation_eval(params: tuple[float, float, float], x: np.ndarray) -> np.ndarray:
    """``D = 1 / (alpha * x + beta) - d0`` with ``params = (alpha, beta, d0)``: alpha per m per
    px, beta per m, d0 m (see :func:`fit_triangulation`); NaN where ``alpha x + beta <= 0``
    (the ray and the beam do not meet in front)."""
    alpha, beta, d0 = params
    inv = alpha * np.asarray(x, np.float64) + beta
    with np.errstate(divide="ignore", invalid="ignore"):
        d = 1.0 / inv - d0
    return np.where(inv > 0, d, np.nan)


def fit_triangulation(xs: np.ndarray, ys: np.ndarray) -> tuple[tuple[float, float, float], float]:
    """Least-squares fit of the triangulation model ``D = 1 / (alpha x + beta) - d0`` to a
    table (relative residuals).

    Why this form: a pinhole camera sees a point ``P0 + D v`` of a straight beam at column
    ``x = c + f (X0 + D vx) / (Z0 + D vz)`` (camera coordinates), a ratio of two affine
    functions of ``D``; inverted, ``D`` is one of ``x`` -- exactly this three-parameter form,
    whatever the camera's and the beam's positions and directions. For a beam parallel to the
    optical axis, ``1 / alpha`` is the focal length times the beam's offset from the camera
    and ``d0`` how far the camera sits behind the point distances are measured from (the
    robot's front); ``d0 = 0`` is the textbook ``D = h / tan(angle)`` with the angle's tangent
    linear in the column, the model used before issue 17 (which had no ``d0`` and took the
    angle itself as linear in the column).

    The fit starts from straight lines ``1 / (D + d0) ~ alpha x + beta`` for a few trial
    ``d0`` and refines all three parameters with ``scipy.optimize.least_squares`` on
    ``log D``. Needs >= 3 points and positive distances.

    Returns ``((alpha, beta, d0), rms_relative_residual)``.
    """
    from scipy.optimize import least_squares

    xs = np.asarray(xs, np.float64)
    ys = np.asarray(ys, np.float64)
    if len(xs) < 3:
        raise InputError(f"the triangulation fit needs at least 3 calibration points, got {len(xs)}")
    if np.any(ys <= 0):
        raise InputError("the triangulation fit needs positive distances")
    # the parameters are solved in units of the table (x scaled to ~1, D in units of its
    # median) so that the three are of one size for the solver
    x_mid, x_scale = float(np.mean(xs)), float(np.ptp(xs)) or 1.0
    d_scale = float(np.median(ys))
    u, y = (xs - x_mid) / x_scale, ys / d_scale

    def model(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        inv = q[0] * u + q[1]
        with np.errstate(divide="ignore", invalid="ignore"):
            return inv, 1.0 / inv - q[2]

    def resid(q: np.ndarray) -> np.ndarray:
        inv, d = model(q)
        ok = (inv > 1e-12) & (d > 1e-12)
        return np.where(ok, np.log(np.where(ok, d, 1.0)) - np.log(y), 10.0)

    best = None
    for d0 in (0.0, -0.5, 0.5, 0.2, -0.2, 1.0):  # units of the median distance
        if np.any(y + d0 <= 0):
            continue
        a0, b0 = np.polyfit(u, 1.0 / (y + d0), 1)
        sol = least_squares(resid, np.array([a0, b0, d0]), method="lm", xtol=1e-15, ftol=1e-15,
                            gtol=1e-15, max_nfev=20000)
        cost = float(np.sum(sol.fun ** 2))
        if best is None or cost < best[0]:
            best = (cost, sol.x)
    assert best is not None  # d0 = 0 always starts
    qa, qb, qd = (float(v) for v in best[1])
    # back to px and m: 1 / (D / s + d0') = a' (x - m) / w + b'  <=>  D = 1 / (alpha x + beta) - d0
    alpha, beta, d0 = qa / (x_scale * d_scale), (qb - qa * x_mid / x_scale) / d_scale, qd * d_scale
    params = (alpha, beta, d0)
    est = triangulation_eval(params, xs)
    rms = float(np.sqrt(np.mean(((est - ys) / ys) ** 2))) if np.all(np.isfinite(est)) else float("inf")
    return params, rms


__all__ = ["fit_triangulation", "lagrange_eval", "local_lagrange_eval", "pchip_eval", "triangulation_eval"]
