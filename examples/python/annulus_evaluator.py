#!/usr/bin/env python3
"""A complete external evaluator for manifam, speaking its JSON Lines protocol.

manifam starts `workers` copies of this program and sends each, one line at a time,

    {"batch": 17, "thetas": [[x, y, z], ...]}

and expects one line back per request, with one outcome per theta, in order:

    {"batch": 17, "outcomes": [{"success": true, "score": -0.03, "label": null}, ...]}

The task: theta = (x, y, z) in [-1, 1]^3 succeeds when (x, y) lies in the ring
0.45 <= |(x, y)| <= 0.75 and z follows the band |z - 0.5 x| < 0.3. The score is the
negated distance to the ring's middle circle; the label says why theta failed.
Replace `evaluate` with a call to your simulator or robot.

Anything written to stderr goes to manifam's log (DIR/run.log). Exit when stdin closes.
"""
import json
import math
import sys


def evaluate(theta):
    x, y, z = theta
    radius = math.hypot(x, y)
    score = -abs(radius - 0.6)
    if radius < 0.45:
        return {"success": False, "score": score, "label": "too_close"}
    if radius > 0.75:
        return {"success": False, "score": score, "label": "too_far"}
    if abs(z - 0.5 * x) >= 0.3:
        return {"success": False, "score": score, "label": "off_band"}
    return {"success": True, "score": score, "label": None}


def main():
    print("annulus evaluator ready", file=sys.stderr, flush=True)
    for line in sys.stdin:
        if not line.strip():
            continue
        request = json.loads(line)
        outcomes = [evaluate(theta) for theta in request["thetas"]]
        sys.stdout.write(json.dumps({"batch": request["batch"], "outcomes": outcomes}) + "\n")
        # One answer per request, delivered now: manifam waits for it.
        sys.stdout.flush()


if __name__ == "__main__":
    main()
