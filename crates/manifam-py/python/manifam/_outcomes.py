"""Outcomes as evaluators give them (a bool array, or dicts of the JSON Lines protocol), checked."""

import inspect

import numpy as np

EVALUATOR_ERROR = "evaluator_error"


def normalize(result, n):
    """Returns n ``(success, score, label)`` tuples from what an evaluator returned for n θ.

    Accepted: a boolean array (or sequence of bools) of length n, or a sequence of n dicts
    ``{"success": bool, "score": float or None, "label": str or None}``. Anything else raises
    ``TypeError`` or ``ValueError`` naming what was wrong.
    """
    if isinstance(result, np.ndarray):
        if result.dtype != np.bool_:
            raise TypeError(
                f"the outcomes are an array of dtype {result.dtype}: give a bool array of n "
                "successes or a list of n dicts {'success', 'score', 'label'}"
            )
        if result.shape != (n,):
            raise ValueError(f"the outcomes are an array of shape {result.shape} for {n} θ: give shape ({n},)")
        return [(bool(s), None, None) for s in result]
    try:
        items = list(result)
    except TypeError:
        raise TypeError(
            f"evaluate returned {type(result).__name__}: give a bool array of n successes "
            "or a list of n dicts {'success', 'score', 'label'}"
        ) from None
    if len(items) != n:
        raise ValueError(f"got {len(items)} outcomes for {n} θ: give one per row, in order")
    return [_one(o, i) for i, o in enumerate(items)]


def _one(o, i):
    if isinstance(o, (bool, np.bool_)):
        return (bool(o), None, None)
    if not isinstance(o, dict):
        raise TypeError(f"outcome {i} is a {type(o).__name__}: give a bool or a dict {{'success', 'score', 'label'}}")
    if "success" not in o:
        raise ValueError(f"outcome {i} has no 'success' key: {o!r}")
    success = o["success"]
    if not isinstance(success, (bool, np.bool_)):
        raise TypeError(f"outcome {i}: 'success' is {success!r}, give True or False")
    unknown = set(o) - {"success", "score", "label"}
    if unknown:
        raise ValueError(f"outcome {i} has unknown keys {sorted(unknown)}: allowed are success, score, label")
    score = o.get("score")
    if score is not None:
        score = float(score)
    label = o.get("label")
    if label is not None and not isinstance(label, str):
        raise TypeError(f"outcome {i}: 'label' is {label!r}, give a string or None")
    return (bool(success), score, label)


def as_dicts(outcomes):
    """``(success, score, label)`` tuples as the protocol's dicts."""
    return [{"success": s, "score": sc, "label": lb} for s, sc, lb in outcomes]


def _keywords(fn):
    """Which of ``seeds`` and ``key`` ``fn`` takes by keyword."""
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):  # a builtin without a signature: thetas only
        return ()
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return ("seeds", "key")
    by_keyword = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return tuple(p.name for p in params if p.name in ("seeds", "key") and p.kind in by_keyword)


def call(fn, thetas, seeds=None, key=None):
    """``fn(thetas)``, with ``seeds=`` and ``key=`` too when ``fn`` takes them by keyword (a
    parameter of that name, or ``**kwargs``)."""
    given = {"seeds": seeds, "key": key}
    return fn(thetas, **{name: given[name] for name in _keywords(fn)})
