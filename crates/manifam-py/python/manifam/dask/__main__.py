"""``python -m manifam.dask (--scheduler tcp://HOST:PORT | --local N) [--chunk N] -- CMD ARGS...``

A JSON Lines evaluator for ``manifam run CONFIG`` that evaluates on a Dask cluster: each request
from manifam is one batch, cut into chunks and mapped over the cluster's workers, each of which
keeps one long-lived process of ``CMD ARGS...`` (itself a JSON Lines evaluator). ``--local N``
starts a ``LocalCluster`` of N single-threaded worker processes on 127.0.0.1, without a dashboard.
Exits when stdin closes (manifam closes it at the end of the run), closing the cluster it started.
Everything but the protocol's answers goes to stderr, which manifam writes to ``run.log``.
"""

import argparse
import json
import sys


def parse(argv):
    p = argparse.ArgumentParser(prog="python -m manifam.dask", description=__doc__.split("\n\n")[1])
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--scheduler", metavar="ADDRESS", help="address of a running Dask scheduler")
    where.add_argument("--local", type=int, metavar="N", help="start a LocalCluster of N workers")
    p.add_argument("--chunk", type=int, metavar="N", help="θ per task (default: one chunk per worker thread)")
    p.add_argument("command", nargs="+", metavar="CMD", help="the JSON Lines evaluator each worker runs (after --)")
    args = p.parse_args(argv)
    if args.local is not None and args.local < 1:
        p.error(f"--local {args.local}: give at least one worker")
    return args


def main(argv=None):
    args = parse(sys.argv[1:] if argv is None else argv)
    protocol = sys.stdout
    sys.stdout = sys.stderr  # Dask's messages must not mix with the answers
    from distributed import Client, LocalCluster

    from . import CommandFunction, DaskEvaluator

    cluster = None
    if args.local is not None:
        cluster = LocalCluster(n_workers=args.local, threads_per_worker=1, host="127.0.0.1",
                               dashboard_address=None, processes=True)
        client = Client(cluster)
    else:
        client = Client(args.scheduler)
    try:
        evaluate = DaskEvaluator(client, CommandFunction(args.command), chunk=args.chunk)
        for line in sys.stdin:
            if not line.strip():
                continue
            request = json.loads(line)
            # The batch's key and the θ's seeds go on to the workers' processes.
            seeds = request.get("seeds")
            outcomes = (evaluate(request["thetas"], seeds=seeds, key=request.get("key"))
                        if request["thetas"] else [])
            protocol.write(json.dumps({"batch": request["batch"], "outcomes": outcomes}) + "\n")
            protocol.flush()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


if __name__ == "__main__":
    main()
