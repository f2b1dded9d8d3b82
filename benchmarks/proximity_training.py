"""Benchmark of proximity-network training (trainbr) and per-step inference.

Run: ``python benchmarks/proximity_training.py [--quick]``. Prints

- trainbr seconds per epoch for N = 12 (649 parameters) on a synthetic training set of the full
  size: 50 sequences x 1500 steps (30 s at 50 Hz) x 40 inputs, 1 output. The full Jacobian would
  be 75 000 x 649 doubles (about 390 MB); trainbr never forms it: J'J and J'e are accumulated over
  blocks of 64 time steps (64 x 50 rows, about 17 MB), with the RTRL sensitivities of all 50
  sequences carried at once. Ratio against one plain forward pass over the same data measured
  in the same run (an epoch needs one Jacobian pass, one eigendecomposition of J'J and >= 1
  trial forward passes);
- per-step inference time of three networks (left, centre, right; ``step`` as on the MCU,
  including input/output scaling and checks), against the bare numpy matrix-vector update
  ``tanh(IW x + LW a + b)`` written plainly in the same run.

Timings are the best of several repeats: machines are shared.
"""

from __future__ import annotations

import argparse
import time
import timeit

import numpy as np

from focalnav.learn import LayerRecurrentNet, trainbr


def synthetic(S: int, T: int, n_in: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Inputs (S, T, n_in) in [0, 1] and a target (S, T, 1) from a hidden recurrent teacher."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(0.0, 1.0, size=(S, T, n_in))
    teacher = LayerRecurrentNet.create(n_in, 8, 1, rng=seed + 1)
    Y = teacher.forward(2 * X - 1) + 0.05 * rng.normal(size=(S, T, 1))
    return X, Y


def naive_forward(net: LayerRecurrentNet, X: np.ndarray) -> np.ndarray:
    """Baseline: the same network, one sequence at a time, in scaled space."""
    iw, lw, b1, lw2, b2 = net.unpack()
    Xs = net.scale_inputs(X)
    out = np.empty((X.shape[0], X.shape[1], net.n_out))
    for s in range(X.shape[0]):
        a = np.zeros(net.n_hidden)
        for t in range(X.shape[1]):
            a = np.tanh(iw @ Xs[s, t] + lw @ a + b1)
            out[s, t] = lw2 @ a + b2
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller set (10 x 300), fewer epochs")
    ap.add_argument("--epochs", type=int, default=3)
    args = ap.parse_args()
    S, T = (10, 300) if args.quick else (50, 1500)
    n_in, N = 40, 12
    X, Y = synthetic(S, T, n_in)
    net = LayerRecurrentNet.create(n_in, N, 1, rng=0)
    print(f"training set: {S} sequences x {T} steps x {n_in} inputs; N = {N}, "
          f"{net.n_params} parameters; full J would be {S * T} x {net.n_params} "
          f"({S * T * net.n_params * 8 / 1e6:.0f} MB), accumulated in blocks of 64 steps")

    configured = net.configure(X, Y)
    fwd = min(timeit.repeat(lambda: configured.forward(X), number=1, repeat=3))
    S_naive = min(S, 5)
    naive = min(timeit.repeat(lambda: naive_forward(configured, X[:S_naive]), number=1, repeat=2))
    naive *= S / S_naive
    stamps: list[float] = []
    t0 = time.perf_counter()
    res = trainbr(net, X, Y, epochs=args.epochs, min_grad=0.0,
                  callback=lambda ep, w, F: stamps.append(time.perf_counter()) and False)
    total = time.perf_counter() - t0
    per_epoch = np.diff([t0, *stamps])  # the first includes the initial Jacobian pass
    steady = float(np.min(per_epoch[1:])) if len(per_epoch) > 1 else float(per_epoch[0])
    print(f"trainbr: {res.epochs} epochs in {total:.2f} s; seconds per epoch "
          f"{', '.join(f'{p:.2f}' for p in per_epoch)} (best after the first: {steady:.2f} s)")
    print(f"  MSE (scaled) {res.E_D[0] / res.n_err:.4f} -> {res.mse:.4f}, gamma {res.gamma[-1]:.1f}")
    print(f"  baseline vectorised forward pass {fwd * 1e3:.1f} ms -> epoch / forward = {steady / fwd:.0f}x")
    print(f"  naive per-sequence forward pass {naive:.2f} s (extrapolated from {S_naive} sequences)"
          f" -> epoch / naive forward = {steady / naive:.2f}x")

    nets = [LayerRecurrentNet.create(n_in, N, 1, rng=k).configure(X, Y) for k in range(3)]
    x = X[0, 0]
    for n in nets:
        n.reset()
    reps = 2000

    def three_steps() -> None:
        for n in nets:
            n.step(x)

    t_step = min(timeit.repeat(three_steps, number=reps, repeat=5)) / reps
    packs = [n.unpack() for n in nets]
    states = [np.zeros(N) for _ in nets]

    def bare() -> None:
        for i, (iw, lw, b1, lw2, b2) in enumerate(packs):
            a = np.tanh(iw @ x + lw @ states[i] + b1)
            states[i] = a
            _ = lw2 @ a + b2

    t_bare = min(timeit.repeat(bare, number=reps, repeat=5)) / reps
    print(f"inference, three networks per step: {t_step * 1e6:.1f} us "
          f"(bare numpy update {t_bare * 1e6:.1f} us; ratio {t_step / t_bare:.2f}x)")


if __name__ == "__main__":
    main()
