"""``python3 -m manifam.worker NAME``: a Python function as a JSON Lines evaluator.

``NAME`` is ``module:function`` (importable from the current directory or ``PYTHONPATH``) or
``path/to/script.py:function`` (the script is imported, so keep its run under
``if __name__ == "__main__":``). The function gets a float64 array (n, d) and returns a bool array
or n outcome dicts, as for ``manifam.run``. This is what ``manifam resume`` starts to continue a
run begun with ``manifam.run``. An exception ends the process: manifam restarts it and retries.
A function that takes ``seeds`` by keyword (or ``**kwargs``) also gets the request's seeds (a
uint64 array, one per θ), and one that takes ``key`` the batch's key, as for ``manifam.run``.
"""

import importlib
import importlib.util
import json
import sys

import numpy as np

from ._outcomes import as_dicts, call, normalize


def load(name):
    """The function called `name` (``module:qualname`` or ``script.py:qualname``)."""
    target, _, qualname = name.rpartition(":")
    if not target or not qualname:
        raise SystemExit(f"manifam.worker: {name!r}: give module:function or script.py:function")
    if target.endswith(".py"):
        spec = importlib.util.spec_from_file_location("manifam_worker_target", target)
        module = importlib.util.module_from_spec(spec)
        sys.modules["manifam_worker_target"] = module
        spec.loader.exec_module(module)
    else:
        sys.path.insert(0, "")
        module = importlib.import_module(target)
    obj = module
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


def serve(evaluate, stdin=sys.stdin, stdout=sys.stdout):
    """Answers JSON Lines requests with `evaluate` until stdin closes."""
    for line in stdin:
        if not line.strip():
            continue
        request = json.loads(line)
        thetas = np.asarray(request["thetas"], dtype=np.float64)
        seeds = request.get("seeds")
        seeds = None if seeds is None else np.asarray(seeds, dtype=np.uint64)
        outcomes = as_dicts(normalize(call(evaluate, thetas, seeds=seeds, key=request.get("key")),
                                      len(thetas)))
        stdout.write(json.dumps({"batch": request["batch"], "outcomes": outcomes}) + "\n")
        stdout.flush()


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        raise SystemExit("usage: python3 -m manifam.worker module:function")
    serve(load(argv[0]))


if __name__ == "__main__":
    main()
