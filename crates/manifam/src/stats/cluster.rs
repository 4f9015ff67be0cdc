//! Well-separated groups by single linkage, a Gaussian-mixture start that gives every group
//! its own components, and the directions that separate groups.
//!
//! # Groups
//! Single-linkage clustering cut at a threshold is the same as cutting the long edges of the
//! Euclidean minimum spanning tree (Gower and Ross, 1969). [`minimum_spanning_tree`] builds the
//! tree with Prim's algorithm in O(n²) time and O(n) memory (dense: no index structure, fine for
//! n ≤ ~5 000); [`UnionFind`] joins the ends of the edges kept, and [`canonical`] numbers the
//! resulting groups 0, 1, … by decreasing size (ties: the group holding the smaller first row
//! index first), so labels do not depend on the row order within a group.

//! # Start for EM
//! [`grouped_start`] splits k components over the groups (one per group while k allows, the rest
//! in proportion to √size, largest remainder first; with more groups than k the k largest are
//! kept and the rest join their nearest kept group), fits a k_g-component mixture to each group by
//! k-means++ EM, and concatenates them with weights (group share) × (within-group weight). EM on
//! all the data then starts from a state in which a small but separate group has a component of
//! its own, instead of one a k-means++ draw over the whole set may never give it.
//!
//! The pipeline does not use single linkage: on the built-in 3-mode tasks the modes are disjoint
//! only in 4 of the 12 or 16 coordinates, and in Ω or any PCA of it single linkage finds one
//! group (docs/method.md). It groups by a segment test instead (`pipeline::groups`) and uses
//! [`grouped_start`] and [`separating_directions`] with those groups.
//!
//! ```
//! use manifam::stats::cluster::{canonical, minimum_spanning_tree, UnionFind};
//! use nalgebra::DMatrix;
//! // Two blobs of points on a line, 0.0–0.9 and 5.0–5.9: cutting the tree's edges longer than
//! // 1 leaves two groups.
//! let data = DMatrix::from_fn(20, 1, |i, _| if i < 10 { 0.1 * i as f64 } else { 5.0 + 0.1 * (i - 10) as f64 });
//! let mut sets = UnionFind::new(data.nrows());
//! for (a, b, length) in minimum_spanning_tree(&data) {
//!     if length <= 1.0 {
//!         sets.union(a, b);
//!     }
//! }
//! let labels = canonical(&sets.roots());
//! assert_eq!(labels[0], labels[9]);
//! assert_ne!(labels[0], labels[10]);
//! ```

use crate::error::Result;
use crate::rng::Rng;
use crate::stats::{GmmInit, GmmParams};
use nalgebra::{DMatrix, DVector};

fn dist2(data: &DMatrix<f64>, i: usize, j: usize) -> f64 {
    (0..data.ncols())
        .map(|c| (data[(i, c)] - data[(j, c)]).powi(2))
        .sum()
}

/// The Euclidean minimum spanning tree of the rows, by Prim's algorithm from row 0: n − 1 edges
/// (parent, child, length) in the order added. Ties go to the smaller row index.
pub fn minimum_spanning_tree(data: &DMatrix<f64>) -> Vec<(usize, usize, f64)> {
    let n = data.nrows();
    if n < 2 {
        return Vec::new();
    }
    // Rows as contiguous slices: the O(n²) loop is over them.
    let rows: Vec<Vec<f64>> = (0..n)
        .map(|i| data.row(i).iter().copied().collect())
        .collect();
    let d2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
    let mut in_tree = vec![false; n];
    let mut best = vec![f64::INFINITY; n];
    let mut parent = vec![0usize; n];
    let mut edges = Vec::with_capacity(n - 1);
    let mut cur = 0;
    in_tree[0] = true;
    for _ in 1..n {
        let mut next = usize::MAX;
        let mut next_d = f64::INFINITY;
        for j in 0..n {
            if in_tree[j] {
                continue;
            }
            let v = d2(&rows[cur], &rows[j]);
            if v < best[j] {
                best[j] = v;
                parent[j] = cur;
            }
            if best[j] < next_d {
                next_d = best[j];
                next = j;
            }
        }
        in_tree[next] = true;
        edges.push((parent[next], next, next_d.sqrt()));
        cur = next;
    }
    edges
}

/// Disjoint sets over 0..n (union by smaller root, path halving): joining two sets keeps the
/// smaller root, so the roots do not depend on the order of the joins within a set.
#[derive(Debug, Clone)]
pub struct UnionFind {
    parent: Vec<usize>,
}

impl UnionFind {
    /// n singletons.
    pub fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n).collect(),
        }
    }
    /// The root of `i`'s set (its smallest member).
    pub fn find(&mut self, mut i: usize) -> usize {
        let p = &mut self.parent;
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    /// Joins the sets of `a` and `b`.
    pub fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        self.parent[ra.max(rb)] = ra.min(rb);
    }
    /// Every element's root, in order.
    pub fn roots(&mut self) -> Vec<usize> {
        (0..self.parent.len()).map(|i| self.find(i)).collect()
    }
}

/// Relabels `raw` (any ids below `raw.len()`) as 0, 1, … by decreasing group size, ties by
/// first row.
pub fn canonical(raw: &[usize]) -> Vec<usize> {
    let n = raw.len();
    let mut size = vec![0usize; n.max(1)];
    let mut first = vec![usize::MAX; n.max(1)];
    for (i, &g) in raw.iter().enumerate() {
        size[g] += 1;
        first[g] = first[g].min(i);
    }
    let mut ids: Vec<usize> = (0..size.len()).filter(|&g| size[g] > 0).collect();
    ids.sort_by(|&a, &b| size[b].cmp(&size[a]).then(first[a].cmp(&first[b])));
    let mut map = vec![0usize; size.len()];
    for (new, &g) in ids.iter().enumerate() {
        map[g] = new;
    }
    raw.iter().map(|&g| map[g]).collect()
}

/// Moves every row of a group not in `keep` to the group of its nearest row in a kept group.
fn absorb(data: &DMatrix<f64>, labels: &mut [usize], keep: &[bool]) {
    let n = labels.len();
    let kept: Vec<usize> = (0..n).filter(|&i| keep[labels[i]]).collect();
    let moved: Vec<(usize, usize)> = (0..n)
        .filter(|&i| !keep[labels[i]])
        .map(|i| {
            let j = kept
                .iter()
                .copied()
                .min_by(|&a, &b| dist2(data, i, a).total_cmp(&dist2(data, i, b)))
                .expect("one group is kept");
            (i, labels[j])
        })
        .collect();
    for (i, g) in moved {
        labels[i] = g;
    }
}

/// Components per group: one each while `k` allows (largest groups first), the rest in
/// proportion to √size by largest remainder (ties to the larger group). Groups beyond `k` get 0.
pub fn allocate(sizes: &[usize], k: usize) -> Vec<usize> {
    let g = sizes.len().min(k);
    let mut out = vec![0usize; sizes.len()];
    if g == 0 {
        return out;
    }
    for o in out.iter_mut().take(g) {
        *o = 1;
    }
    let rest = k - g;
    let root: Vec<f64> = sizes[..g].iter().map(|&s| (s as f64).sqrt()).collect();
    let total: f64 = root.iter().sum();
    let exact: Vec<f64> = root.iter().map(|r| rest as f64 * r / total).collect();
    let mut given = 0;
    for i in 0..g {
        let f = exact[i].floor() as usize;
        out[i] += f;
        given += f;
    }
    let mut order: Vec<usize> = (0..g).collect();
    order.sort_by(|&a, &b| {
        (exact[b] - exact[b].floor())
            .total_cmp(&(exact[a] - exact[a].floor()))
            .then(a.cmp(&b))
    });
    for &i in order.iter().take(rest - given) {
        out[i] += 1;
    }
    out
}

/// A [`GmmInit::Given`] start for a `k`-component EM on `data` (n × m) that gives each group of
/// `labels` (0 = largest, as from [`canonical`]) its own components (see the module docs).
/// `fit` supplies the within-group EM settings (its `k` and `init` are replaced).
/// Errors when a within-group fit fails (a group with fewer rows than its components).
pub fn grouped_start(
    data: &DMatrix<f64>,
    labels: &[usize],
    k: usize,
    fit: &GmmParams,
    rng: &mut Rng,
) -> Result<GmmInit> {
    assert_eq!(labels.len(), data.nrows(), "one label per row");
    let groups = labels.iter().max().map_or(0, |g| g + 1);
    let mut labels = labels.to_vec();
    if groups > k {
        let keep: Vec<bool> = (0..groups).map(|g| g < k).collect();
        absorb(data, &mut labels, &keep);
    }
    let groups = groups.min(k);
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); groups];
    for (i, &g) in labels.iter().enumerate() {
        members[g].push(i);
    }
    let sizes: Vec<usize> = members.iter().map(Vec::len).collect();
    let mut share = allocate(&sizes, k);
    // A group cannot hold more components than rows: the excess goes to the largest groups.
    let mut excess: usize = share
        .iter()
        .zip(&sizes)
        .map(|(s, n)| s.saturating_sub(*n))
        .sum();
    for (s, n) in share.iter_mut().zip(&sizes) {
        *s = (*s).min(*n);
    }
    for (s, n) in share.iter_mut().zip(&sizes) {
        let add = excess.min(n - *s);
        *s += add;
        excess -= add;
    }
    if excess > 0 {
        return Err(crate::error::Error::invalid(
            "data",
            format!(
                "{} rows cannot support k = {k} components: lower k",
                data.nrows()
            ),
        ));
    }
    let n = data.nrows() as f64;
    let (mut weights, mut means, mut covariances) = (
        Vec::with_capacity(k),
        Vec::with_capacity(k),
        Vec::with_capacity(k),
    );
    for (g, idx) in members.iter().enumerate() {
        let sub = data.select_rows(idx);
        let inner = GmmParams {
            k: share[g],
            init: GmmInit::KMeansPlusPlus,
            ..fit.clone()
        };
        let gmm = inner.fit(&sub, rng)?;
        for (w, c) in gmm.weights().iter().zip(gmm.components()) {
            weights.push(w * idx.len() as f64 / n);
            means.push(c.mean().iter().copied().collect());
            covariances.push(c.cov().clone());
        }
    }
    let sum: f64 = weights.iter().sum();
    for w in weights.iter_mut() {
        *w /= sum;
    }
    Ok(GmmInit::Given {
        weights,
        means,
        covariances,
    })
}

/// The directions that separate the groups of `labels` (0, 1, …) among the rows of `data`
/// (n × d): an orthonormal basis of the span of the group means' deviations from the overall
/// mean, the eigenvectors of the between-group scatter B = Σ_g (n_g/n)(μ_g − μ)(μ_g − μ)ᵀ with
/// eigenvalue at least `min_ratio` × the largest (at most g − 1, by decreasing eigenvalue), as
/// rows; `min_ratio` > 0 drops the directions of small groups whose means sit close to the
/// others (fragments rather than modes). A basis that keeps
/// them holds every group mean exactly: a model in it can place a component at each group,
/// while a direction it loses is filled in at the overall mean, which for a small group may lie
/// outside it. (Fisher's discriminants W⁻¹B span a different space in general and lose that.)
/// Deterministic; each row's largest coefficient is positive.
pub fn separating_directions(
    data: &DMatrix<f64>,
    labels: &[usize],
    min_ratio: f64,
) -> DMatrix<f64> {
    assert_eq!(labels.len(), data.nrows(), "one label per row");
    let (n, d) = data.shape();
    let groups = labels.iter().max().map_or(0, |g| g + 1);
    if groups < 2 {
        return DMatrix::zeros(0, d);
    }
    let mut means = DMatrix::<f64>::zeros(groups, d);
    let mut size = vec![0usize; groups];
    for (i, &g) in labels.iter().enumerate() {
        size[g] += 1;
        for j in 0..d {
            means[(g, j)] += data[(i, j)];
        }
    }
    let total = data.row_mean();
    let mut between = DMatrix::<f64>::zeros(d, d);
    let mut dev = DVector::zeros(d);
    for g in (0..groups).filter(|&g| size[g] > 0) {
        for j in 0..d {
            dev[j] = means[(g, j)] / size[g] as f64 - total[j];
        }
        between.syger(size[g] as f64 / n as f64, &dev, &dev, 1.0);
    }
    between.fill_upper_triangle_with_lower_triangle();
    let eig = nalgebra::SymmetricEigen::new(between);
    let mut order: Vec<usize> = (0..d).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let top = eig.eigenvalues[order[0]].max(0.0);
    let rows: Vec<DVector<f64>> = order
        .iter()
        .take(groups - 1)
        .filter(|&&i| eig.eigenvalues[i] >= min_ratio.max(1e-9) * top && top > 0.0)
        .map(|&i| {
            let v = eig.eigenvectors.column(i).into_owned();
            let pivot = (0..d).fold(0, |p, j| if v[j].abs() > v[p].abs() { j } else { p });
            if v[pivot] < 0.0 {
                -v
            } else {
                v
            }
        })
        .collect();
    DMatrix::from_fn(rows.len(), d, |r, j| rows[r][j])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::from_seed;
    use rand::Rng as _;
    use rand_distr::StandardNormal;

    fn blobs(centres: &[(f64, f64, usize)], sd: f64, seed: u64) -> (DMatrix<f64>, Vec<usize>) {
        let mut rng = from_seed(seed);
        let n: usize = centres.iter().map(|c| c.2).sum();
        let mut data = DMatrix::zeros(n, 2);
        let mut truth = Vec::with_capacity(n);
        let mut row = 0;
        for (g, &(x, y, count)) in centres.iter().enumerate() {
            for _ in 0..count {
                data[(row, 0)] = x + sd * rng.sample::<f64, _>(StandardNormal);
                data[(row, 1)] = y + sd * rng.sample::<f64, _>(StandardNormal);
                truth.push(g);
                row += 1;
            }
        }
        (data, truth)
    }

    #[test]
    fn the_tree_of_points_on_a_line_joins_neighbours() {
        let data = DMatrix::from_row_slice(4, 1, &[0.0, 3.0, 1.0, 7.0]);
        let mut e = minimum_spanning_tree(&data);
        assert_eq!(e.len(), 3);
        e.sort_by(|a, b| a.2.total_cmp(&b.2));
        let total: f64 = e.iter().map(|x| x.2).sum();
        approx::assert_relative_eq!(total, 7.0, epsilon = 1e-12);
        assert_eq!((e[0].0.min(e[0].1), e[0].0.max(e[0].1)), (0, 2));
    }

    #[test]
    fn union_find_keeps_the_smallest_member_as_root() {
        let mut sets = UnionFind::new(6);
        sets.union(4, 5);
        sets.union(5, 2);
        sets.union(1, 3);
        assert_eq!(sets.roots(), vec![0, 1, 2, 1, 2, 2]);
        assert_eq!(canonical(&sets.roots()), vec![2, 1, 0, 1, 0, 0]);
    }

    #[test]
    fn separating_directions_find_a_low_variance_gap() {
        // Two groups spread widely along x (sd 1) but apart along y by 0.6 (sd 0.05): PCA ranks
        // y after x; the separating direction is y (up to the sampling error of the means in x).
        let mut rng = from_seed(7);
        let n = 4000;
        let data = DMatrix::from_fn(n, 3, |i, j| {
            let z: f64 = rng.sample(StandardNormal);
            match j {
                0 => z,
                1 => (if i < 3000 { 0.0 } else { 0.6 }) + 0.05 * z,
                _ => 0.3 * z,
            }
        });
        let labels: Vec<usize> = (0..n).map(|i| usize::from(i >= 3000)).collect();
        let dirs = separating_directions(&data, &labels, 0.0);
        assert_eq!(dirs.shape(), (1, 3));
        approx::assert_relative_eq!(dirs[(0, 1)], 1.0, epsilon = 0.02);
        assert_eq!(separating_directions(&data, &vec![0; n], 0.0).nrows(), 0);
        // Three groups give two orthonormal directions.
        let labels3: Vec<usize> = (0..n)
            .map(|i| {
                if i < 3000 {
                    0
                } else if i < 3500 {
                    1
                } else {
                    2
                }
            })
            .collect();
        let mut data3 = data.clone();
        for i in 3500..n {
            data3[(i, 2)] += 2.0;
        }
        let d3 = separating_directions(&data3, &labels3, 0.0);
        assert_eq!(d3.nrows(), 2);
        approx::assert_relative_eq!(
            &d3 * d3.transpose(),
            DMatrix::identity(2, 2),
            epsilon = 1e-10
        );
        // A group of 2 points whose mean sits 0.01 from the rest adds nothing above a 5 % ratio.
        let mut labels4 = labels.clone();
        labels4[0] = 2;
        labels4[1] = 2;
        let mut data4 = data.clone();
        data4[(0, 2)] = 0.01;
        data4[(1, 2)] = 0.01;
        assert_eq!(separating_directions(&data4, &labels4, 0.05).nrows(), 1);
        assert_eq!(separating_directions(&data4, &labels4, 0.0).nrows(), 2);
    }

    #[test]
    fn allocation_gives_every_group_one_then_follows_the_square_root() {
        assert_eq!(allocate(&[900, 100], 4), vec![3, 1]); // 1 + 1, then 2 · (30, 10)/40 = (1.5, 0.5)
        assert_eq!(allocate(&[500, 300, 40], 3), vec![1, 1, 1]);
        assert_eq!(allocate(&[500, 300, 40, 10], 2), vec![1, 1, 0, 0]);
        assert_eq!(allocate(&[100], 7), vec![7]);
        for k in 1..12 {
            assert_eq!(allocate(&[800, 150, 50], k).iter().sum::<usize>(), k);
        }
    }

    #[test]
    fn the_start_puts_a_component_on_the_small_group() {
        let (data, truth) = blobs(&[(0.0, 0.0, 600), (1.0, 0.0, 300), (0.5, 1.0, 40)], 0.05, 4);
        let p = GmmParams::new(5);
        let init = grouped_start(&data, &truth, 5, &p, &mut from_seed(5)).unwrap();
        let GmmInit::Given { weights, means, .. } = &init else {
            panic!("a given start")
        };
        assert_eq!(weights.len(), 5);
        approx::assert_relative_eq!(weights.iter().sum::<f64>(), 1.0, epsilon = 1e-12);
        let near_small = means
            .iter()
            .zip(weights)
            .filter(|(m, _)| (m[0] - 0.5).abs() < 0.1 && (m[1] - 1.0).abs() < 0.1)
            .map(|(_, w)| *w)
            .sum::<f64>();
        approx::assert_relative_eq!(near_small, 40.0 / 940.0, epsilon = 1e-3);
        let fitted = GmmParams { init, ..p }
            .fit(&data, &mut from_seed(6))
            .unwrap();
        let kept = fitted
            .components()
            .iter()
            .any(|c| (c.mean()[0] - 0.5).abs() < 0.1 && (c.mean()[1] - 1.0).abs() < 0.1);
        assert!(kept, "EM keeps a component on the small group");
    }
}
