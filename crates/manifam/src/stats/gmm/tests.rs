use super::*;
use crate::rng::from_seed;
use approx::assert_relative_eq;

fn gaussian(mean: &[f64], cov: &[f64]) -> Gaussian {
    let d = mean.len();
    Gaussian::new(
        DVector::from_column_slice(mean),
        DMatrix::from_row_slice(d, d, cov),
    )
    .unwrap()
}

/// Three well-separated Gaussians in 2D with unequal weights.
fn truth() -> Gmm {
    Gmm::new(
        vec![0.5, 0.3, 0.2],
        vec![
            gaussian(&[0.0, 0.0], &[1.0, 0.3, 0.3, 0.5]),
            gaussian(&[8.0, 1.0], &[0.5, -0.2, -0.2, 1.5]),
            gaussian(&[2.0, 9.0], &[2.0, 0.0, 0.0, 0.3]),
        ],
    )
    .unwrap()
}

fn given(k: usize, m: usize) -> GmmInit {
    GmmInit::Given {
        weights: vec![1.0 / k as f64; k],
        means: (0..k).map(|i| vec![i as f64; m]).collect(),
        covariances: vec![DMatrix::identity(m, m); k],
    }
}

fn rejects(p: GmmParams, field: &str) {
    match p.validate() {
        Err(Error::Invalid { what, .. }) => assert_eq!(what, field),
        other => panic!("expected Invalid {{ what: {field} }}, got {other:?}"),
    }
}

#[test]
fn defaults_are_valid() {
    assert!(GmmParams::new(3).validate().is_ok());
    assert!(GmmParams {
        init: given(3, 2),
        ..GmmParams::new(3)
    }
    .validate()
    .is_ok());
}
#[test]
fn rejects_k_zero() {
    rejects(GmmParams::new(0), "k");
}
#[test]
fn rejects_max_iter_zero() {
    rejects(
        GmmParams {
            max_iter: 0,
            ..GmmParams::new(2)
        },
        "max_iter",
    );
}
#[test]
fn rejects_tol_zero() {
    rejects(
        GmmParams {
            tol: 0.0,
            ..GmmParams::new(2)
        },
        "tol",
    );
}
#[test]
fn rejects_tol_negative() {
    rejects(
        GmmParams {
            tol: -1e-3,
            ..GmmParams::new(2)
        },
        "tol",
    );
}
#[test]
fn rejects_tol_nan() {
    rejects(
        GmmParams {
            tol: f64::NAN,
            ..GmmParams::new(2)
        },
        "tol",
    );
}
#[test]
fn rejects_tol_infinite() {
    rejects(
        GmmParams {
            tol: f64::INFINITY,
            ..GmmParams::new(2)
        },
        "tol",
    );
}
#[test]
fn rejects_reg_covar_negative() {
    rejects(
        GmmParams {
            reg_covar: -1e-6,
            ..GmmParams::new(2)
        },
        "reg_covar",
    );
}
#[test]
fn rejects_reg_covar_nan() {
    rejects(
        GmmParams {
            reg_covar: f64::NAN,
            ..GmmParams::new(2)
        },
        "reg_covar",
    );
}
#[test]
fn rejects_reg_covar_infinite() {
    rejects(
        GmmParams {
            reg_covar: f64::INFINITY,
            ..GmmParams::new(2)
        },
        "reg_covar",
    );
}
#[test]
fn rejects_n_init_zero() {
    rejects(
        GmmParams {
            n_init: 0,
            ..GmmParams::new(2)
        },
        "n_init",
    );
}
#[test]
fn rejects_given_weights_of_wrong_length() {
    let GmmInit::Given {
        means, covariances, ..
    } = given(2, 2)
    else {
        unreachable!()
    };
    rejects(
        GmmParams {
            init: GmmInit::Given {
                weights: vec![1.0],
                means,
                covariances,
            },
            ..GmmParams::new(2)
        },
        "init.weights",
    );
}
#[test]
fn rejects_given_means_of_wrong_count() {
    let GmmInit::Given {
        weights,
        covariances,
        ..
    } = given(2, 2)
    else {
        unreachable!()
    };
    let means = vec![vec![0.0, 0.0]];
    rejects(
        GmmParams {
            init: GmmInit::Given {
                weights,
                means,
                covariances,
            },
            ..GmmParams::new(2)
        },
        "init.means",
    );
}
#[test]
fn rejects_given_means_of_unequal_length() {
    let GmmInit::Given {
        weights,
        covariances,
        ..
    } = given(2, 2)
    else {
        unreachable!()
    };
    let means = vec![vec![0.0, 0.0], vec![1.0]];
    rejects(
        GmmParams {
            init: GmmInit::Given {
                weights,
                means,
                covariances,
            },
            ..GmmParams::new(2)
        },
        "init.means",
    );
}
#[test]
fn rejects_given_covariances_of_wrong_count() {
    let GmmInit::Given { weights, means, .. } = given(2, 2) else {
        unreachable!()
    };
    let covariances = vec![DMatrix::identity(2, 2)];
    rejects(
        GmmParams {
            init: GmmInit::Given {
                weights,
                means,
                covariances,
            },
            ..GmmParams::new(2)
        },
        "init.covariances",
    );
}
#[test]
fn rejects_given_covariance_of_wrong_shape() {
    let GmmInit::Given { weights, means, .. } = given(2, 2) else {
        unreachable!()
    };
    let covariances = vec![DMatrix::identity(2, 2), DMatrix::identity(3, 3)];
    rejects(
        GmmParams {
            init: GmmInit::Given {
                weights,
                means,
                covariances,
            },
            ..GmmParams::new(2)
        },
        "init.covariances",
    );
}
#[test]
fn rejects_given_nonpositive_weight() {
    let GmmInit::Given {
        means, covariances, ..
    } = given(2, 2)
    else {
        unreachable!()
    };
    rejects(
        GmmParams {
            init: GmmInit::Given {
                weights: vec![1.0, 0.0],
                means,
                covariances,
            },
            ..GmmParams::new(2)
        },
        "init.weights",
    );
}
#[test]
fn rejects_given_weights_not_summing_to_one() {
    let GmmInit::Given {
        means, covariances, ..
    } = given(2, 2)
    else {
        unreachable!()
    };
    rejects(
        GmmParams {
            init: GmmInit::Given {
                weights: vec![0.5, 0.6],
                means,
                covariances,
            },
            ..GmmParams::new(2)
        },
        "init.weights",
    );
}

#[test]
fn fit_rejects_data_it_cannot_use() {
    let mut rng = from_seed(0);
    let small = DMatrix::from_element(2, 2, 1.0);
    assert!(matches!(
        GmmParams::new(3).fit(&small, &mut rng),
        Err(Error::Invalid { .. })
    ));
    let data = truth().sample(50, 1.0, &mut rng).0;
    // Given means of dimension 3 for 2-column data.
    let p = GmmParams {
        init: given(2, 3),
        ..GmmParams::new(2)
    };
    assert!(matches!(p.fit(&data, &mut rng), Err(Error::Invalid { .. })));
    let mut bad = data.clone();
    bad[(3, 1)] = f64::NAN;
    assert!(matches!(
        GmmParams::new(2).fit(&bad, &mut rng),
        Err(Error::Invalid { .. })
    ));
}

#[test]
fn collapse_is_a_numerical_error_not_a_panic() {
    // Two distinct points repeated: each cluster's covariance is exactly zero without a regulariser.
    let mut rows = Vec::new();
    for i in 0..20 {
        rows.extend(if i % 2 == 0 { [0.0, 0.0] } else { [3.0, 1.0] });
    }
    let data = DMatrix::from_row_slice(20, 2, &rows);
    let p = GmmParams {
        reg_covar: 0.0,
        ..GmmParams::new(2)
    };
    match p.fit(&data, &mut from_seed(1)) {
        Err(Error::Numerical { message, .. }) => {
            assert!(message.contains("reg_covar"), "{message}")
        }
        other => panic!("expected a numerical error, got {other:?}"),
    }
    // The regulariser fixes it: each component is N(point, reg·I).
    let fit = GmmParams {
        reg_covar: 1e-3,
        ..GmmParams::new(2)
    }
    .fit(&data, &mut from_seed(1))
    .unwrap();
    for g in fit.components() {
        assert_relative_eq!(
            g.cov().clone(),
            DMatrix::identity(2, 2) * 1e-3,
            epsilon = 1e-12
        );
    }
}

/// Permutation of `fit`'s components matching `truth`'s by nearest mean.
fn matching(fit: &Gmm, truth: &Gmm) -> Vec<usize> {
    truth
        .components()
        .iter()
        .map(|t| {
            (0..fit.k())
                .min_by(|&a, &b| {
                    let da = (fit.components()[a].mean() - t.mean()).norm();
                    let db = (fit.components()[b].mean() - t.mean()).norm();
                    da.total_cmp(&db)
                })
                .unwrap()
        })
        .collect()
}

#[test]
fn recovers_a_separated_mixture() {
    let truth = truth();
    let mut rng = from_seed(2);
    let (data, _) = truth.sample(6000, 1.0, &mut rng);
    let fit = GmmParams {
        n_init: 3,
        ..GmmParams::new(3)
    }
    .fit(&data, &mut rng)
    .unwrap();
    assert!(fit.converged);
    let perm = matching(&fit, &truth);
    let mut seen = perm.clone();
    seen.sort();
    assert_eq!(seen, vec![0, 1, 2]);
    // Standard errors at n·w ≥ 1200 points: means ≈ 0.04, covariances ≈ 0.06, weights ≈ 0.006.
    for (t, &f) in perm.iter().enumerate() {
        assert_relative_eq!(fit.weights()[f], truth.weights()[t], epsilon = 0.03);
        let (fg, tg) = (&fit.components()[f], &truth.components()[t]);
        assert_relative_eq!(fg.mean().clone(), tg.mean().clone(), epsilon = 0.15);
        assert_relative_eq!(fg.cov().clone(), tg.cov().clone(), epsilon = 0.25);
    }
    // The fitted likelihood beats the generating parameters' on the training data (it is the MLE).
    let truth_ll = truth.log_density_rows(&data).mean();
    assert!(fit.mean_log_likelihood >= truth_ll - 1e-3);
    assert_relative_eq!(
        fit.mean_log_likelihood,
        fit.log_density_rows(&data).mean(),
        max_relative = 1e-12
    );
}

#[test]
fn one_component_is_the_gaussian_fit() {
    let mut rng = from_seed(3);
    let (data, _) = truth().sample(500, 1.0, &mut rng);
    let fit = GmmParams {
        reg_covar: 1e-4,
        ..GmmParams::new(1)
    }
    .fit(&data, &mut rng)
    .unwrap();
    let g = Gaussian::fit(&data, 1e-4).unwrap();
    assert_relative_eq!(fit.weights()[0], 1.0, epsilon = 1e-15);
    assert_relative_eq!(
        fit.components()[0].mean().clone(),
        g.mean().clone(),
        epsilon = 1e-10
    );
    assert_relative_eq!(
        fit.components()[0].cov().clone(),
        g.cov().clone(),
        epsilon = 1e-10
    );
    // One iteration reaches the fixed point, the second sees no change.
    assert_eq!(fit.n_iter, 2);
}

#[test]
fn em_never_decreases_the_likelihood() {
    let mut rng = from_seed(4);
    let (data, _) = truth().sample(1500, 1.0, &mut rng);
    let start = given(3, 2);
    let mut last = f64::NEG_INFINITY;
    for iters in 1..8 {
        let p = GmmParams {
            max_iter: iters,
            tol: 1e-12,
            init: start.clone(),
            ..GmmParams::new(3)
        };
        let fit = p.fit(&data, &mut rng).unwrap();
        assert_eq!(fit.n_iter, iters);
        assert!(
            fit.mean_log_likelihood >= last - 1e-12,
            "iteration {iters}: {} < {last}",
            fit.mean_log_likelihood
        );
        last = fit.mean_log_likelihood;
    }
}

#[test]
fn densities_and_responsibilities_agree_with_direct_formulas() {
    let g = truth();
    let data = g.sample(300, 1.5, &mut from_seed(5)).0;
    let rows = g.log_density_rows(&data);
    let resp = g.responsibilities(&data);
    for i in 0..data.nrows() {
        let x: Vec<f64> = data.row(i).iter().copied().collect();
        let p: f64 = g
            .components()
            .iter()
            .zip(g.weights().iter())
            .map(|(c, w)| w * c.log_pdf(&x).exp())
            .sum();
        assert_relative_eq!(g.log_density(&x), p.ln(), max_relative = 1e-12);
        assert_relative_eq!(rows[i], p.ln(), max_relative = 1e-12);
        let mut best = 0;
        for j in 0..3 {
            let want = g.weights()[j] * g.components()[j].log_pdf(&x).exp() / p;
            assert_relative_eq!(resp[(i, j)], want, epsilon = 1e-12);
            if resp[(i, j)] > resp[(i, best)] {
                best = j;
            }
        }
        assert_eq!(g.predict(&x), best);
    }
}

#[test]
fn log_sum_exp_survives_far_points() {
    // exp(log N) underflows to 0 for every component this far out; log-sum-exp does not.
    let g = truth();
    let x = [1e4, -1e4];
    let ld = g.log_density(&x);
    assert!(ld.is_finite() && ld < -1e6);
    let rows = g.log_density_rows(&DMatrix::from_row_slice(1, 2, &x));
    assert_relative_eq!(rows[0], ld, max_relative = 1e-12);
    let resp = g.responsibilities(&DMatrix::from_row_slice(1, 2, &x));
    assert_relative_eq!(resp.row(0).sum(), 1.0, epsilon = 1e-12);
}

#[test]
fn inverse_and_scaled() {
    let g = truth();
    let inv = g.inverse();
    // 1/w = (2, 3.33, 5), normalised by 10.33.
    let s = 2.0 + 1.0 / 0.3 + 5.0;
    for (j, want) in [2.0 / s, (1.0 / 0.3) / s, 5.0 / s].into_iter().enumerate() {
        assert_relative_eq!(inv.weights()[j], want, max_relative = 1e-12);
    }
    assert_eq!(inv.components(), g.components());
    // Equal weights are their own inverse.
    let even = Gmm::new(vec![0.25; 4], vec![gaussian(&[0.0], &[1.0]); 4]).unwrap();
    assert_relative_eq!(
        even.inverse().weights().clone(),
        even.weights().clone(),
        epsilon = 1e-15
    );
    let scaled = g.scaled(0.5);
    for (a, b) in scaled.components().iter().zip(g.components()) {
        assert_relative_eq!(a.cov().clone(), b.cov() * 0.5, epsilon = 1e-15);
        assert_relative_eq!(a.mean().clone(), b.mean().clone());
    }
    assert_relative_eq!(scaled.weights().clone(), g.weights().clone());
}

#[test]
fn gmm_new_rejects_bad_parts() {
    let a = gaussian(&[0.0], &[1.0]);
    assert!(Gmm::new(vec![], vec![]).is_err());
    assert!(Gmm::new(vec![1.0], vec![a.clone(), a.clone()]).is_err());
    assert!(Gmm::new(vec![0.5, 0.4], vec![a.clone(), a.clone()]).is_err());
    assert!(Gmm::new(vec![1.0, 0.0], vec![a.clone(), a.clone()]).is_err());
    assert!(Gmm::new(
        vec![0.5, 0.5],
        vec![a.clone(), gaussian(&[0.0, 0.0], &[1.0, 0.0, 0.0, 1.0])]
    )
    .is_err());
    let g = Gmm::new(vec![0.5 + 4e-10, 0.5], vec![a.clone(), a]).unwrap();
    assert_relative_eq!(g.weights().sum(), 1.0, epsilon = 1e-15);
    assert!(g.mean_log_likelihood.is_nan());
}

#[test]
fn sample_follows_weights_and_is_deterministic() {
    let g = truth();
    let n = 20_000;
    let (x, labels) = g.sample(n, 1.0, &mut from_seed(6));
    assert_eq!(x.shape(), (n, 2));
    assert_eq!(labels.len(), n);
    assert!(
        labels.windows(2).all(|w| w[0] <= w[1]),
        "rows are grouped by component"
    );
    for j in 0..3 {
        let frac = labels.iter().filter(|&&l| l == j).count() as f64 / n as f64;
        // Binomial standard error ≤ 0.0036.
        assert_relative_eq!(frac, g.weights()[j], epsilon = 0.015);
    }
    let (y, labels2) = g.sample(n, 1.0, &mut from_seed(6));
    assert_eq!(labels, labels2);
    assert!(x
        .iter()
        .zip(y.iter())
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    // Draws labelled j come from component j: their mean is μⱼ.
    let rows: Vec<usize> = (0..n).filter(|&i| labels[i] == 1).collect();
    let mean1 = rows
        .iter()
        .map(|&i| x.row(i).transpose())
        .fold(DVector::zeros(2), |a, r| a + r)
        / rows.len() as f64;
    assert_relative_eq!(mean1, g.components()[1].mean().clone(), epsilon = 0.05);
    let only = g.sample_component(2, 4000, 0.25, &mut from_seed(7));
    let fitted = Gaussian::fit(&only, 0.0).unwrap();
    assert_relative_eq!(
        fitted.mean().clone(),
        g.components()[2].mean().clone(),
        epsilon = 0.05
    );
    assert_relative_eq!(
        fitted.cov().clone(),
        g.components()[2].cov() * 0.25,
        epsilon = 0.05
    );
    let (empty, none) = g.sample(0, 1.0, &mut from_seed(8));
    assert_eq!(empty.nrows(), 0);
    assert!(none.is_empty());
}

#[test]
fn fit_is_independent_of_thread_count() {
    let mut rng = from_seed(9);
    let (data, _) = truth().sample(5000, 1.0, &mut rng);
    let p = GmmParams {
        n_init: 3,
        ..GmmParams::new(4)
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| p.fit(&data, &mut from_seed(10)).unwrap())
    };
    let (a, b) = (run(1), run(3));
    let bits = |g: &Gmm| -> Vec<u64> {
        let mut v: Vec<u64> = g.weights().iter().map(|w| w.to_bits()).collect();
        for c in g.components() {
            v.extend(c.mean().iter().chain(c.cov().iter()).map(|x| x.to_bits()));
        }
        v.push(g.mean_log_likelihood.to_bits());
        v
    };
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(a.n_iter, b.n_iter);
}

#[test]
fn kmeans_plus_plus_separates_clusters() {
    let truth = truth();
    let (data, labels) = truth.sample(3000, 0.2, &mut from_seed(11));
    let found = kmeans(&data.transpose(), 3, &mut from_seed(12));
    // Each true cluster maps to one k-means label (no mixing at this separation).
    for j in 0..3 {
        let mut ls: Vec<usize> = (0..3000)
            .filter(|&i| labels[i] == j)
            .map(|i| found[i])
            .collect();
        ls.dedup();
        ls.sort();
        ls.dedup();
        assert_eq!(
            ls.len(),
            1,
            "true cluster {j} split over k-means labels {ls:?}"
        );
    }
}
