#!/usr/bin/env python3
"""A straightforward NumPy + scikit-learn implementation of the paper's algorithm (Sun, King and
Pollard 2021, Algorithms 1 and 2), evaluating the ring6 test task in-process.

It mirrors manifam's `paper` variant with the default parameters (the same plan, sample counts,
max-std downsampling, binary search over r, literal SS), so its run time can be set next to the
Rust pipeline's for the same work. Usage:

    python3 scripts/paper_pipeline.py [--seed 1] [--repeats 3]

Prints evaluations, wall time and the shares of it spent fitting (downsampling + PCA + EM in the
refinement loop, and PCA + EM alone).
"""
import argparse
import math
import time

import numpy as np
from sklearn.decomposition import PCA
from sklearn.mixture import GaussianMixture

P = dict(n_stratified=10_000, max_stratified=50_000, n_initial=1_000, n_sample=1_000, s=2.0,
         n_sub=1_000, max_fit_points=4_000, n_refine=1_000, max_refine_iterations=4,
         eps_w_std=0.02, eps_w_diff=0.01, c=0.97, eps=0.02, r_min=0.2, r_max=1.0,
         n_probe=400, max_probes=8, n_validate=1_000, n_test=1_000, n_showcase=1_000)


def ring6(theta):
    """manifam's ring6 (crates/manifam/src/testfns/ring.rs), vectorised."""
    x, y = theta[:, 0] - 0.5, theta[:, 1] - 0.5
    rho = np.hypot(x, y)
    phi = np.mod(np.arctan2(y, x), 2 * np.pi)
    ok = (np.abs(rho - 0.3) <= 0.04) & (np.abs(theta[:, 4] - (0.5 + 0.25 * np.sin(phi))) <= 0.08)
    ok &= (theta[:, 2] >= 0.1) & (theta[:, 2] <= 0.9) & (theta[:, 3] >= 0.1) & (theta[:, 3] <= 0.9)
    ok &= (theta[:, 5] >= 0.3) & (theta[:, 5] <= 0.7)
    return ok


class Run:
    def __init__(self, seed, d=6):
        self.rng = np.random.default_rng(seed)
        self.d = d
        self.evals = 0
        self.fit_seconds = 0.0
        self.em_seconds = 0.0
        self.all_succ = []

    def evaluate(self, theta):
        inside = np.all((theta >= 0.0) & (theta <= 1.0), axis=1)  # out of bounds: failure
        ok = np.zeros(len(theta), bool)
        ok[inside] = ring6(theta[inside])
        self.evals += len(theta)
        self.all_succ.append(theta[ok])
        return ok


def lhs(n, d, rng):
    u = (rng.random((n, d)) + np.argsort(rng.random((n, d)), axis=0)) / n
    return u


def max_std_downsample(x, n_sub):
    """Greedy subset of maximal total standard deviation (paper §3.4.2), Welford updates."""
    n = len(x)
    if n <= n_sub:
        return np.arange(n)
    first = int(np.argmax(((x - x.mean(0)) ** 2).sum(1)))
    chosen = [first]
    taken = np.zeros(n, bool)
    taken[first] = True
    mean = x[first].copy()
    m2 = np.zeros(x.shape[1])
    for c in range(1, n_sub):
        delta = x - mean
        var = (m2 + c / (c + 1) * delta ** 2) / (c + 1)
        score = np.sqrt(var).sum(1)
        score[taken] = -np.inf
        p = int(np.argmax(score))
        chosen.append(p)
        taken[p] = True
        dp = x[p] - mean
        mean += dp / (c + 1)
        m2 += dp * (x[p] - mean)
    return np.array(chosen)


class FullPca:
    """PCA keeping all d directions (scikit-learn's full-rank fit), used through the first m;
    the others are the lost directions of SS."""

    def __init__(self, theta, m):
        full = PCA().fit(theta)
        self.mean_, self.components_, self.m = full.mean_, full.components_, m

    def transform(self, x):
        return (x - self.mean_) @ self.components_[: self.m].T

    def lost(self, x):
        return (x - self.mean_) @ self.components_[self.m:].T

    def inverse_transform(self, z):
        return z @ self.components_[: self.m] + self.mean_


def sample_gmm(gm, weights, n, scale, rng):
    counts = rng.multinomial(n, weights / weights.sum())
    out = [rng.multivariate_normal(gm.means_[i], scale * gm.covariances_[i], size=c) for i, c in enumerate(counts) if c]
    return np.vstack(out)


def build_candidate(run, initial, m, k):
    old = np.zeros((0, run.d))
    new = initial
    w_old = None
    for it in range(P["max_refine_iterations"]):
        t0 = time.perf_counter()
        theta = np.vstack([old, new[max_std_downsample(new, P["n_sub"])]])
        if len(theta) > P["max_fit_points"]:
            theta = theta[max_std_downsample(theta, P["max_fit_points"])]
        t1 = time.perf_counter()
        pca = FullPca(theta, m)
        z = pca.transform(theta)
        gm = GaussianMixture(k, covariance_type="full", reg_covar=1e-6, max_iter=100, random_state=int(run.rng.integers(2**31))).fit(z)
        run.fit_seconds += time.perf_counter() - t0
        run.em_seconds += time.perf_counter() - t1
        inv = 1.0 / gm.weights_
        zs = sample_gmm(gm, inv, P["n_refine"], 1.0, run.rng)
        ts = pca.inverse_transform(zs)
        ok = run.evaluate(ts)
        new, old = ts[ok], theta
        w = np.sort(gm.weights_)
        even = np.max(np.abs(gm.weights_ - 1.0 / k)) < P["eps_w_std"]
        stalled = w_old is not None and np.abs(w_old - w).sum() <= P["eps_w_diff"]
        if even or stalled or len(new) == 0:
            break
        w_old = w

    def rate(r, n):
        ts = pca.inverse_transform(sample_gmm(gm, gm.weights_, n, r, run.rng))
        return run.evaluate(ts).mean()

    c, eps = P["c"], P["eps"]
    r = P["r_max"]
    probes = 1
    if rate(r, P["n_probe"]) < c - eps:
        probes += 1
        if rate(P["r_min"], P["n_probe"]) < c - eps:
            return dict(m=m, k=k, r=P["r_min"], kept=False, pca=pca, gm=gm)
        lo, hi, r = P["r_min"], P["r_max"], P["r_min"]
        while probes < P["max_probes"]:
            mid = 0.5 * (lo + hi)
            v = rate(mid, P["n_probe"])
            probes += 1
            if v >= c - eps:
                lo = r = mid
            else:
                hi = mid
            if abs(v - c) < eps:
                break
    v = rate(r, P["n_validate"])
    return dict(m=m, k=k, r=r, kept=v >= c - eps, rate=v, pca=pca, gm=gm)


def ss(cand, test):
    pca, gm, r = cand["pca"], cand["gm"], cand["r"]
    f = pca.transform(test)
    inside = np.full(len(test), np.inf)
    for mu, cov in zip(gm.means_, gm.covariances_):
        diff = f - mu
        inside = np.minimum(inside, np.einsum("ij,jk,ik->i", diff, np.linalg.inv(cov), diff) / r)
    g = pca.lost(test)
    sd = g.std(0)
    outside = (((g - g.mean(0)) ** 2) / np.where(sd > 0, sd, np.inf)).sum()
    return inside.sum() + outside


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    d = 6
    times = []
    for rep in range(args.repeats):
        run = Run(args.seed + rep, d)
        t0 = time.perf_counter()
        initial = []
        done = 0
        while True:
            u = lhs(P["n_stratified"], d, run.rng)
            ok = run.evaluate(u)
            initial.append(u[ok])
            done += len(u)
            if sum(len(a) for a in initial) >= 2 or done >= P["max_stratified"]:
                break
        initial = np.vstack(initial)
        while len(initial) < P["n_initial"]:
            mu, cov = initial.mean(0), np.cov(initial.T, bias=True) + 1e-6 * np.eye(d)
            ts = run.rng.multivariate_normal(mu, P["s"] * cov, size=P["n_sample"])
            initial = np.vstack([initial, ts[run.evaluate(ts)]])
        cands = [build_candidate(run, initial, m, 7) for m in range(1, 7)]
        test_now = np.vstack(run.all_succ)
        test_now = test_now[max_std_downsample(test_now, P["n_test"])]
        kept = [c for c in cands if c["kept"]]
        if kept:
            best_m = min(kept, key=lambda c: ss(c, test_now))["m"]
            cands += [build_candidate(run, initial, best_m, k) for k in (5, 9, 11)]
        allsucc = np.vstack(run.all_succ)
        test = allsucc[max_std_downsample(allsucc, P["n_test"])]
        kept = [c for c in cands if c["kept"]]
        best = min(kept, key=lambda c: ss(c, test)) if kept else None
        if best is not None:
            run.evaluate(best["pca"].inverse_transform(sample_gmm(best["gm"], best["gm"].weights_, P["n_showcase"], 1.0, run.rng)))
        dt = time.perf_counter() - t0
        times.append(dt)
        print(f"run {rep}: {run.evals} evaluations, {dt:.2f} s, downsampling + PCA + EM in refinement {100 * run.fit_seconds / dt:.0f} % "
              f"(PCA + EM alone {100 * run.em_seconds / dt:.0f} %), "
              f"{len(cands)} candidates, best {None if best is None else (best['m'], best['k'], round(best['r'], 3))}")
    print(f"median {np.median(times):.2f} s")


if __name__ == "__main__":
    main()
