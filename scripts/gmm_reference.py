#!/usr/bin/env python3
"""Reference values for manifam's Gaussian mixture EM, produced once by scikit-learn.

Writes crates/manifam/tests/fixtures/gmm_sklearn.json, read by crates/manifam/tests/stats_reference.rs.
`datasets` holds the data (seeded NumPy draws, one sample per row); each case names its data set
and holds the hyper-parameters, the initial parameters when
EM starts from given ones, and scikit-learn's result: weights, means, covariances, n_iter,
converged, lower_bound_ (mean log-likelihood of the last E-step) and score(X) (mean
log-likelihood of the returned parameters). Cases from the default initialisation also hold the
score of 20 single-start fits (random_state 0..19).

Usage (from the repository root):
    pip install scikit-learn
    python3 scripts/gmm_reference.py
"""

import json
import pathlib
import platform

import numpy as np
import sklearn
from sklearn.mixture import GaussianMixture

OUT = pathlib.Path(__file__).resolve().parent.parent / "crates/manifam/tests/fixtures/gmm_sklearn.json"


def mixture_data(rng, n, means, scales):
    """n points from a mixture of Gaussians with random rotations, unequal weights."""
    k, d = means.shape
    weights = rng.dirichlet(np.full(k, 3.0))
    counts = rng.multinomial(n, weights)
    rows = []
    for mu, s, c in zip(means, scales, counts):
        a = rng.normal(size=(d, d)) * s
        rows.append(mu + rng.normal(size=(c, d)) @ a.T)
    x = np.vstack(rows)
    return x[rng.permutation(n)]


def result(gm, x):
    return {
        "weights": gm.weights_.tolist(),
        "means": gm.means_.tolist(),
        "covariances": gm.covariances_.tolist(),
        "n_iter": int(gm.n_iter_),
        "converged": bool(gm.converged_),
        "lower_bound": float(gm.lower_bound_),
        "score": float(gm.score(x)),
    }


def given_case(name, data, x, k, tol, max_iter, reg_covar, rng):
    d = x.shape[1]
    weights = np.full(k, 1.0 / k)
    means = x[rng.choice(x.shape[0], size=k, replace=False)]
    covariances = np.stack([np.cov(x.T, bias=True) * 0.5 + np.eye(d) * 0.1] * k)
    gm = GaussianMixture(
        n_components=k,
        covariance_type="full",
        tol=tol,
        max_iter=max_iter,
        reg_covar=reg_covar,
        n_init=1,
        weights_init=weights,
        means_init=means,
        precisions_init=np.linalg.inv(covariances),
    ).fit(x)
    return {
        "name": name,
        "data": data,
        "k": k,
        "tol": tol,
        "max_iter": max_iter,
        "reg_covar": reg_covar,
        "n_init": 1,
        "init": {"weights": weights.tolist(), "means": means.tolist(), "covariances": covariances.tolist()},
        "result": result(gm, x),
    }


def default_case(name, data, x, k, n_init, seed):
    gm = GaussianMixture(n_components=k, covariance_type="full", n_init=n_init, random_state=seed).fit(x)
    return {
        "name": name,
        "data": data,
        "k": k,
        "tol": gm.tol,
        "max_iter": gm.max_iter,
        "reg_covar": gm.reg_covar,
        "n_init": n_init,
        "init": None,
        "result": result(gm, x),
        # score(X) after one k-means initialisation, random_state 0..19: how often one start suffices.
        "single_init_scores": [
            float(GaussianMixture(n_components=k, covariance_type="full", random_state=r).fit(x).score(x))
            for r in range(20)
        ],
    }


def main():
    rng = np.random.default_rng(20210401)
    x3 = mixture_data(rng, 800, rng.normal(scale=4.0, size=(4, 3)), [1.0, 0.8, 1.5, 0.6])
    x4 = mixture_data(rng, 1500, rng.normal(scale=3.0, size=(5, 4)), [1.0, 0.7, 1.2, 0.9, 0.5])
    x2 = mixture_data(rng, 600, rng.normal(scale=2.5, size=(6, 2)), [0.6, 0.5, 0.8, 0.4, 0.7, 0.5])
    datasets = {"x3": x3, "x4": x4, "x2": x2}
    cases = [
        given_case("given_converged", "x3", x3, 4, 1e-3, 100, 1e-6, rng),
        given_case("given_tight_tol", "x4", x4, 5, 1e-8, 1000, 1e-6, rng),
        given_case("given_capped", "x2", x2, 6, 1e-3, 7, 1e-3, rng),
        default_case("default_init_3d_restarts", "x3", x3, 4, 5, 0),
        default_case("default_init_4d_restarts", "x4", x4, 5, 5, 0),
        default_case("default_init_2d_restarts", "x2", x2, 6, 3, 0),
    ]
    fixture = {
        "generator": "scripts/gmm_reference.py",
        "scikit_learn": sklearn.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "datasets": {name: x.tolist() for name, x in datasets.items()},
        "cases": cases,
    }
    OUT.write_text(json.dumps(fixture) + "\n")
    for c in cases:
        r = c["result"]
        print(f"{c['name']}: n_iter={r['n_iter']} converged={r['converged']} score={r['score']:.6f}")
    print(f"wrote {OUT.name} (scikit-learn {sklearn.__version__}, numpy {np.__version__})")


if __name__ == "__main__":
    main()
