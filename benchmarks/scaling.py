"""Throughput of the runner's backends on a sweep of many short tasks.

The tasks are trials of a real registered experiment (default ``ppa-kernels-v1``, quick
profile: PPA kernels on rendered images, about 0.1 s each), repeated under new keys so that the
sweep has ``--tasks`` of them. Each backend runs the same tasks; the script prints tasks per
second and the ratio to the in-process baseline measured in the same run::

    .venv/bin/python benchmarks/scaling.py                 # 48 tasks; in-process, 1 and 2
                                                           # local workers, local Ray (2 CPUs)
    .venv/bin/python benchmarks/scaling.py --tasks 96 --workers 1 2 4 --ray-cpus 4

Worker start-up (starting the pool, starting Ray) is timed separately and left out of the
throughput; each backend first runs one warm-up task per worker (module imports). The pool is
started with ``spawn`` here (``--start-method``), so that its workers do not inherit the
in-process baseline's warm ``lru_cache`` s (a forked pool would, which flatters it): every
backend computes the experiment's cached images itself, as it would in a real run. On a machine
shared with other jobs the ratios are noisy: run it twice.
"""

from __future__ import annotations

import argparse
import os
import time

from focalnav.experiments import registry
from focalnav.experiments.backends import Backend, InProcessBackend, LocalPoolBackend
from focalnav.experiments.registry import Trial


def sweep(exp_id: str, n_tasks: int) -> list[Trial]:
    base = list(registry.get(exp_id).trials("quick"))
    return [Trial(f"{t.key}/rep{i // len(base)}", t.params, t.seed)
            for i, t in zip(range(n_tasks), base * (n_tasks // len(base) + 1), strict=False)]


def timed(backend: Backend, exp_id: str, tasks: list[Trial], warm: int) -> tuple[float, int]:
    exp = registry.get(exp_id)
    list(backend.run(exp, tasks[:warm]))  # warm-up: imports, caches, worker start
    t0 = time.perf_counter()
    results = list(backend.run(exp, tasks))
    dt = time.perf_counter() - t0
    failed = [r for r in results if r.status != "ok"]
    if failed:
        raise SystemExit(f"{len(failed)} tasks failed, e.g. {failed[0].error}")
    return dt, len(results)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--experiment", default="ppa-kernels-v1")
    ap.add_argument("--tasks", type=int, default=48)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--ray-cpus", type=int, default=2, help="0: skip Ray")
    ap.add_argument("--start-method", default="spawn", choices=("spawn", "fork", "forkserver"))
    args = ap.parse_args()
    tasks = sweep(args.experiment, args.tasks)
    print(f"{len(tasks)} tasks of {args.experiment}; {os.cpu_count()} CPUs visible")
    rows: list[tuple[str, float, float]] = []

    def bench(name: str, make: type | object, warm: int) -> None:
        t0 = time.perf_counter()
        backend = make() if callable(make) else make
        try:
            dt, n = timed(backend, args.experiment, tasks, warm)
        finally:
            backend.close()
        startup = time.perf_counter() - t0 - dt
        rows.append((name, n / dt, startup))
        print(f"  {name:<22} {n / dt:7.2f} tasks/s  ({dt:6.2f} s; start-up and warm-up"
              f" {startup:5.2f} s)", flush=True)

    bench("in-process", InProcessBackend, 1)
    for w in args.workers:
        bench(f"local pool, {w} worker{'s' if w > 1 else ''}",
              lambda w=w: LocalPoolBackend(w, start_method=args.start_method), w)
    if args.ray_cpus:
        try:
            from focalnav.experiments.backends import RayBackend

            bench(f"ray, {args.ray_cpus} CPUs", lambda: RayBackend(workers=args.ray_cpus),
                  args.ray_cpus)
        except Exception as exc:  # Ray missing: say so, keep the local numbers
            print(f"  ray: skipped ({exc})")
    base = rows[0][1]
    print("throughput relative to in-process:")
    for name, rate, _ in rows:
        print(f"  {name:<22} x{rate / base:5.2f}")


if __name__ == "__main__":
    main()
