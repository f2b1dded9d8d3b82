"""A second held-out draw for ``vofail-prediction-v6`` (issue 16): does its margin hold?

v6's held-out courses 401-404 are the first four candidates of 401-420 that the v6 draw rule
(:func:`~focalnav.systems.vofail.courses.accepts_test_course_v6`, both labels' minority class
>= 10 % of a course's patches) accepted. This script takes the NEXT four accepted candidates
(405 onwards, in order; rejected ones listed) and scores them with v6's full-profile trials
exactly as they are -- same training and validation courses, subsets, seeds, CNN settings and
baselines; only the test courses differ -- so the CNNs it trains are v6's (with
``FOCALNAV_CACHE_DIR`` holding v6's run, they are read back, not retrained). The method is not
changed; the draw and this script were committed before it first ran.

Run (about 15-25 min on 2 idle cores with v6's cache; courses are driven in ``--workers``
processes)::

    FOCALNAV_CACHE_DIR=cache python examples/vofail_second_draw.py --workers 2 --out draw2.json

Prints, per label, each method's balanced accuracy mean +- population std over the 4 courses
x 3 training seeds and the CNN's margin over the best non-oracle baseline per seed and pooled.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def _balance(seed: int) -> tuple[int, bool]:
    from focalnav.experiments.vofail.dataset import course
    from focalnav.systems.vofail.courses import accepts_test_course_v6

    d = course(seed, 100.0)
    return seed, bool(accepts_test_course_v6(d.labels("since-restart"), d.labels("local")))


def draw(workers: int) -> tuple[list[int], list[int]]:
    """The next ``TEST_N_V6`` candidates after v6's held-out courses that the v6 rule accepts,
    in candidate order, and the candidates before the last accepted one that it rejected."""
    from focalnav.systems.vofail.courses import TEST_CANDIDATES_V6, TEST_COURSE_SEEDS_V6, TEST_N_V6

    todo = [c for c in TEST_CANDIDATES_V6 if c > max(TEST_COURSE_SEEDS_V6)]
    accepted, rejected = [], []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        while todo and len(accepted) < TEST_N_V6:
            batch, todo = todo[:workers], todo[workers:]
            for c, ok in pool.map(_balance, batch):  # in candidate order
                if len(accepted) < TEST_N_V6:
                    (accepted if ok else rejected).append(c)
    return accepted, rejected


def _score(args: tuple) -> tuple[str, int, dict]:
    from focalnav.experiments.registry import Trial
    from focalnav.experiments.vofail import prediction as vp

    trial, test = args
    t = Trial(key=trial.key, seed=trial.seed, params={**trial.params, "test": list(test)})
    r = vp.run_prediction(*vp._key(t))
    return str(t.params["label"]), int(t.seed), vp.summarise(r["courses"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default="")
    a = ap.parse_args(argv)
    from focalnav.experiments.vofail import prediction as vp

    accepted, rejected = draw(a.workers)
    print(f"second draw: accepted {accepted}, rejected {rejected}", flush=True)
    trials = [t for t in vp._trials("full")]
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        rows = list(pool.map(_score, [(t, tuple(accepted)) for t in trials]))
    result = {"accepted": accepted, "rejected": rejected, "labels": {}}
    for label in vp.LABELS:
        per_seed = {s: summ for lab, s, summ in rows if lab == label}
        bal = {m: [per_seed[s][m]["balanced_accuracy"] for s in sorted(per_seed)] for m in vp.METHODS}
        margins = [per_seed[s]["cnn"]["balanced_accuracy"] - max(per_seed[s][b]["balanced_accuracy"]
                                                                 for b in vp.BASELINES) for s in sorted(per_seed)]
        result["labels"][label] = {"balanced_accuracy_per_seed": bal, "margin_per_seed": margins}
        print(f"{label}:")
        for m in vp.METHODS:
            print(f"  {m:<18s} {np.mean(bal[m]):.3f} (seeds {', '.join(f'{v:.3f}' for v in bal[m])})")
        best = max(vp.BASELINES, key=lambda b: np.mean(bal[b]))
        print(f"  CNN - best baseline per seed: {', '.join(f'{v:+.3f}' for v in margins)}; mean over seeds of"
              f" the CNN {np.mean(bal['cnn']):.3f} - {best} {np.mean(bal[best]):.3f} ="
              f" {np.mean(bal['cnn']) - np.mean(bal[best]):+.3f} (acceptance >= +0.03)")
    if a.out:
        from focalnav.core.output import write_text_atomic
        write_text_atomic(a.out, json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
