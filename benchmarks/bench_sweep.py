"""Sweep throughput: the fig3 sweep (energy engine) with 1 and 2 local workers (joblib) and
on a 2-worker Dask LocalCluster, in one run. Prints episodes per second and the parallel
efficiency of each (episodes/s divided by workers x the 1-worker rate).

The first worker start pays for imports and the compiled kernels; each configuration is
warmed up once on a small sweep before it is timed, so the figures are steady-state.

Run: .venv/bin/python benchmarks/bench_sweep.py [--quick]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

from auralservo.experiments.paper import load_experiment_sweep  # noqa: E402
from auralservo.experiments.sweep import Sweep, run_sweep  # noqa: E402


def timed(sweep: Sweep, **kw) -> float:
    t0 = time.perf_counter()
    result = run_sweep(sweep, progress=False, **kw)
    seconds = time.perf_counter() - t0
    assert len(result.rows) == len(sweep)
    return len(sweep) / seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the quick fig3 grid (54 episodes)")
    args = ap.parse_args()
    sweep = load_experiment_sweep("fig3", quick=args.quick)
    warm = load_experiment_sweep("fig3", quick=True)
    print(f"fig3 sweep, energy engine: {len(sweep)} episodes of "
          f"{sweep.scenario['duration']:g} s simulated ({os.cpu_count()} cores)")
    rates = {}
    for workers in (1, 2):
        timed(warm, workers=workers)
        rates[f"joblib, {workers} worker{'s' * (workers > 1)}"] = (workers,
                                                                   timed(sweep, workers=workers))
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        timed(warm, scheduler=client)
        rates["Dask LocalCluster, 2 workers"] = (2, timed(sweep, scheduler=client))
    base = rates["joblib, 1 worker"][1]
    print(f"{'configuration':32s} {'episodes/s':>10s} {'efficiency':>10s}")
    for name, (workers, rate) in rates.items():
        print(f"{name:32s} {rate:10.1f} {rate / (workers * base):10.2f}")


if __name__ == "__main__":
    main()
