//! Groups of the step-1 successes by a segment test, and the directions that separate them
//! (`manifam` variant only; `group_centres = 0` turns it off). The tuning is
//! [`SegmentTestParams`]; its fields are named in brackets below.
//!
//! Distances alone cannot see the modes of a success set whose pieces are disjoint in a few
//! coordinates and spread over most of Ω in the others: the nearest-neighbour spacing exceeds
//! the gaps (docs/method.md). The evaluator can: the midpoint of two successes in one convex
//! piece succeeds, the midpoint of two successes on either side of a gap fails.
//!
//! 1. **Neighbour graph**: c = min(`group_centres`, n) farthest-point centres of the successes
//!    (Ω scaled to the unit cube); each is joined to its (`neighbours`) nearest centres.
//! 2. **Segments**: (`segment_points`) points on every such edge are evaluated (stage
//!    `segment_test`); the edge passes when all succeed. When fewer than half of these
//!    segments pass, the success set is thin or curved at the scale of the neighbour spacing
//!    (the 2-D hand: 99–194 of 511–554) and no groups are used. Every (`first_stride`)-th edge
//!    is evaluated first (iteration 0); when those already show clearly fewer than half pass
//!    ([`clearly_below_half`]) the test stops there, otherwise the other edges follow
//!    (iteration 2).
//! 3. **Links** (union-find): a passing edge links its two centres when it also closes
//!    (`triangles`) triangles of passing edges. A centre that no edge links joins the component
//!    that (`single_links`) of its passing segments reach.
//! 4. **Merge tests**: for every two of the (`merge_components`) largest components, the
//!    (`merge_segments`) segments between their closest centres are tested (iteration 1), and a
//!    majority of passing segments joins them (pieces of one convex region that the neighbour
//!    graph left apart). The groups are the resulting components (a single centre can be one:
//!    a small mode may hold only one, and its directions are kept only if they reach
//!    (`min_scatter_ratio`), step 5).
//! 5. **Directions**: with two or more groups, the span of the centre groups' means
//!    ([`separating_directions`], the directions whose between-group scatter reaches
//!    (`min_scatter_ratio`) of the largest) gives the directions every model of the run keeps
//!    first in its basis ([`Pca::fit_leading`](crate::stats::Pca::fit_leading)), and each EM
//!    starts with components of its own for every group
//!    ([`grouped_start`](crate::stats::cluster::grouped_start)), the points of a fit taking the
//!    group of their nearest centre in those directions.
//!
//! A curved but connected region mostly stays one group: neighbouring centres on it are close,
//! so their segments pass. The test can still split off pieces of it (docs/method.md).

use super::exec::{matrix_of, Ctx, Executor};
use super::params::SegmentTestParams;
use super::{Event, Stage};
use crate::error::Result;
use crate::stats::cluster::{canonical, separating_directions, UnionFind};
use crate::stats::Downsampler;
use nalgebra::DMatrix;
use std::collections::BTreeSet;

/// Iterations of stage `segment_test`.
const FIRST_SEGMENTS: usize = 0;
const MERGE_SEGMENTS: usize = 1;
const OTHER_SEGMENTS: usize = 2;

/// Whether `passed` of `tested` segments show that fewer than half of all would pass: the
/// pass rate plus three standard errors stays below one half, on at least `min_tested`
/// segments. Tested edges are a spread-out subset (every `first_stride`-th, the centres being
/// in farthest-point order).
pub fn clearly_below_half(passed: usize, tested: usize, min_tested: usize) -> bool {
    if tested < min_tested {
        return false;
    }
    let rate = passed as f64 / tested as f64;
    rate + 3.0 * (rate * (1.0 - rate) / tested as f64).sqrt() < 0.5
}

/// Evaluates `segment_points` points on each segment (stage `segment_test`, `iteration`);
/// whether each segment passes.
fn segments(ctx: &mut Ctx, iteration: usize, ends: &[(Vec<f64>, Vec<f64>)]) -> Result<Vec<bool>> {
    let per_segment = ctx.params.segment_test.segment_points;
    let pts: Vec<Vec<f64>> = ends
        .iter()
        .flat_map(|(a, b)| {
            (1..=per_segment).map(move |s| {
                let t = s as f64 / (per_segment + 1) as f64;
                a.iter().zip(b).map(|(x, y)| x + t * (y - x)).collect()
            })
        })
        .collect();
    if pts.is_empty() {
        return Ok(Vec::new());
    }
    ctx.event(Event::StageStarted {
        stage: Stage::SegmentTest,
        m: 0,
        k: 0,
        planned: Some(pts.len() as u64),
    });
    let mut gen =
        |_rng: &mut crate::rng::Rng, first: usize, size: usize| pts[first..first + size].to_vec();
    let (_, outcomes) = ctx.run(Stage::SegmentTest, 0, 0, iteration, pts.len(), &mut gen)?;
    Ok(outcomes
        .chunks(per_segment)
        .map(|c| c.iter().all(|o| o.success))
        .collect())
}

/// Groups found in the step-1 successes by the segment test (the default variant's step 1c);
/// their separating directions lead every model's basis, and EM starts with components of its
/// own for every group.
#[derive(Debug, Clone, PartialEq)]
pub struct Groups {
    /// Orthonormal rows (q × d, q ≤ groups − 1): the separating directions.
    pub directions: DMatrix<f64>,
    /// The centres in direction coordinates (c × q).
    centres: DMatrix<f64>,
    /// The centres' groups (0 = most centres).
    centre_labels: Vec<usize>,
    /// Number of groups.
    pub count: usize,
}

impl Groups {
    /// Labels (0 = largest, contiguous) for the rows of `data` (n × d): the group of the
    /// nearest centre in the separating directions (ties to the first centre).
    pub fn labels(&self, data: &DMatrix<f64>) -> Vec<usize> {
        let y = data * self.directions.transpose();
        let (q, c) = (y.ncols(), self.centres.nrows());
        let raw: Vec<usize> = (0..y.nrows())
            .map(|i| {
                let mut best = (f64::INFINITY, 0);
                for a in 0..c {
                    let dist: f64 = (0..q)
                        .map(|j| (y[(i, j)] - self.centres[(a, j)]).powi(2))
                        .sum();
                    if dist < best.0 {
                        best = (dist, a);
                    }
                }
                self.centre_labels[best.1]
            })
            .collect();
        canonical(&raw)
    }
}

/// Step 1: farthest-point centres of Θ_initial and the edges to their nearest neighbours.
struct NeighbourGraph {
    /// Θ_initial (n × d).
    x: DMatrix<f64>,
    /// Θ_initial scaled to Ω's unit cube.
    unit: DMatrix<f64>,
    /// Rows of the centres in `x`.
    centres: Vec<usize>,
    /// Edges between centres (indices into `centres`), each once as (smaller, larger), sorted.
    edges: Vec<(usize, usize)>,
}

impl NeighbourGraph {
    fn build(ctx: &Ctx, initial: &[Vec<f64>], neighbours: usize) -> Self {
        let d = ctx.d();
        let n = initial.len();
        let x = matrix_of(initial, d);
        let unit_rows: Vec<Vec<f64>> = initial.iter().map(|t| ctx.space.to_unit(t)).collect();
        let unit = matrix_of(&unit_rows, d);
        let centres = Downsampler::FarthestPoint.select(&unit, ctx.params.group_centres.min(n));
        let mut graph = NeighbourGraph {
            x,
            unit,
            centres,
            edges: Vec::new(),
        };
        let nc = graph.centres.len();
        let mut edges = BTreeSet::new();
        for a in 0..nc {
            let mut others: Vec<(f64, usize)> = (0..nc)
                .filter(|&b| b != a)
                .map(|b| (graph.dist2(a, b), b))
                .collect();
            others.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            for &(_, b) in others.iter().take(neighbours) {
                edges.insert((a.min(b), a.max(b)));
            }
        }
        graph.edges = edges.into_iter().collect();
        graph
    }

    /// Squared distance between centres `a` and `b` in the unit cube.
    fn dist2(&self, a: usize, b: usize) -> f64 {
        let (ra, rb) = (self.centres[a], self.centres[b]);
        (0..self.unit.ncols())
            .map(|j| (self.unit[(ra, j)] - self.unit[(rb, j)]).powi(2))
            .sum::<f64>()
    }

    /// Centre `a` in Ω.
    fn point(&self, a: usize) -> Vec<f64> {
        let i = self.centres[a];
        (0..self.x.ncols()).map(|j| self.x[(i, j)]).collect()
    }

    /// The segments between the ends of edges `idx`.
    fn ends_of(&self, idx: &[usize]) -> Vec<(Vec<f64>, Vec<f64>)> {
        idx.iter()
            .map(|&e| (self.point(self.edges[e].0), self.point(self.edges[e].1)))
            .collect()
    }
}

/// Step 2: whether each edge's segment passes; `None` (and a message) when fewer than half
/// pass, which is decided early when the first edges already show it clearly.
fn test_edges(ctx: &mut Ctx, graph: &NeighbourGraph) -> Result<Option<Vec<bool>>> {
    let t = &ctx.params.segment_test;
    let (stride, min_first) = (t.first_stride, t.min_first_segments);
    let edges = graph.edges.len();
    // Every first_stride-th edge first: when those already show that clearly fewer than half of
    // the segments pass, the answer is "no groups" and the rest would be evaluated for nothing.
    let (first, rest): (Vec<usize>, Vec<usize>) = (0..edges).partition(|e| e % stride == 0);
    let first_passed = segments(ctx, FIRST_SEGMENTS, &graph.ends_of(&first))?;
    let first_linked = first_passed.iter().filter(|&&v| v).count();
    if clearly_below_half(first_linked, first.len(), min_first) {
        ctx.message(format!(
            "segment test: {first_linked} of the first {} of {edges} segments between neighbouring centres pass, clearly fewer than half; no groups used, the other {} untested",
            first.len(),
            rest.len()
        ));
        return Ok(None);
    }
    let rest_passed = segments(ctx, OTHER_SEGMENTS, &graph.ends_of(&rest))?;
    let mut passed = vec![false; edges];
    for (&e, &ok) in first
        .iter()
        .zip(&first_passed)
        .chain(rest.iter().zip(&rest_passed))
    {
        passed[e] = ok;
    }
    let linked = passed.iter().filter(|&&v| v).count();
    if 2 * linked < edges {
        // Most segments between neighbours fail: the success set is thin or curved at the scale
        // of the neighbour spacing, and the pieces are not evidence of separate modes.
        ctx.message(format!("segment test: {linked} of {edges} segments between neighbouring centres pass, fewer than half; no groups used"));
        return Ok(None);
    }
    Ok(Some(passed))
}

/// Step 3: the components that the passing edges link.
fn link(graph: &NeighbourGraph, passed: &[bool], t: &SegmentTestParams) -> UnionFind {
    let nc = graph.centres.len();
    // A passing edge links its ends only when it closes `triangles` triangles of passing edges:
    // one segment can cross a narrow gap without any of its points falling in it, but each
    // triangle across the same gap needs two more such segments.
    let mut adjacent: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); nc];
    for (&(a, b), &ok) in graph.edges.iter().zip(passed) {
        if ok {
            adjacent[a].insert(b);
            adjacent[b].insert(a);
        }
    }
    let mut uf = UnionFind::new(nc);
    for (&(a, b), &ok) in graph.edges.iter().zip(passed) {
        if ok
            && adjacent[a]
                .intersection(&adjacent[b])
                .take(t.triangles)
                .count()
                >= t.triangles
        {
            uf.union(a, b);
        }
    }
    // A centre left alone by the triangle rule (a thin or sharply curved spot of a region has few
    // triangles) joins the component that at least `single_links` of its passing segments reach:
    // one lucky segment across a gap can happen, several from one centre to one piece rarely do.
    for a in 0..nc {
        if (0..nc).any(|b| b != a && uf.find(b) == uf.find(a)) {
            continue;
        }
        let mut reach: Vec<usize> = adjacent[a].iter().map(|&b| uf.find(b)).collect();
        reach.sort_unstable();
        if let Some(target) = reach
            .chunk_by(|x, y| x == y)
            .find(|c| c.len() >= t.single_links)
            .map(|c| c[0])
        {
            uf.union(a, target);
        }
    }
    uf
}

/// Step 4: joins components whose closest centres mostly pass the segment test; the number of
/// components before.
fn merge(ctx: &mut Ctx, graph: &NeighbourGraph, uf: &mut UnionFind) -> Result<usize> {
    let t = &ctx.params.segment_test;
    let nc = graph.centres.len();
    // The merge_components largest components by centres (the others join a group by the size
    // rule below).
    let all_roots: Vec<usize> = (0..nc).filter(|&a| uf.find(a) == a).collect();
    let components = all_roots.len();
    let mut sized: Vec<(usize, usize)> = all_roots
        .iter()
        .map(|&r| ((0..nc).filter(|&a| uf.find(a) == r).count(), r))
        .collect();
    sized.sort_by(|x, y| y.0.cmp(&x.0).then(x.1.cmp(&y.1)));
    sized.truncate(t.merge_components);
    let roots: Vec<usize> = sized.iter().map(|&(_, r)| r).collect();
    let members: Vec<Vec<usize>> = roots
        .iter()
        .map(|&r| (0..nc).filter(|&a| uf.find(a) == r).collect())
        .collect();
    let mut pairs = Vec::new();
    let mut tests: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
    for ga in 0..roots.len() {
        for gb in ga + 1..roots.len() {
            let mut close: Vec<(f64, usize, usize)> = members[ga]
                .iter()
                .flat_map(|&a| members[gb].iter().map(move |&b| (a, b)))
                .map(|(a, b)| (graph.dist2(a, b), a, b))
                .collect();
            close.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
            close.truncate(t.merge_segments);
            pairs.push((ga, gb, close.len()));
            tests.extend(
                close
                    .iter()
                    .map(|&(_, a, b)| (graph.point(a), graph.point(b))),
            );
        }
    }
    let joined = segments(ctx, MERGE_SEGMENTS, &tests)?;
    let mut at = 0;
    for &(ga, gb, len) in &pairs {
        let ok = joined[at..at + len].iter().filter(|&&v| v).count();
        at += len;
        if 2 * ok > len {
            uf.union(roots[ga], roots[gb]);
        }
    }
    Ok(components)
}

/// Step 5: the separating directions of the centres' groups; `None` when they have none.
fn directions(
    ctx: &mut Ctx,
    graph: &NeighbourGraph,
    centre_labels: Vec<usize>,
    count: usize,
) -> Option<Groups> {
    // The centres' labels come straight from the test; other points are labelled by their
    // nearest centre in the separating directions, where the groups are apart (in Ω the loose
    // coordinates would decide).
    let xc = graph.x.select_rows(&graph.centres);
    let directions = separating_directions(
        &xc,
        &centre_labels,
        ctx.params.segment_test.min_scatter_ratio,
    );
    let q = directions.nrows();
    if q == 0 {
        return None;
    }
    let groups = Groups {
        centres: &xc * directions.transpose(),
        centre_labels,
        directions,
        count,
    };
    let labels = groups.labels(&graph.x);
    let mut points = vec![0usize; groups.count];
    for &l in &labels {
        points[l] += 1;
    }
    ctx.message(format!("{q} separating directions lead the basis of every model; step-1 successes per group (largest first): {points:?}"));
    Some(groups)
}

/// Runs the segment test on Θ_initial; `None` when it finds fewer than two groups (or is off,
/// `group_centres = 0`). [`super::find_groups`] calls it for the `manifam` variant only.
///
/// Errors: a failing evaluator or hook.
pub fn find(ctx: &mut Executor, initial: &[Vec<f64>]) -> Result<Option<Groups>> {
    let p = ctx.params;
    if p.group_centres == 0 || initial.len() < 4 {
        return Ok(None);
    }
    let graph = NeighbourGraph::build(ctx, initial, p.segment_test.neighbours);
    let Some(passed) = test_edges(ctx, &graph)? else {
        return Ok(None);
    };
    let mut uf = link(&graph, &passed, &p.segment_test);
    let components = merge(ctx, &graph, &mut uf)?;
    let centre_labels = canonical(&uf.roots());
    let count = centre_labels.iter().max().map_or(0, |g| g + 1);
    let mut sizes = vec![0usize; count];
    for &l in &centre_labels {
        sizes[l] += 1;
    }
    let linked = passed.iter().filter(|&&v| v).count();
    ctx.message(format!(
        "segment test: {linked} of {} segments between neighbouring centres pass, {components} components; centres per group: {sizes:?}",
        graph.edges.len()
    ));
    if count < 2 {
        return Ok(None);
    }
    Ok(directions(ctx, &graph, centre_labels, count))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::{PipelineParams, RunHooks};
    use crate::rng::from_seed;
    use crate::testfns::{regions12, ring6, KnownAnswer};

    /// The messages of a run.
    struct Messages(Vec<String>);
    impl RunHooks for Messages {
        fn event(&mut self, e: &Event) {
            if let Event::Message(m) = e {
                self.0.push(m.clone());
            }
        }
    }

    fn groups_of(task: &dyn KnownAnswer, n: usize) -> (Option<Groups>, Vec<Vec<f64>>, Vec<String>) {
        let pts = task.sample_region(n, &mut from_seed(3));
        let rows: Vec<Vec<f64>> = (0..n)
            .map(|i| pts.row(i).iter().copied().collect())
            .collect();
        let params = PipelineParams::default().check(task.space().dim()).unwrap();
        let mut hooks = Messages(Vec::new());
        let mut ctx = Ctx::new(task.space(), task, &params, 1, task.name(), &mut hooks).unwrap();
        let g = find(&mut ctx, &rows).unwrap();
        (g, rows, hooks.0)
    }

    /// regions12's three regions (78 / 18 / 4 %) are disjoint only in 4 of 12 coordinates; the
    /// segment test still tells them apart: every region leads a group, and at most 10 % of the
    /// points take a group led by another region (the labels only start EM; measured 5.8 %).
    #[test]
    fn the_segment_test_separates_the_regions_of_regions12() {
        let task = regions12();
        let (groups, rows, _) = groups_of(&task, 1000);
        let groups = groups.expect("groups found");
        assert!(groups.count >= 3 && groups.directions.nrows() >= 2);
        let labels = groups.labels(&matrix_of(&rows, 12));
        let mut table = vec![[0usize; 3]; groups.count];
        for (t, &l) in rows.iter().zip(&labels) {
            table[l][task.true_mode(t).unwrap()] += 1;
        }
        let mixed: usize = table
            .iter()
            .map(|r| r.iter().sum::<usize>() - r.iter().max().unwrap())
            .sum();
        assert!(
            mixed * 10 <= rows.len(),
            "{mixed} points in groups of another region: {table:?}"
        );
        for region in 0..3 {
            assert!(
                table
                    .iter()
                    .any(|r| (0..3).all(|o| r[region] >= r[o]) && r[region] > 0),
                "region {region} leads no group: {table:?}"
            );
        }
    }

    #[test]
    fn stops_early_only_on_clear_evidence() {
        // The 2-D hand's rates (19–35 % of about 130 first segments) stop; a rate near one half
        // or a handful of segments does not.
        let min = SegmentTestParams::default().min_first_segments;
        assert!(clearly_below_half(25, 132, min));
        assert!(clearly_below_half(46, 138, min));
        assert!(!clearly_below_half(52, 132, min));
        assert!(!clearly_below_half(120, 132, min));
        assert!(!clearly_below_half(0, min - 1, min));
        assert!(clearly_below_half(0, min, min));
    }

    /// A connected, curved ring should not be split into large fake modes: most segments
    /// between neighbouring centres pass, so the test links the centres instead of giving up,
    /// and it finds one group or a largest group with at least 90 % of the points.
    #[test]
    fn a_ring_stays_essentially_one_group() {
        let (groups, rows, messages) = groups_of(&ring6(), 1000);
        let verdict = messages
            .iter()
            .find(|m| m.starts_with("segment test:"))
            .expect("the segment test reports");
        assert!(
            verdict.contains("components; centres per group"),
            "{verdict}"
        );
        if let Some(groups) = groups {
            let labels = groups.labels(&matrix_of(&rows, 6));
            let largest = labels.iter().filter(|&&l| l == 0).count();
            assert!(
                largest * 10 >= 9 * rows.len(),
                "largest group {largest} of {}: {verdict}",
                rows.len()
            );
        }
    }
}
