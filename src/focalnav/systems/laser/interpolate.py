"""Laser system, the ranging estimators: functions from a dot's pixel position to its distance,
through the nodes of a calibration table (:class:`~focalnav.systems.laser.calibration.Calibration`
fits them; its docstring describes the methods).

- :func:`lagrange_eval` -- the paper's global Lagrange polynomial (Algorithm 3, equation 1);
- :func:`local_lagrange_eval` -- piecewise Lagrange through the nodes around each interval;
- :func:`pchip_eval` -- monotone piecewise cubic Hermite (SciPy's PCHIP);
- :func:`triangulation_eval`, :func:`fit_triangulation` -- the model ``D = h / tan(a x + b)``.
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
    """``D = h / tan(a * x + b)`` with ``params = (h, a, b)``; NaN where the angle leaves
    (0, pi/2) (no intersection in front)."""
    h, a, b = params
    ang = a * np.asarray(x, np.float64) + b
    with np.errstate(divide="ignore", invalid="ignore"):
        d = h / np.tan(ang)
    return np.where((ang > 0) & (ang < np.pi / 2), d, np.nan)


def fit_triangulation(xs: np.ndarray, ys: np.ndarray) -> tuple[tuple[float, float, float], float]:
    """Least-squares fit of ``D = h / tan(a x + b)`` to a table (relative residuals).

    The model is linear in ``1/h`` given the angle: ``tan(a x + b) = h / D``, so the fit
    starts from the straight line ``1/D ~ alpha x + beta`` (the small-angle limit) and refines
    all three parameters with ``scipy.optimize.least_squares`` on ``log D``.

    Returns ``((h, a, b), rms_relative_residual)``.
    """
    from scipy.optimize import least_squares

    xs = np.asarray(xs, np.float64)
    ys = np.asarray(ys, np.float64)
    if len(xs) < 3:
        raise InputError(f"the triangulation fit needs at least 3 calibration points, got {len(xs)}")
    if np.any(ys <= 0):
        raise InputError("the triangulation fit needs positive distances")
    alpha, beta = np.polyfit(xs, 1.0 / ys, 1)  # 1/D = (a x + b) / h for small angles
    # choose h so that the largest angle is 0.5 rad
    span = max(abs(alpha * xs.min() + beta), abs(alpha * xs.max() + beta), 1e-12)
    h0 = 0.5 / span
    p0 = np.array([h0, alpha * h0, beta * h0])

    def resid(p: np.ndarray) -> np.ndarray:
        ang = p[1] * xs + p[2]
        bad = (ang <= 1e-9) | (ang >= np.pi / 2 - 1e-9)
        ang = np.clip(ang, 1e-9, np.pi / 2 - 1e-9)
        d = np.abs(p[0]) / np.tan(ang)
        return np.where(bad, 10.0, np.log(d) - np.log(ys))

    best = None
    for scale in (1.0, 0.3, 3.0, 0.1):
        q0 = p0 * np.array([1.0 / scale, 1.0 / scale, 1.0 / scale])
        try:
            sol = least_squares(resid, q0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                                max_nfev=20000)
        except ValueError:  # pragma: no cover - non-finite start
            continue
        cost = float(np.sum(sol.fun ** 2))
        if best is None or cost < best[0]:
            best = (cost, sol.x)
    assert best is not None
    h, a, b = (float(v) for v in best[1])
    h = abs(h)
    rms = float(np.sqrt(np.mean(np.expm1(resid(np.array([h, a, b]))) ** 2)))
    return (h, a, b), rms


__all__ = ["fit_triangulation", "lagrange_eval", "local_lagrange_eval", "pchip_eval", "triangulation_eval"]
