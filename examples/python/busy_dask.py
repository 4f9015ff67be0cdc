"""How busy a Dask cluster stays over a whole run through ``manifam.run`` and ``DaskEvaluator``,
with candidates built one at a time (``concurrent_candidates = 1``) and concurrently (the
default 6).

The cluster is one in-process worker with WORKERS threads (default 32) on 127.0.0.1; each θ takes
50 ms (a sleep, then ring6's outcome), so no real cores are needed. The task is ring6 with the
quick parameters and a grid of four k (one round of four candidates), as in
``crates/manifam/examples/busy_workers.rs``. Busy fraction = worker time spent on θ (50 ms × the
evaluations) / (WORKERS × the run's wall time), over the whole run, step 1 included. Every
setting must give the same model.json and samples.csv.

    python examples/python/busy_dask.py [WORKERS [CONCURRENCY ...]]
"""

import sys
import tempfile
import time
from pathlib import Path

import manifam
import manifam.dask

PER_THETA = 0.05


def slow_ring6(thetas):
    """ring6's outcomes, after 50 ms per θ (the θ of a chunk one after another)."""
    time.sleep(PER_THETA * len(thetas))
    return manifam.task("ring6").evaluate(thetas)


def main():
    from distributed import Client, LocalCluster

    args = [int(a) for a in sys.argv[1:]]
    workers = args[0] if args else 32
    settings = args[1:] or [1, 6]
    task = manifam.task("ring6")
    cluster = LocalCluster(n_workers=1, threads_per_worker=workers, processes=False,
                           dashboard_address=None)
    client = Client(cluster)
    outputs = []
    print(f"{workers} Dask worker threads, {PER_THETA * 1000:.0f} ms per θ")
    print("concurrency  evaluations  wall_s  busy_fraction")
    with tempfile.TemporaryDirectory() as tmp:
        for c in settings:
            out = Path(tmp) / f"c{c}"
            params = {"search": "grid", "k_set": [3, 5, 7, 9], "concurrent_candidates": c}
            start = time.perf_counter()
            result = manifam.run(task.space, manifam.dask.DaskEvaluator(client, slow_ring6), out,
                                 seed=7, params=params, quick=True, task="ring6", progress=False)
            wall = time.perf_counter() - start
            n = result.summary["evaluations"]
            print(f"{c:>11}  {n:>11}  {wall:>6.1f}  {PER_THETA * n / (workers * wall):>13.3f}")
            outputs.append([(out / f).read_bytes() for f in ("model.json", "samples.csv")])
    client.close()
    cluster.close()
    assert all(o == outputs[0] for o in outputs), "the settings gave different outputs"
    print("same model.json and samples.csv for every concurrency")


if __name__ == "__main__":
    main()
