"""``manifam.run`` (a Python evaluator called for each batch) and ``manifam.Run`` (ask/tell)."""

import importlib
import json
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from . import _native
from ._outcomes import EVALUATOR_ERROR, call, normalize

DEFAULT_RETRIES = 2

# Stored as the evaluator of a run whose callable has no importable name (or of an ask/tell run
# without a command): `manifam resume` then exits with code 2, saying to resume from Python.
NOT_RESTARTABLE = {"python": {"function": None}}


class Batch(tuple):
    """A batch waiting for outcomes. It unpacks as ``key, thetas`` and has ``key`` (text, stable
    across resume, e.g. ``"refine/m4/k5/i2/b0"``), ``thetas`` (float64, shape (n, d)) and ``seeds``
    (uint64, shape (n,): one seed per θ, below 2**53, for stochastic simulators; see
    ``manifam::batch``)."""

    def __new__(cls, key, thetas, seeds):
        batch = super().__new__(cls, (key, thetas))
        batch.key, batch.thetas, batch.seeds = key, thetas, seeds
        return batch

    def __repr__(self):
        return f"Batch(key={self.key!r}, n={len(self.thetas)})"


class Result:
    """A finished run: ``family`` (the winning :class:`Family`, None if no candidate reached the
    target success rate), ``summary`` (``summary.json`` as a dict) and ``out`` (the directory)."""

    def __init__(self, out):
        self.out = Path(out)
        self.summary = json.loads((self.out / "summary.json").read_text())
        model = self.out / "model.json"
        self.family = _native.Family.load(str(model)) if self.summary.get("best") else None

    def __repr__(self):
        return f"Result(out={str(self.out)!r}, best={self.summary.get('best')!r})"


def _command_spec(command, retries, on_error="record"):
    spec = {"command": list(command), "workers": 1, "timeout_s": 60.0, "retries": retries}
    if on_error != "record":  # the default is not stored, as in a config file
        spec["on_error"] = on_error
    return {"command": spec}


def _builtin_task(evaluate):
    if isinstance(evaluate, _native.Task):
        return evaluate
    owner = getattr(evaluate, "__self__", None)
    if isinstance(owner, _native.Task) and getattr(evaluate, "__name__", "") == "evaluate":
        return owner
    return None


def _importable_name(fn):
    """``module:qualname`` (or ``/path/script.py:qualname`` for a script's function) if `fn` can be
    imported back by that name, else None."""
    module, qualname = getattr(fn, "__module__", None), getattr(fn, "__qualname__", None)
    if not module or not qualname or "<" in qualname:
        return None
    if module == "__main__":
        path = getattr(sys.modules.get("__main__"), "__file__", None)
        return f"{os.path.abspath(path)}:{qualname}" if path else None
    try:
        obj = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError):
        return None
    return f"{module}:{qualname}" if obj is fn else None


def evaluator_spec(evaluate, retries=DEFAULT_RETRIES, on_error="record"):
    """What the run directory records as its evaluator, so that ``manifam resume`` can start it:
    a built-in task by name; a callable's ``manifam_command`` attribute (a command speaking the
    JSON Lines protocol); an importable function through ``<this python> -m manifam.worker NAME``."""
    builtin = _builtin_task(evaluate)
    if builtin is not None:
        return {"builtin": {"name": builtin.name}}
    command = getattr(evaluate, "manifam_command", None)
    if command:
        return _command_spec(command, retries, on_error)
    name = _importable_name(evaluate)
    if name is not None:
        # This interpreter, by its path: `python3` on PATH may be another one, without manifam.
        return _command_spec([sys.executable, "-m", "manifam.worker", name], retries, on_error)
    return NOT_RESTARTABLE


class Run:
    """A run whose batches you evaluate yourself (a robot, an external scheduler)::

        r = manifam.Run(space, "runs/robot", seed=0)
        while not r.done:
            key, thetas = r.ask()          # thetas: float64 array (n, d)
            r.tell(key, outcomes)          # a bool array or n dicts {"success", "score", "label"}
        result = r.result()

    The run builds the candidates of a round concurrently (``concurrent_candidates``), so several
    batches can wait for outcomes at once: each :meth:`ask` returns the next batch not returned
    before, :meth:`pending` every batch waiting, :meth:`batches` each new batch until the run
    ends (for a loop that hands them to other threads), and :meth:`tell` takes them in any
    order, from any thread. Each batch (a :class:`Batch`) carries ``seeds``, one per θ. The batches asked for,
    and the results, are those of :func:`run` given the same outcomes, whatever the order of the
    tells. The run directory and its resume are those of ``manifam run``: creating a ``Run`` on
    the ``out`` of an unfinished run of the same configuration and seed continues it (batches
    already recorded are not asked again). ``close()`` (or Ctrl-C while it waits) stops it; it
    stays resumable.

    ``params``: a dict of pipeline hyper-parameters (the ``[pipeline]`` keys of a config file);
    ``quick``: start from the small configuration of ``manifam run --quick``; ``task``: the name
    in the outputs (default: the output directory's name); ``command``: the JSON Lines command
    that ``manifam resume`` should start to continue the run without Python; ``threads``: the
    pool the numerics run on (default: the cores, but at least ``concurrent_candidates``, since a
    candidate holds a thread while its batch is out; results do not depend on it).
    """

    def __init__(self, space, out, seed=0, params=None, *, task=None, quick=False, threads=None,
                 force=False, progress=True, command=None, evaluator=None, slice_dims=None):
        if evaluator is None:
            evaluator = NOT_RESTARTABLE if command is None else _command_spec(command, DEFAULT_RETRIES)
        self._dim = space.dim
        self._native = _native.Run(
            space,
            os.fspath(out),
            int(seed),
            None if params is None else json.dumps(params),
            task or Path(os.fspath(out)).resolve().name,
            json.dumps(evaluator),
            quick=quick,
            threads=threads,
            force=force,
            quiet=not progress,
            slice_dims=slice_dims,
        )

    @property
    def done(self):
        """Whether the run has ended: finished (call :meth:`result`) or stopped."""
        return self._native.done

    @property
    def out(self):
        """The run directory."""
        return Path(self._native.out)

    def ask(self, timeout=None):
        """The next batch waiting for outcomes that neither ``ask`` nor :meth:`pending` returned
        before, as a :class:`Batch` (``key, thetas = r.ask()``), waiting for the run to ask for
        one. Raises ``RuntimeError`` once the run is done. With ``timeout`` (seconds), returns None
        if no new batch came in that time: while batches you were given are not told, the run may
        need their outcomes before it asks for anything new, so without a timeout a single
        thread must tell them first (or use :meth:`pending`)."""
        batch = self._native.ask(timeout)
        if batch is None:
            if self._native.done:
                raise RuntimeError("the run is done: call result()" if self._native.error is None
                                   else self._native.error)
            return None
        return Batch(*batch)

    def batches(self):
        """Yields each batch the run asks for, as a :class:`Batch`, once, as soon as it is asked
        for, until the run ends: for a loop that hands the batches to other threads (or robots),
        which :meth:`tell` them in any order. Unlike :meth:`ask` it does not raise when the run
        ends while it waits, which, with tells from other threads, is how every run ends; call
        :meth:`result` afterwards (it raises the error that stopped the run, if any)."""
        while True:
            batch = self._native.ask()
            if batch is None:
                return
            yield Batch(*batch)

    def pending(self):
        """Every batch waiting for outcomes (told or not asked yet), in the order the run asked
        for them, as :class:`Batch` es; waits until there is one. An empty list once the run is
        done."""
        return [Batch(*b) for b in self._native.pending()]

    def tell(self, key, outcomes):
        """The outcomes of batch ``key``: a bool array of n successes, or n dicts
        ``{"success", "score", "label"}``, in the order of the θ asked. Batches may be told in
        any order, from any thread. Returns once the run has asked for another batch, or ended,
        or while other batches wait for outcomes, so that :attr:`done` is exact after it."""
        key = str(key)
        n = self._native.size(key)
        # An unknown key: the native call says which batches are waiting.
        self._native.tell(key, [] if n is None else normalize(outcomes, n))

    def log(self, message):
        """Appends a line to the run's ``run.log``."""
        self._native.log(str(message))

    def result(self):
        """The :class:`Result` of the finished run."""
        if not self._native.done:
            raise RuntimeError("the run is not done: ask() and tell() until done")
        if self._native.error is not None:
            raise RuntimeError(self._native.error)
        return Result(self.out)

    def close(self):
        """Stops the run if it is still going; it stays resumable."""
        self._native.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _evaluate_batch(r, evaluate, batch, retries, on_error="record"):
    """Calls `evaluate` like manifam calls an external worker: an exception (or an answer of the
    wrong shape) is retried up to `retries` times, then the batch's θ are evaluator_error (or,
    with ``on_error="abort"``, the exception stops the run, resumably)."""
    key, thetas, n = batch.key, batch.thetas, len(batch.thetas)
    for attempt in range(retries + 1):
        try:
            return normalize(call(evaluate, thetas.copy(), seeds=batch.seeds.copy(), key=key), n)
        except Exception as e:  # noqa: BLE001 - a failing evaluator must not stop the run
            what = f"{type(e).__name__}: {e}"
            if attempt < retries:
                r.log(f"evaluate, batch {key}: {what}; retrying ({attempt + 1} of {retries} retries)")
            elif on_error == "abort":
                r.log(f"evaluate, batch {key}: {what}; on_error=\"abort\": the run stops, resumably")
                raise
            else:
                r.log(f"evaluate, batch {key}: {what}; giving up: its {n} θ are recorded as {EVALUATOR_ERROR}")
    return [(False, None, EVALUATOR_ERROR)] * n


# Threads calling `evaluate`: at most one per batch in flight, which is at most the run's pool
# threads; more batches than this wait their turn.
MAX_CALLS = 64


def run(space, evaluate, out, seed=0, params=None, threads=None, *, task=None, quick=False,
        force=False, retries=DEFAULT_RETRIES, progress=True, command=None, on_error="record"):
    """Runs the whole method with ``evaluate(thetas)`` as the evaluator and returns its :class:`Result`.

    ``evaluate`` gets a float64 array of shape (n, d), the θ of one batch inside ``space``, and
    returns a bool array of n successes or a list of n dicts ``{"success", "score", "label"}``.
    If it takes a keyword argument ``seeds`` (or ``key``, or ``**kwargs``), it also gets the
    batch's seeds (uint64, one per θ, for a stochastic simulator) and its key (text, e.g.
    ``"refine/m4/k5/i2/b0"``), both stable across resume; ``evaluate(thetas)`` alone works too.
    The run builds the candidates of a round concurrently (``concurrent_candidates``, default
    6), so ``evaluate`` is called from several threads at once, one call per batch in flight:
    it must be thread-safe, and one that waits (for a cluster, a robot) lets the other batches
    go on. Results do not depend on the order in which calls return.

    An exception (or a wrong answer) is retried ``retries`` times, then the batch's θ are
    recorded as failures labelled ``evaluator_error``, as for a crashing external worker; with
    ``on_error="abort"`` the exception stops the run instead (as does an exception that is not
    an ``Exception``, such as ``KeyboardInterrupt``), is raised here, and calling ``run`` again
    after the fix continues it.

    ``out`` receives the run directory of ``manifam run``; calling ``run`` again with the same
    ``out``, configuration and seed continues an interrupted run (Ctrl-C stops it cleanly; calls
    in flight then return in the background, their outcomes unrecorded), and so does ``manifam
    resume out`` when ``evaluate`` is a built-in task, an importable function, or has a
    ``manifam_command`` attribute. ``threads``: the pool the numerics run on (default: the
    cores, at least ``concurrent_candidates``); results do not depend on it. ``params``,
    ``quick``, ``task``, ``force``: as for :class:`Run` (``task`` defaults to the built-in task's
    name, else the directory's name).
    """
    if on_error not in ("record", "abort"):
        raise ValueError(f"on_error={on_error!r}: give \"record\" or \"abort\"")
    builtin = _builtin_task(evaluate)
    spec = (evaluator_spec(evaluate, retries, on_error) if command is None
            else _command_spec(command, retries, on_error))
    r = Run(
        space, out, seed, params,
        task=task or (builtin.name if builtin is not None else None),
        quick=quick, threads=threads, force=force, progress=progress, evaluator=spec,
        slice_dims=builtin.slice_dims if builtin is not None else None,
    )
    stopping, failure = threading.Event(), []

    def stop(e):
        failure.append(e)
        stopping.set()
        r.close()

    def work(batch):
        try:
            outcomes = _evaluate_batch(r, evaluate, batch, retries, on_error)
            r._native.tell(batch.key, outcomes, wait=False)
        except BaseException as e:  # noqa: BLE001 - stops the run; raised by the main thread
            if not stopping.is_set():  # else: the run stopped meanwhile, nothing to tell
                stop(e)

    calls = ThreadPoolExecutor(max_workers=MAX_CALLS, thread_name_prefix="manifam-evaluate")
    try:
        for batch in r.batches():
            calls.submit(work, batch)
    except BaseException:
        stopping.set()
        r.close()
        calls.shutdown(wait=False, cancel_futures=True)
        raise
    calls.shutdown(wait=not failure, cancel_futures=True)
    if failure:
        raise failure[0]
    return r.result()
