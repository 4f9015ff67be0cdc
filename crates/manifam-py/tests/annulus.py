"""The test task: the 3-D annulus of examples/python/annulus_evaluator.py, vectorised.

θ = (x, y, z) in [-1, 1]³ succeeds when 0.45 <= |(x, y)| <= 0.75 and |z - 0.5 x| < 0.3; the score
is the negated distance to the ring's middle circle, the label says why θ failed. Every route of
the tests (callback, ask/tell, Dask, the command with the bridge) calls this one function, so any
difference between their outputs comes from manifam, not from arithmetic.
"""

import sys

import numpy as np

import manifam

SPACE = manifam.Space([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0], names=["x", "y", "z"])
TASK = "annulus3"
SEED = 1
PARAMS = {"c_succ_rate": 0.9}
# What `manifam resume` starts to continue a run of `evaluate`.
COMMAND = [sys.executable, "-m", "manifam.worker", "annulus:evaluate"]


def evaluate(thetas):
    x, y, z = thetas[:, 0], thetas[:, 1], thetas[:, 2]
    radius = np.hypot(x, y)
    score = -np.abs(radius - 0.6)
    out = []
    for r, s, xi, zi in zip(radius, score, x, z):
        if r < 0.45:
            label = "too_close"
        elif r > 0.75:
            label = "too_far"
        elif abs(zi - 0.5 * xi) >= 0.3:
            label = "off_band"
        else:
            label = None
        out.append({"success": label is None, "score": float(s), "label": label})
    return out
