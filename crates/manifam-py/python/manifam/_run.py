"""``manifam.run`` (a Python evaluator called for each batch) and ``manifam.Run`` (ask/tell)."""

import importlib
import json
import os
import sys
from pathlib import Path

from . import _native
from ._outcomes import EVALUATOR_ERROR, normalize

DEFAULT_RETRIES = 2

# Stored as the evaluator of a run whose callable has no importable name (or of an ask/tell run
# without a command): `manifam resume` then exits with code 2, saying to resume from Python.
NOT_RESTARTABLE = {"python": {"function": None}}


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

    The batches asked for, and the results, are those of :func:`run` given the same outcomes. The
    run directory and its resume are those of ``manifam run``: creating a ``Run`` on the ``out`` of
    an unfinished run of the same configuration and seed continues it (batches already told are
    not asked again). ``close()`` (or Ctrl-C while it waits) stops it; it stays resumable.

    ``params``: a dict of pipeline hyper-parameters (the ``[pipeline]`` keys of a config file);
    ``quick``: start from the small configuration of ``manifam run --quick``; ``task``: the name
    in the outputs (default: the output directory's name); ``command``: the JSON Lines command
    that ``manifam resume`` should start to continue the run without Python.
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

    def ask(self):
        """The next batch ``(key, thetas)``; the same batch again until it is told."""
        batch = self._native.ask()
        if batch is None:
            raise RuntimeError("the run is done: call result()" if self._native.error is None else self._native.error)
        return batch

    def tell(self, key, outcomes):
        """The outcomes of batch ``key``: a bool array of n successes, or n dicts
        ``{"success", "score", "label"}``, in the order of the θ asked."""
        batch = self._native.ask()
        if batch is None:
            raise RuntimeError("the run is done: nothing to tell")
        self._native.tell(tuple(key), normalize(outcomes, len(batch[1])))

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


def _evaluate_batch(r, evaluate, key, thetas, retries, on_error="record"):
    """Calls `evaluate` like manifam calls an external worker: an exception (or an answer of the
    wrong shape) is retried up to `retries` times, then the batch's θ are evaluator_error (or,
    with ``on_error="abort"``, the exception stops the run, resumably)."""
    n = len(thetas)
    for attempt in range(retries + 1):
        try:
            return normalize(evaluate(thetas.copy()), n)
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


def run(space, evaluate, out, seed=0, params=None, threads=None, *, task=None, quick=False,
        force=False, retries=DEFAULT_RETRIES, progress=True, command=None, on_error="record"):
    """Runs the whole method with ``evaluate(thetas)`` as the evaluator and returns its :class:`Result`.

    ``evaluate`` gets a float64 array of shape (n, d), the θ of one batch inside ``space``, and
    returns a bool array of n successes or a list of n dicts ``{"success", "score", "label"}``.
    An exception (or a wrong answer) is retried ``retries`` times, then the batch's θ are
    recorded as failures labelled ``evaluator_error``, as for a crashing external worker; with
    ``on_error="abort"`` the exception stops the run instead, and calling ``run`` again after the
    fix continues it.

    ``out`` receives the run directory of ``manifam run``; calling ``run`` again with the same
    ``out``, configuration and seed continues an interrupted run (Ctrl-C stops it cleanly), and so
    does ``manifam resume out`` when ``evaluate`` is a built-in task, an importable function, or
    has a ``manifam_command`` attribute. ``threads``: the pool the numerics run on (default: all
    cores); results do not depend on it. ``params``, ``quick``, ``task``, ``force``: as for
    :class:`Run` (``task`` defaults to the built-in task's name, else the directory's name).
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
    try:
        while not r.done:
            key, thetas = r.ask()
            r._native.tell(key, _evaluate_batch(r, evaluate, key, thetas, retries, on_error))
    except BaseException:
        r.close()
        raise
    return r.result()
