"""``stereo-mapping-v1``: the stereo paper's Table 1 (17 matched points) and the 2-4-2 network.

The 17 matched feature points of Table 1 (shipped as ``focalnav/data/stereo/table1.csv``)
train the 2-4-2 network (tanh hidden, linear output, ``mapminmax`` scaling) by
back-propagation (``bp``: gradient descent with momentum and adaptive rate, MATLAB
``traingdx``), resilient propagation (``rprop``, ``trainrp``) and Levenberg-Marquardt (``lm``,
``trainlm``). Each trial reports the fit (RMS over the 17 points, px), the leave-one-out error
(px: each point predicted by a net trained on the other 16), the training time and the time
and epochs to reach an RMS of 2 px. Two classical fits are the reference: an affine map (6
parameters) and a homography (8, normalised DLT). The paper gives no error figures; it says
the trainers differ little in quality and much in time, and picks back-propagation.

Profiles: ``quick`` one seed, bp/rprop 3000 epochs, lm 100; ``full`` 5 seeds, bp/rprop 20000
epochs, lm 300. Each net fit keeps the best of 3 initialisations.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.experiments.figures import new_figure, save_png
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.learn.mlp import MLP, train_mlp
from focalnav.systems.stereo import (
    StereoConfig,
    affine_fit,
    cross_validate,
    fit_mapping,
    homography_fit,
    paper_table1,
)
from focalnav.systems.stereo.mapping import _rms

PROFILES = {"quick": {"seeds": 1, "epochs": {"bp": 3000, "rprop": 3000, "lm": 100}},
            "full": {"seeds": 5, "epochs": {"bp": 20000, "rprop": 20000, "lm": 300}}}
GOAL_PX = 2.0


def _trials(profile: str) -> Sequence[Trial]:
    prof = PROFILES["quick" if profile == "quick" else "full"]
    out = [Trial(f"{model}", {"model": model}, seed=0) for model in ("affine", "homography")]
    for method in ("bp", "rprop", "lm"):
        for seed in range(prof["seeds"]):
            out.append(Trial(f"net-{method}/seed{seed}", {"model": "net", "method": method,
                                                         "epochs": prof["epochs"][method]}, seed=seed))
    return out


def _goal_mse(net: MLP, left: np.ndarray, right: np.ndarray, rms_px: float) -> float:
    """Scaled-space MSE equal to an RMS error of ``rms_px`` split evenly over u and v."""
    conf = net.configure(left, right)
    gain = 2.0 / (conf.out_max - conf.out_min)
    return float(np.mean(gain ** 2) * rms_px ** 2 / 2.0)


def _run_trial(trial: Trial) -> list[Metric]:
    left, right = paper_table1()
    model = trial.params["model"]
    if model in ("affine", "homography"):
        fit = affine_fit if model == "affine" else homography_fit
        return [Metric("rms_px", _rms(fit(left, right)(left), right), "px", note="fit on all 17 points"),
                Metric("loo_px", cross_validate(fit, left, right), "px", note="leave-one-out")]
    method, epochs = str(trial.params["method"]), int(trial.params["epochs"])
    config = StereoConfig(method=method, epochs=epochs, min_matches=8)
    mapping = fit_mapping(left, right, config, rng=trial.seed)
    net0 = MLP.create(2, 4, 2, rng=trial.seed)
    goal = _goal_mse(net0, left, right, GOAL_PX)
    timed = train_mlp(net0, left, right, method=method, epochs=max(epochs, 1), goal=goal)
    reached = timed.stop_reason == "goal"
    full = train_mlp(net0, left, right, method=method, epochs=epochs)
    return [
        Metric("rms_px", mapping.rms_px, "px", note="2-4-2 net, best of 3 inits, all 17 points (paper: none given)"),
        Metric("loo_px", mapping.loo_px, "px", note="leave-one-out, 17 nets on 16 points"),
        Metric("train_s", full.seconds, "s", note=f"{epochs} epochs, one init"),
        Metric("goal_s", timed.seconds if reached else float("nan"), "s",
               note=f"time to RMS {GOAL_PX} px (NaN: not reached)"),
        Metric("goal_epochs", float(timed.epochs) if reached else float("nan"), "epochs",
               note=f"epochs to RMS {GOAL_PX} px"),
    ]


def _figures(rows, out_dir: Path) -> list[Path]:
    vals: dict[str, dict[str, list[float]]] = {}
    for r in rows:
        if r.metric in ("rms_px", "loo_px"):
            name = r.trial_key.split("/")[0]
            vals.setdefault(name, {}).setdefault(r.metric, []).append(r.value)
    if not vals:
        return []
    left, right = paper_table1()
    fig = new_figure(9.0, 3.6)
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    names = sorted(vals)
    x = np.arange(len(names))
    for off, metric, color in ((-0.2, "rms_px", "tab:blue"), (0.2, "loo_px", "tab:orange")):
        ax1.bar(x + off, [np.nanmean(vals[n].get(metric, [np.nan])) for n in names], 0.4,
                color=color, label={"rms_px": "fit RMS", "loo_px": "leave-one-out"}[metric])
    ax1.set_xticks(x, names, fontsize=7, rotation=30, ha="right")  # 9 pt names overlap when level
    ax1.set_xlabel("left -> right mapping")
    ax1.set_ylabel("error (px)")
    ax1.set_title("Table 1: mapping error", fontsize=9)
    ax1.legend(fontsize=7)
    net = fit_mapping(left, right, StereoConfig(min_matches=8), rng=0, cross_validation=False)
    pred = net(left)
    ax2.quiver(left[:, 0], left[:, 1], right[:, 0] - left[:, 0], right[:, 1] - left[:, 1],
               angles="xy", scale_units="xy", scale=1, color="k", width=0.004, label="Table 1: left -> right")
    ax2.plot(pred[:, 0], pred[:, 1], "o", mfc="none", color="tab:red", ms=6, label="2-4-2 net (lm)")
    ax2.invert_yaxis()
    ax2.set_xlabel("u (px)")
    ax2.set_ylabel("v (px)")
    ax2.set_title("Table 1 matches and the net's prediction", fontsize=9)
    ax2.legend(fontsize=7)
    return [save_png(fig, out_dir / "stereo-mapping-table1.png", caption=(
        "Left: the error of each left-to-right road mapping on the paper's 17 matched points of "
        "Table 1, fitted on all points (fit RMS) and predicting each point from the other 16 "
        "(leave-one-out, the honest number); lower is better. Right: the Table 1 matches as arrows "
        "from each left-image point to its right-image match, and where the 2-4-2 network maps each "
        "left point (red circles: on an arrow's head is exact)."))]


EXPERIMENT = register(Experiment(
    id="stereo-mapping-v1",
    title="Stereo: the 2-4-2 mapping network on the paper's Table 1 (17 matched points)",
    summary=("The paper trains a 2-4-2 feed-forward net (tanh hidden, linear output) on 17 "
             "matched feature points (Table 1) to map left-image pixels to right-image pixels "
             "on a flat road, and says back-propagation, RPROP and QuickProp give similar "
             "quality at different training times (no error figures). We train it by "
             "back-propagation (traingdx), RPROP and Levenberg-Marquardt and report the fit and "
             "leave-one-out errors (px) next to an affine map and a homography, and the training "
             "times."),
    paper="nn-stereo-obstacle-detection",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "The paper names its trainer only as 'Back Propagation' (MATLAB R2009a); we use "
        "traingdx-style gradient descent for it, RPROP with trainrp's defaults, and add "
        "Levenberg-Marquardt (trainlm, MATLAB's default), which the pipeline uses. QuickProp is "
        "not implemented.",
        "The paper reports no fit error; the numbers here have no paper figure beside them.",
        "Each net fit keeps the lowest-MSE of 3 Nguyen-Widrow initialisations (the paper says "
        "nothing of initialisation or restarts).",
    ),
))
