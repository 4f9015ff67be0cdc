#!/usr/bin/env python3
"""GMM (k = 7) and PCA on 20,000 × 13 points: manifam against scikit-learn on identical data.

Generates the data once (seeded NumPy: a 7-component mixture), writes it to a temporary file,
runs manifam's divan benchmark `stats` on that file (MANIFAM_BENCH_STATS_DATA) and times
scikit-learn's GaussianMixture and PCA on the same array with the same k, tol, reg_covar,
max_iter and n_init, then prints a side-by-side table of medians and the ratio.

Two GMM fits are timed: from each library's default k-means initialisation (different random
streams, so the EM iteration counts may differ; the counts are printed), and from one shared
deterministic start (equal weights, means at rows i·n/k, every covariance the covariance of all
the data), where both run the same EM path.

Usage (from the repository root):
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python3 scripts/bench_stats_vs_sklearn.py [--repeats 10] [--rounds 2] [--threads 1]

Unsetting OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE lets OpenBLAS pick its kernels for this CPU, so
NumPy is measured at its best. With --rounds > 1 the Rust and Python measurements alternate,
so load from other processes affects both sides alike; medians are over all rounds.
"""

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import sklearn
import threadpoolctl
from sklearn.decomposition import PCA
from sklearn.mixture import GaussianMixture

N, D, K = 20_000, 13, 7
UNITS = {"ns": 1e-9, "µs": 1e-6, "us": 1e-6, "ms": 1e-3, "s": 1.0}
ROWS = [
    ("GMM fit, k-means++ init", "gmm_fit_kmeans_20000x13_k7", "gmm_kmeans"),
    ("GMM fit, shared start", "gmm_fit_given_20000x13_k7", "gmm_given"),
    ("GMM log-density (E-step)", "gmm_log_density_20000x13_k7", "gmm_score"),
    ("PCA fit", "pca_fit_20000x13", "pca"),
]


def make_data(seed):
    rng = np.random.default_rng(seed)
    counts = rng.multinomial(N, np.full(K, 1.0 / K))
    rows = []
    for c in counts:
        mean = rng.uniform(-6, 6, size=D)
        a = rng.uniform(-1, 1, size=(D, D))
        cov = a @ a.T + 0.1 * np.eye(D)
        rows.append(rng.multivariate_normal(mean, cov, size=c))
    return np.vstack(rows)[rng.permutation(N)]


def shared_start(x):
    n = x.shape[0]
    cov = np.cov(x.T, bias=True)
    return np.full(K, 1.0 / K), x[[i * n // K for i in range(K)]], np.stack([np.linalg.inv(cov)] * K)


def median_time(f, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return times


def sklearn_round(x, repeats, seed0, iters):
    w, m, p = shared_start(x)
    out = {}
    fits = []

    def kmeans_fit():
        fits.append(GaussianMixture(K, tol=1e-3, reg_covar=1e-6, max_iter=100, n_init=1,
                                    random_state=seed0 + len(fits)).fit(x))

    out["gmm_kmeans"] = median_time(kmeans_fit, repeats)
    iters.setdefault("gmm_kmeans", []).extend(f.n_iter_ for f in fits)
    given = []

    def given_fit():
        given.append(GaussianMixture(K, tol=1e-3, reg_covar=1e-6, max_iter=100, n_init=1,
                                     weights_init=w, means_init=m, precisions_init=p).fit(x))

    out["gmm_given"] = median_time(given_fit, repeats)
    iters.setdefault("gmm_given", []).extend(f.n_iter_ for f in given)
    g = fits[0]
    out["gmm_score"] = median_time(lambda: g.score_samples(x), repeats * 2)
    out["pca"] = median_time(lambda: PCA(n_components=D).fit(x), repeats * 2)
    return out


def parse_divan(text):
    out = {}
    for line in text.splitlines():
        m = re.search(r"(\w+_\d+x\d+\w*)\s+(\S+)\s*(ns|µs|us|ms|s)\s*│\s*(\S+)\s*(ns|µs|us|ms|s)\s*│\s*(\S+)\s*(ns|µs|us|ms|s)", line)
        if m:
            out[m.group(1)] = float(m.group(6)) * UNITS[m.group(7)]
    return out


def rust_round(path, target_dir, threads):
    env = dict(os.environ, MANIFAM_BENCH_STATS_DATA=path)
    if threads:
        env["RAYON_NUM_THREADS"] = str(threads)
    if target_dir:
        env["CARGO_TARGET_DIR"] = target_dir
    cmd = ["cargo", "bench", "-q", "-p", "manifam", "--bench", "stats", "--", "gmm", "pca"]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    iters = {}
    for key, pat in [("gmm_kmeans", "gmm_fit_kmeans"), ("gmm_given", "gmm_fit_given")]:
        m = re.search(pat + r": n_iter = (\d+)", res.stderr)
        if m:
            iters[key] = int(m.group(1))
    return parse_divan(res.stdout), iters, res.stdout


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=10, help="scikit-learn fits per round (default 10)")
    ap.add_argument("--rounds", type=int, default=2, help="alternating Rust/Python rounds (default 2)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--threads", type=int, default=None,
                    help="threads for both sides (RAYON_NUM_THREADS and the BLAS pool); default: all cores")
    ap.add_argument("--target-dir", default=os.environ.get("CARGO_TARGET_DIR"))
    args = ap.parse_args()

    x = make_data(args.seed)
    print(f"scikit-learn {sklearn.__version__}, numpy {np.__version__}, python {sys.version.split()[0]}")
    blas = [(i["internal_api"], i["version"], i["num_threads"]) for i in threadpoolctl.threadpool_info()]
    print(f"BLAS: {blas}; OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', 'unset')}, "
          f"OPENBLAS_L2_SIZE={os.environ.get('OPENBLAS_L2_SIZE', 'unset')}")
    print(f"data: {N} × {D}, seed {args.seed}; k = {K}, tol 1e-3, reg_covar 1e-6, max_iter 100, n_init 1; "
          f"threads: {args.threads or os.cpu_count()} per side")

    sk_times, rs_times = {}, {}
    sk_iters, rs_iters = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "stats_bench_data.txt")
        with open(path, "w") as f:
            f.write(f"{N} {D}\n")
            np.savetxt(f, x, fmt="%.17g")
        for r in range(args.rounds):
            medians, iters, raw = rust_round(path, args.target_dir, args.threads)
            for key, value in medians.items():
                rs_times.setdefault(key, []).append(value)
            for key, value in iters.items():
                rs_iters.setdefault(key, []).append(value)
            if r == 0:
                print(raw)
            with threadpoolctl.threadpool_limits(limits=args.threads):
                sk_round = sklearn_round(x, args.repeats, 1000 * r, sk_iters)
            for key, values in sk_round.items():
                sk_times.setdefault(key, []).extend(values)

    print(f"{'operation':28} {'manifam':>12} {'scikit-learn':>14} {'speed-up':>9}   EM iterations (manifam / sklearn)")
    for label, rust_key, sk_key in ROWS:
        if rust_key not in rs_times or sk_key not in sk_times:
            continue
        ours = statistics.median(rs_times[rust_key])
        theirs = statistics.median(sk_times[sk_key])
        it = ""
        if sk_key in sk_iters:
            it = f"{rs_iters.get(sk_key, ['?'])[0]} / median {statistics.median(sk_iters[sk_key]):g}"
        print(f"{label:28} {ours * 1e3:9.2f} ms {theirs * 1e3:11.2f} ms {theirs / ours:8.2f}×   {it}")


if __name__ == "__main__":
    main()
