"""``ppa-kernels-v1``: the first PPA kernels on real images, against independent references.

Each trial runs one kernel (edges, erosion-steps, flood-invert) on one real image bundled with
scikit-image (camera, brick, grass, gravel; resized to the chip's 256 x 256) at one error
level, and reports:

- ``agreement``: fraction of outputs equal to an independent numpy/scipy.ndimage reference
  computed on the level-0 capture (PEs for images, windows for step counts). 1 at level 0;
  at levels 1-3 it measures how much the analog error changes the result.
- ``fused_matches_program`` (level 0): 1 if the fused array code gave exactly the outputs and
  the instruction counts of the instruction-by-instruction program.
- instruction count, cycles and estimated chip time at 10 MHz; the proximity paper's Table I
  gives the on-chip time of the motion-parallax steps, which the erosion-steps kernel runs.
- ``sim_time``: host time of the simulated run (one core).

Flood-invert needs a target: a 5-boundary ring target (like the VO paper's Fig. 5) is painted
into each image at a seeded position, and the trial reports whether the extracted bounding box
holds the target's centre.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np

from focalnav.experiments.figures import new_figure, save_png
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.ppa.chip import PPA, ChipConfig
from focalnav.ppa.kernels import (
    EdgesConfig,
    ErosionConfig,
    FloodInvertConfig,
    edges_reference,
    erosion_steps_reference,
    flood_invert_reference,
    run_kernel,
)
from focalnav.ppa.kernels.erosion import motion_mask

IMAGES = ("camera", "brick", "grass", "gravel")
KERNEL_NAMES = ("edges", "erosion-steps", "flood-invert")
SIZE = 256
#: Image motion between the two frames of an erosion-steps trial (rows, cols), px.
MOTION_PX = (1, 3)
TARGET_RINGS = 5
PAPER_MOTION_PARALLAX_US = 10.0  # proximity paper, Table I ("Motion Parallax")


@lru_cache(maxsize=8)
def _texture(name: str) -> np.ndarray:
    """A skimage.data image as float32 grey 0..255 at (SIZE + 16) x (SIZE + 16)."""
    from skimage import data, transform

    img = getattr(data, name)()
    if img.ndim == 3:
        img = img[..., :3].mean(axis=2)
    img = img.astype(np.float64)
    img /= max(float(img.max()), 1.0)
    out = transform.resize(img, (SIZE + 16, SIZE + 16), anti_aliasing=True, preserve_range=True)
    return (np.clip(out, 0, 1) * 255).astype(np.float32)


def image_frames(name: str, n: int = 1) -> list[np.ndarray]:
    """``n`` SIZE x SIZE frames of image ``name``; the second is moved by MOTION_PX."""
    tex = _texture(name)
    frames = [tex[8:8 + SIZE, 8:8 + SIZE].copy()]
    if n == 2:
        dr, dc = MOTION_PX
        frames.append(tex[8 - dr:8 - dr + SIZE, 8 - dc:8 - dc + SIZE].copy())
    return frames


def ring_target(image: np.ndarray, rng: np.random.Generator, *, rings: int = TARGET_RINGS,
                ring_px: int = 3) -> tuple[np.ndarray, tuple[int, int]]:
    """Paint concentric black/white square rings (``rings`` white boundaries) into a copy of
    ``image`` at a random position; returns the image and the target centre (row, col)."""
    out = image.copy()
    half = ring_px * (2 * rings + 1)
    r = int(rng.integers(half + 4, SIZE - half - 4))
    c = int(rng.integers(half + 4, SIZE - half - 4))
    rows, cols = np.ogrid[:SIZE, :SIZE]
    dist = np.maximum(np.abs(rows - r), np.abs(cols - c))  # Chebyshev: square rings
    inside = dist <= half
    band = dist // ring_px
    out[inside] = np.where(band[inside] % 2 == 1, 255.0, 0.0)
    out[dist <= ring_px] = 255.0  # a white centre
    return out, (r, c)


def _trials(profile: str) -> Sequence[Trial]:
    levels = (0, 3) if profile == "quick" else (0, 1, 2, 3)
    seeds = (0,) if profile == "quick" else (0, 1, 2)
    return [Trial(key=f"{k}/{img}/noise{lvl}/seed{s}",
                  params={"kernel": k, "image": img, "noise_level": lvl}, seed=s)
            for k in KERNEL_NAMES for img in IMAGES for lvl in levels for s in seeds]


def _level0_capture(frame: np.ndarray) -> np.ndarray:
    ppa = PPA(ChipConfig(height=frame.shape[0], width=frame.shape[1]))
    ppa.capture(frame / np.float32(255.0))
    return ppa.peek("PIX")


def _motion_mask_time_s(frames: Sequence[np.ndarray]) -> float:
    """Chip time of the motion mask step alone (Table I's "Motion Parallax")."""
    ppa = PPA(ChipConfig(height=SIZE, width=SIZE))
    ppa.load_analog("A", frames[1])
    ppa.load_analog("B", frames[0])
    before = ppa.counts()
    motion_mask(ppa, ErosionConfig().threshold)
    return ppa.counter.since(before).chip_time_s


def _run_trial(trial: Trial) -> list[Metric]:
    kernel = trial.params["kernel"]
    image = trial.params["image"]
    level = int(trial.params["noise_level"])
    rng = np.random.default_rng(trial.seed)
    params: dict = {}
    centre = None
    if kernel == "erosion-steps":
        frames = image_frames(image, 2)
        params = {"grid_rows": 2, "grid_cols": 5}  # the proximity paper's receptive fields
    else:
        frames = image_frames(image, 1)
        if kernel == "flood-invert":
            target, centre = ring_target(frames[0], rng)
            frames = [target]
            params = {"operations": TARGET_RINGS - 1}
    start = time.perf_counter()
    result = run_kernel(kernel, frames, params=params, noise_level=level, seed=trial.seed)
    sim_time = time.perf_counter() - start
    pix = [_level0_capture(f) for f in frames]
    if kernel == "edges":
        ours, ref = result.outputs["edges"], edges_reference(pix[0], EdgesConfig(**params))
    elif kernel == "erosion-steps":
        ours = result.outputs["steps"]
        ref = erosion_steps_reference(pix[1], pix[0], ErosionConfig(**params))
    else:
        config = FloodInvertConfig(**params)
        ours = result.outputs["mask"]
        ref = flood_invert_reference(pix[0] > config.threshold, config.operations)
    metrics = [
        Metric("agreement", float(np.mean(ours == ref)), "fraction",
               note="vs numpy/scipy.ndimage reference on the level-0 capture"),
        Metric("instructions", float(result.counts.total), "instructions"),
        Metric("cycles", float(result.counts.cycles), "cycles"),
        Metric("chip_time", result.chip_time_s * 1e6, "us", note="at a 10 MHz instruction clock"),
        Metric("sim_time", sim_time * 1e3, "ms", note="host time of the simulated run, one core"),
    ]
    if level == 0:
        program = run_kernel(kernel, frames, params=params, noise_level=0, seed=trial.seed, fused=False)
        same = all(np.array_equal(result.outputs[k], program.outputs[k]) for k in result.outputs)
        same = same and result.counts.by_name == program.counts.by_name
        metrics.append(Metric("fused_matches_program", float(same), "bool",
                              note="fused array code vs instruction-by-instruction program"))
    if kernel == "erosion-steps":
        metrics.append(Metric("motion_parallax_time", _motion_mask_time_s(pix) * 1e6, "us",
                              paper=PAPER_MOTION_PARALLAX_US, note="proximity paper Table I",
                              better="lower",
                              headline="motion-parallax stage chip time (Table I)"))
        metrics.append(Metric("max_steps", float(ours.max()), "steps"))
    if kernel == "flood-invert":
        box = result.outputs["bbox"]
        assert centre is not None
        found = bool(box[0] >= 0 and box[0] <= centre[0] <= box[2] and box[1] <= centre[1] <= box[3])
        metrics.append(Metric("target_found", float(found), "bool",
                              note=f"{TARGET_RINGS}-boundary ring target painted into the image"))
    return metrics


def _figures(rows, out_dir: Path) -> list[Path]:
    paths = []
    # chip time per kernel (level 0), mean over images
    fig = new_figure(8.4, 3.4)
    ax = fig.add_subplot(1, 2, 1)
    times = {k: [r.value for r in rows if r.metric == "chip_time" and r.params.get("kernel") == k
                 and r.params.get("noise_level") == 0] for k in KERNEL_NAMES}
    ax.bar(list(times), [float(np.mean(v)) if v else 0.0 for v in times.values()], color="#4a7ab0")
    ax.set_xlabel("kernel")
    ax.set_ylabel("estimated chip time (us)")
    ax.set_title("chip time at 10 MHz")
    ax.tick_params(axis="x", labelrotation=20)
    ax = fig.add_subplot(1, 2, 2)
    for k in KERNEL_NAMES:
        levels = sorted({r.params["noise_level"] for r in rows if r.params.get("kernel") == k})
        means = [float(np.mean([r.value for r in rows if r.metric == "agreement"
                                and r.params.get("kernel") == k and r.params.get("noise_level") == lvl]))
                 for lvl in levels]
        ax.plot(levels, means, marker="o", label=k)
    ax.set_xlabel("error level")
    ax.set_ylabel("agreement with reference (fraction)")
    ax.set_title("effect of analog error")
    ax.legend(fontsize=8)
    paths.append(save_png(fig, out_dir / "ppa-kernels-summary.png", caption=(
        "Left: each on-sensor kernel's estimated chip time per run (cost model, 10 MHz, one cycle per "
        "instruction) at error level 0, mean over the real images. Right: the fraction of pixels where "
        "the simulated chip's output equals an independent reference (NumPy / scipy.ndimage) as the analog "
        "error level rises from 0 (none) to 3; 1 is perfect agreement.")))
    # a gallery on the camera image at level 0
    fig = new_figure(8.0, 2.4)
    cam = image_frames("camera", 2)
    target, _ = ring_target(cam[0], np.random.default_rng(0))
    panels = [
        ("camera", cam[0], "gray"),
        ("edges", run_kernel("edges", [cam[0]]).outputs["edges"], "gray"),
        ("motion mask", run_kernel("erosion-steps", cam, params={"grid_rows": 2, "grid_cols": 5}).outputs["motion"], "gray"),
        ("flood-invert x4", run_kernel("flood-invert", [target], params={"operations": TARGET_RINGS - 1}).outputs["mask"], "gray"),
    ]
    for i, (title, img, cmap) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1)
        ax.imshow(img, cmap=cmap)
        ax.set_title(title, fontsize=9)
        ax.set_axis_off()
    paths.append(save_png(fig, out_dir / "ppa-kernels-gallery.png", caption=(
        "What the kernels compute on one real camera image at error level 0: the image, its binary "
        "edges, the motion mask between two frames (erosion steps), and the mask flood-and-invert leaves "
        "after four operations on the image with a ring target painted in: white only on the target's "
        "rings, the rest of the image cleared.")))
    return paths


EXPERIMENT = register(Experiment(
    id="ppa-kernels-v1",
    title="PPA kernels on real images: agreement, instruction counts, chip time",
    summary=("Runs the edges, erosion-steps (proximity paper, Algorithm 1, 2 x 5 receptive "
             "fields) and flood-invert (VO paper, target extraction) kernels on the simulated "
             "SCAMP-5 with camera, brick, grass and gravel images from scikit-image, compares "
             "each with an independent numpy/scipy.ndimage implementation, checks that the "
             "fused fast path equals the instruction-by-instruction program, and estimates "
             "chip time from the instruction count. The proximity paper's Table I gives 10 us "
             "for the motion-parallax step and 54-1000 us for the erosion step count."),
    paper="proximity-estimation-on-sensor-features",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "Chip time is an estimate: instruction count at an assumed 10 MHz clock plus assumed "
        "read-out durations (focalnav.ppa.costs.CostModel); the papers measured real hardware.",
        "Analog error levels 1-3 use assumed, uncalibrated noise figures taken from open "
        "simulators (focalnav.ppa.noise); no calibrated SCAMP-5 figures are public.",
        "Images are still frames from scikit-image; the second erosion-steps frame is the "
        f"same image moved by {MOTION_PX} px, and the flood-invert target is painted in.",
        "Blur is modelled as a separable [1, 2, 1] / 4 filter; the chip's blur is only "
        "documented as approximately Gaussian.",
    ),
))
