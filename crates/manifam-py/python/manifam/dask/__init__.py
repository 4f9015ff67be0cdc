"""Evaluation on a Dask cluster: a laptop's ``LocalCluster``, or Slurm, PBS and HTCondor through
dask-jobqueue.

``DaskEvaluator(client, fn)`` is an ``evaluate`` for :func:`manifam.run`: it splits each batch into
chunks, maps ``fn`` over them on the cluster and gathers the outcomes in order::

    from dask.distributed import Client, LocalCluster
    import manifam, manifam.dask
    client = Client(LocalCluster(n_workers=4))
    result = manifam.run(space, manifam.dask.DaskEvaluator(client, simulate), "runs/sim")

``python -m manifam.dask --scheduler tcp://HOST:PORT -- CMD ARGS...`` is the same evaluator behind
the JSON Lines protocol, for ``manifam run CONFIG`` (see ``docs/distributed.md``).
"""

import itertools
import logging
import math
import uuid

from distributed.scheduler import KilledWorker

from .._outcomes import EVALUATOR_ERROR, as_dicts, call, normalize
from ._command import CommandFunction

__all__ = ["CommandFunction", "DaskEvaluator"]

log = logging.getLogger("manifam.dask")


def _evaluate_chunk(fn, thetas, seeds=None, key=None):
    # Checked on the worker, so a wrong answer fails this task like an exception does. The
    # batch's key and the chunk's seeds reach `fn` when it takes them by keyword.
    return as_dicts(normalize(call(fn, thetas, seeds=seeds, key=key), len(thetas)))


class DaskEvaluator:
    """Evaluates batches with ``fn`` on the Dask cluster of ``client``.

    ``fn(thetas)`` gets a float64 array (n, d), a chunk of the batch, and returns a bool array or
    n outcome dicts ``{"success", "score", "label"}``; it runs on the workers, so it must pickle
    (a module-level function, or an object such as :class:`CommandFunction`).

    Each batch is cut by position into chunks of ``chunk`` θ (default: one chunk per worker
    thread), each submitted as one task (``pure=False``, key
    ``manifam-<id>-<call>-<batch key>-<chunk>``, unique per call and chunk), and gathered in order,
    so outcomes do not depend on which worker ran what, or when. :func:`manifam.run` calls it
    from several threads at once, one call per batch in flight, so the chunks of several batches
    share the cluster; each call waits only for its own. Dask itself
    resubmits the tasks of a worker that dies; a chunk whose task still fails (its workers kept
    dying, ``distributed.scheduler.allowed-failures`` times, or ``fn`` raised) is resubmitted one
    θ per task, and a θ whose own task fails is recorded as ``evaluator_error``: a θ that kills
    its worker every time ends there, and the run goes on. With ``on_error="abort"`` such a θ
    raises instead (:func:`manifam.run` then stops the run, resumably).

    Called with ``seeds`` (one per θ) and ``key`` (the batch's), as :func:`manifam.run` and the
    bridge do, it passes each chunk's seeds and the key on to an ``fn`` that takes them by keyword:
    ``fn(thetas, seeds=..., key=...)``; ``fn(thetas)`` alone gets the θ only.
    """

    def __init__(self, client, fn, chunk=None, on_error="record"):
        if chunk is not None and int(chunk) < 1:
            raise ValueError(f"chunk={chunk}: give a positive number of θ per task, or None")
        if on_error not in ("record", "abort"):
            raise ValueError(f"on_error={on_error!r}: give \"record\" or \"abort\"")
        self.on_error = on_error
        self.client = client
        self.fn = fn
        self.chunk = None if chunk is None else int(chunk)
        self._id = uuid.uuid4().hex[:12]
        self._calls = itertools.count()  # next() is atomic: calls come from several threads

    def _chunk_size(self, n):
        if self.chunk is not None:
            return self.chunk
        threads = sum(self.client.nthreads().values()) or 1
        return max(1, math.ceil(n / threads))

    def _gather(self, futures):
        """Each future's ``(True, result)`` or ``(False, exception)``, in order. A result lost with
        a worker after its task finished is recomputed by Dask; ``result()`` waits for that."""
        try:
            out = []
            for f in futures:
                try:
                    out.append((True, f.result()))
                except Exception as e:  # noqa: BLE001 - any failure of the task is the θ's fault
                    out.append((False, e))
            return out
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def __call__(self, thetas, seeds=None, key=None):
        import numpy as np

        thetas = np.asarray(thetas, dtype=np.float64)
        if seeds is not None:
            seeds = np.asarray(seeds, dtype=np.uint64)
            if len(seeds) != len(thetas):
                raise ValueError(f"{len(seeds)} seeds for {len(thetas)} θ: give one seed per θ")
        part = (lambda a, b: None) if seeds is None else (lambda a, b: seeds[a:b])
        call_number = next(self._calls)
        # What the log and the task keys call this batch: its run key when given.
        batch = f"{call_number}" if key is None else f"{call_number}-{str(key).replace('/', '.')}"
        size = self._chunk_size(len(thetas))
        starts = list(range(0, len(thetas), size))
        futures = [
            self.client.submit(_evaluate_chunk, self.fn, thetas[s:s + size], part(s, s + size), key,
                               pure=False, key=f"manifam-{self._id}-{batch}-{j}")
            for j, s in enumerate(starts)
        ]
        outcomes = []
        for j, (s, (ok, got)) in enumerate(zip(starts, self._gather(futures))):
            if ok:
                outcomes.extend(got)
            else:
                outcomes.extend(self._one_by_one(batch, j, thetas[s:s + size], got,
                                                 part(s, s + size), key))
        return outcomes

    def _one_by_one(self, batch, j, chunk, error, seeds=None, key=None):
        log.warning("manifam.dask: batch %s, chunk %d failed (%s: %s); resubmitting its %d θ one per task",
                    batch, j, type(error).__name__, error, len(chunk))
        futures = [
            self.client.submit(_evaluate_chunk, self.fn, chunk[i:i + 1],
                               None if seeds is None else seeds[i:i + 1], key,
                               pure=False, key=f"manifam-{self._id}-{batch}-{j}-{i}")
            for i in range(len(chunk))
        ]
        outcomes = []
        for i, (ok, got) in enumerate(self._gather(futures)):
            if ok:
                outcomes.extend(got)
            else:
                kind = "kept killing its workers" if isinstance(got, KilledWorker) else f"failed ({type(got).__name__}: {got})"
                if self.on_error == "abort":
                    raise RuntimeError(f"manifam.dask: batch {batch}, θ {i} of chunk {j} {kind}, and on_error=\"abort\"")
                log.warning("manifam.dask: batch %s, θ %d of chunk %d %s: recorded as %s",
                            batch, i, j, kind, EVALUATOR_ERROR)
                outcomes.append({"success": False, "score": None, "label": EVALUATOR_ERROR})
        return outcomes
