"""Laser system, the ranging estimators: functions from a dot's pixel position to its distance,
through the nodes of a calibration table (:class:`~focalnav.systems.laser.calibration.Calibration`
fits them; its docstring describes the methods).

- :func:`lagrange_eval` -- the paper's global Lagrange polynomial (Algorithm 3, equation 1);
- :func:`local_lagrange_eval` -- piecewise Lagrange through the nodes around each interval;
- :func:`pchip_slopes`, :func:`hermite_eval` -- monotone piecewise cubic Hermite (PCHIP);
- :func:`triangulation_eval`, :func:`fit_triangulation` -- the model ``D = h / tan(a x + b)``.
"""

from __future__ import annotations

import numpy as np

from focalnav.core.errors import InputError


def lagrange_eval(nodes_x: np.ndarray, nodes_y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Equation (1) / Algorithm 3: ``f(x) = sum_k y_k prod_{i != k} (x - x_i) / (x_k - x_i)``.

    Evaluated literally (no barycentric rewrite), so at a node the result is the node's value
    exactly. ``x`` any shape; returns float64 of the same shape."""
    xs = np.asarray(nodes_x, np.float64)
    ys = np.asarray(nodes_y, np.float64)
    xq = np.asarray(x, np.float64)
    out = np.zeros(xq.shape)
    for k in range(len(xs)):
        term = np.full(xq.shape, ys[k])
        for i in range(len(xs)):
            if i != k:
                term = term * ((xq - xs[i]) / (xs[k] - xs[i]))
        out = out + term
    return out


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


def pchip_slopes(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Fritsch-Carlson / Fritsch-Butland slopes of the monotone cubic (SciPy's PCHIP rules:
    weighted harmonic mean inside, zero at extrema, the three-point end formula clipped)."""
    h = np.diff(xs)
    delta = np.diff(ys) / h
    n = len(xs)
    d = np.zeros(n)
    if n == 2:
        d[:] = delta[0]
        return d
    for k in range(1, n - 1):
        if delta[k - 1] * delta[k] <= 0:
            d[k] = 0.0
        else:
            w1, w2 = 2 * h[k] + h[k - 1], h[k] + 2 * h[k - 1]
            d[k] = (w1 + w2) / (w1 / delta[k - 1] + w2 / delta[k])

    def end(h0: float, h1: float, m0: float, m1: float) -> float:
        s = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
        if np.sign(s) != np.sign(m0):
            return 0.0
        if np.sign(m0) != np.sign(m1) and abs(s) > abs(3 * m0):
            return 3 * m0
        return s

    d[0] = end(h[0], h[1], delta[0], delta[1])
    d[-1] = end(h[-1], h[-2], delta[-1], delta[-2])
    return d


def hermite_eval(xs: np.ndarray, ys: np.ndarray, slopes: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Piecewise cubic Hermite interpolation with node ``slopes``."""
    xq = np.asarray(x, np.float64)
    j = np.clip(np.searchsorted(xs, xq, side="right") - 1, 0, len(xs) - 2)
    h = xs[j + 1] - xs[j]
    t = (xq - xs[j]) / h
    h00 = (1 + 2 * t) * (1 - t) ** 2
    h10 = t * (1 - t) ** 2
    h01 = t * t * (3 - 2 * t)
    h11 = t * t * (t - 1)
    return h00 * ys[j] + h10 * h * slopes[j] + h01 * ys[j + 1] + h11 * h * slopes[j + 1]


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



__all__ = ["fit_triangulation", "hermite_eval", "lagrange_eval", "local_lagrange_eval", "pchip_slopes",
           "triangulation_eval"]
