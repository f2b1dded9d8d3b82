"""A medium-scale proximity M-N study, between the quick smoke test and the paper's 630 trainings.

``proximity-mn-study-v3``'s quick profile (4 short trials) is too small to rank the feature
masks, its full profile is cut to two masks for a 2-core machine, and the paper's design (50
trials of 10-50 s, 15 masks x 7 sizes x 3 samples x 2 sides, 1000 trainbr epochs) takes days on
one core. This script registers a variant of the same experiment -- same trial function,
metrics and figures, chip set-up v2 and the v3 driver -- on a 20-trial data set (10 train, 10
test, 10-20 s each), the four single-feature masks and M = 1111, N in {4, 12}, the left network,
one initialisation, and runs it like ``focalnav reproduce`` into a run folder with a report::

    FOCALNAV_CACHE_DIR=.cache python examples/proximity_mn_medium.py --out runs/mn-medium --epochs 30
    FOCALNAV_CACHE_DIR=.cache python examples/proximity_mn_medium.py --data full --out runs/mn-full --epochs 30

Medium: about 5 minutes of data collection and 3 minutes of training on an idle core; full (the
paper's 50-trial data set): about 15 minutes of collection and 10-15 minutes of training
(measured on chip set-up v1; set-up v2's wider egomotion search makes collection slower). With
the cache set, an interrupted run resumes (``--resume``) without recollecting or retraining.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from focalnav.experiments.proximity import mn
from focalnav.experiments.registry import Trial, register
from focalnav.experiments.runner import reproduce
from focalnav.report.html import write_report
from focalnav.systems.proximity.data import DatasetSpec

MEDIUM_SPEC = dataclasses.replace(mn.V2_FULL_SPEC, n_trials=20, n_train=10, min_duration_s=10.0,
                                  max_duration_s=20.0)
#: The paper-size data set (50 trials of 10-50 s) on chip set-up v2 with the v3 driver.
PAPER_SPEC = dataclasses.replace(DatasetSpec(), features=mn.V2_FULL_SPEC.features,
                                 driver=mn.V2_FULL_SPEC.driver, seed=mn.V2_FULL_SPEC.seed)
MASKS = ("1000", "0100", "0010", "0001", "1111")
HIDDEN = (4, 12)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="run folder (new, or one to --resume)")
    ap.add_argument("--epochs", type=int, default=60, help="trainbr epochs per network (default 60)")
    ap.add_argument("--resume", action="store_true", help="continue the run in --out")
    ap.add_argument("--data", choices=("medium", "full"), default="medium",
                    help="medium: 20 trials of 10-20 s (default); full: the paper-size 50 trials of 10-50 s")
    args = ap.parse_args(argv)
    spec = MEDIUM_SPEC if args.data == "medium" else PAPER_SPEC

    def trials(profile: str) -> list[Trial]:
        del profile
        return [Trial(key=f"left-M{mask}-N{n:02d}-s0",
                      params={"mask": mask, "n_hidden": n, "sample": 0, "side": "left", "epochs": args.epochs,
                              "trainer": "trainbr", **mn._spec_params(spec)}, seed=0)
                for mask in MASKS for n in HIDDEN]

    exp = register(dataclasses.replace(
        mn.EXPERIMENT, id=f"proximity-mn-study-{args.data}-subset-v2", trials=trials,
        title=f"Proximity networks: 5 masks x N in {{4, 12}} on the {args.data} data set (examples/)",
        departures=(*mn.EXPERIMENT.departures,
                    f"Subset (examples/proximity_mn_medium.py): {spec.n_trials} trials of "
                    f"{spec.min_duration_s:g}-{spec.max_duration_s:g} s, the left network, one "
                    f"initialisation, trainbr {args.epochs} epochs.")))
    summary = reproduce(args.out, only=[exp.id], report_writer=write_report, resume=args.resume,
                        progress=lambda e: print(e.format(), file=sys.stderr, flush=True))
    print(f"{summary.n_trials} trainings in {summary.elapsed_s:.0f} s; {summary.n_failed} failed")
    print(f"report: {summary.report_path}")
    return 0 if summary.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
