"""Benchmark of the VO-failure system on one core: stereo VO frames/s and CNN patches/s.

Run: ``python benchmarks/vofail.py [--repeat N]``. Records 60 stereo pairs of the first 16 m
of ``vofail-offroad-v1``, then times

- the ORB stereo VO (``focalnav.systems.vofail.stereo_vo``) per frame, against stereo triangulation
  alone (detection + row-constrained matching: the baseline, measured in the same run),
- the CNN (``focalnav.learn.vofail_cnn``, untrained weights of the experiment's size) per
  16 x 96 patch in batches of 256, against the texture-statistics features of the logistic
  baseline,

and prints each rate and its ratio to the baseline. Timings are the best of several repeats:
machines are shared.
"""

from __future__ import annotations

import argparse
import sys
import timeit

import numpy as np

from focalnav.core.geometry import Pose
from focalnav.systems.vofail.drive import VOFailConfig, record_drive
from focalnav.systems.vofail.stereo_vo import StereoVO


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    try:
        import torch
    except ImportError:
        torch = None
    if torch is not None:
        torch.set_num_threads(1)
    log = record_drive(VOFailConfig(distance_m=16.0, scenario="vofail-offroad-v1"))  # well textured
    n = len(log.times_s)

    def run_vo() -> None:
        vo = StereoVO(log.focal_px, log.principal_point, log.baseline_m)
        vo.reset(Pose(log.cam2world[0][:3, :3], log.cam2world[0][:3, 3]))
        for k in range(n):
            vo.step(log.left[k], log.right[k])

    def run_stereo() -> None:
        vo = StereoVO(log.focal_px, log.principal_point, log.baseline_m)
        for k in range(n):
            vo._stereo(log.left[k], log.right[k])

    t_vo = min(timeit.repeat(run_vo, number=1, repeat=args.repeat)) / n
    t_st = min(timeit.repeat(run_stereo, number=1, repeat=args.repeat)) / n
    print(f"stereo VO        {1 / t_vo:8.1f} frames/s  ({1e3 * t_vo:.2f} ms/frame)")
    print(f"stereo only      {1 / t_st:8.1f} frames/s  (baseline; VO costs x{t_vo / t_st:.2f})")

    from focalnav.learn.vofail_cnn import CNNConfig, TrainedCNN, _build, texture_features

    patches = np.random.default_rng(0).integers(0, 256, (1024, 16, 96)).astype(np.uint8)
    t_tex = min(timeit.repeat(lambda: texture_features(patches), number=1, repeat=args.repeat)) / len(patches)
    print(f"texture features {1 / t_tex:8.0f} patches/s (baseline)")
    if torch is None:
        print("CNN: skipped (PyTorch missing: pip install 'focalnav[torch]')")
        return 0
    cfg = CNNConfig(width=16, cardinality=4, blocks=2)
    torch.manual_seed(0)
    state = {k: v.detach().numpy().copy() for k, v in _build(cfg).state_dict().items()}
    model = TrainedCNN(cfg, state, (16, 96), (), ())
    t_cnn = min(timeit.repeat(lambda: model.predict_proba(patches, batch_size=256), number=1,
                              repeat=args.repeat)) / len(patches)
    print(f"CNN inference    {1 / t_cnn:8.0f} patches/s (x{t_cnn / t_tex:.1f} the texture features' time)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
