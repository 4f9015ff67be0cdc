//! Building the candidates of one round at the same time, with the results of building them one
//! after another (`PipelineParams::concurrent_candidates`).
//!
//! Each candidate runs on its own child executor (its own counters, Θ_all and streams, the run's
//! Ω, evaluator and parameters) on a thread of the current rayon pool; at most
//! `concurrent_candidates` run at once, taken in plan order. The hooks see what they would see
//! in plan order: the *head* (the first candidate of the plan not yet finished) passes its
//! records and events straight through; the others keep theirs until they become the head.
//! Replay is asked at once (the store finds a batch by its key, whatever the order). So the
//! run store's rows, the events and their run-wide counters come in the same order as
//! sequentially; the children's counters are merged into the parent in plan order at the end.
//!
//! The budget `max_evaluations` is checked when a head finishes, from the evaluations of
//! everything before the next candidate in plan order, as sequentially. Once spent (or once a
//! candidate fails), the later candidates are cut: those not started never start, those running
//! stop at their next batch, and what they kept is dropped (their evaluations are not counted,
//! recorded or reported).

use super::exec::{Counts, Executor};
use super::groups::Groups;
use super::initial::Initial;
use super::plan::{build_candidate, over_budget};
use super::{Candidate, Event, RunHooks, StreamKey};
use crate::error::{Error, Result};
use crate::evaluator::Outcome;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

/// A record or event a candidate keeps until it becomes the head.
enum Kept {
    Record(StreamKey, Vec<Vec<f64>>, Vec<Outcome>),
    Event(Event),
}

/// A finished candidate: its result and what it counted.
type Done = (Result<Option<Candidate>>, Counts);

/// The state the candidates of a round share, under one lock.
struct Ordered<'h> {
    hooks: &'h mut (dyn RunHooks + Send),
    /// The first candidate of the plan not yet finished; its calls pass through.
    head: usize,
    /// Candidates from this index on are cut.
    cut: usize,
    /// Whether the cut came from the budget.
    budget_spent: bool,
    /// Run-wide evaluations and successes as the hooks have seen them.
    evaluations: u64,
    successes: u64,
    kept: Vec<Vec<Kept>>,
    done: Vec<Option<Done>>,
    /// An error of a kept record, found when its candidate became the head.
    failed: Vec<Option<Error>>,
    cap: u64,
}

impl Ordered<'_> {
    /// Hands one event to the hooks, with the run-wide counters of a batch as sequentially.
    fn pass_event(&mut self, mut e: Event) {
        if let Event::Batch {
            evaluations,
            successes,
            batch_evaluations,
            batch_successes,
            ..
        } = &mut e
        {
            self.evaluations += *batch_evaluations as u64;
            self.successes += *batch_successes as u64;
            *evaluations = self.evaluations;
            *successes = self.successes;
        }
        self.hooks.event(&e);
    }

    /// Candidate `i` finished: advance the head past every finished candidate, checking the
    /// budget before each next one and handing over what the new head kept.
    fn finish(&mut self, i: usize, done: Done) {
        self.done[i] = Some(done);
        while self.head < self.cut && self.done[self.head].is_some() {
            let h = self.head;
            let failed = self.failed[h].is_some() || matches!(self.done[h], Some((Err(_), _)));
            if failed {
                self.cut = h + 1;
                break;
            }
            self.head += 1;
            if self.head >= self.cut {
                break;
            }
            if self.cap > 0 && self.evaluations >= self.cap {
                self.cut = self.head;
                self.budget_spent = true;
                break;
            }
            let next = self.head;
            for k in std::mem::take(&mut self.kept[next]) {
                match k {
                    Kept::Event(e) => self.pass_event(e),
                    Kept::Record(key, thetas, outcomes) => {
                        if self.failed[next].is_none() {
                            if let Err(e) = self.hooks.record(&key, &thetas, &outcomes) {
                                self.failed[next] = Some(e);
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The hooks of candidate `index`'s child executor.
struct ChildHooks<'s, 'h> {
    shared: &'s Mutex<Ordered<'h>>,
    index: usize,
}

impl<'h> ChildHooks<'_, 'h> {
    fn lock(&self) -> std::sync::MutexGuard<'_, Ordered<'h>> {
        self.shared.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// The error a cut candidate stops with (never reported: its result is dropped).
fn cut() -> Error {
    Error::hook("candidate cut: an earlier candidate spent the budget or failed")
}

impl RunHooks for ChildHooks<'_, '_> {
    fn replay(&mut self, key: &StreamKey, thetas: &[Vec<f64>]) -> Result<Option<Vec<Outcome>>> {
        let mut s = self.lock();
        if self.index >= s.cut || s.failed[self.index].is_some() {
            return Err(cut());
        }
        s.hooks.replay(key, thetas)
    }

    fn record(&mut self, key: &StreamKey, thetas: &[Vec<f64>], outcomes: &[Outcome]) -> Result<()> {
        let mut s = self.lock();
        if self.index >= s.cut {
            return Err(cut());
        }
        if let Some(e) = s.failed[self.index].take() {
            return Err(e);
        }
        if self.index == s.head {
            s.hooks.record(key, thetas, outcomes)
        } else {
            s.kept[self.index].push(Kept::Record(*key, thetas.to_vec(), outcomes.to_vec()));
            Ok(())
        }
    }

    fn event(&mut self, event: &Event) {
        let mut s = self.lock();
        if self.index >= s.cut {
            return;
        }
        if self.index == s.head {
            s.pass_event(event.clone());
        } else {
            s.kept[self.index].push(Kept::Event(event.clone()));
        }
    }
}

/// Builds `round`'s candidates, up to `concurrent_candidates` at once, appending them to
/// `built` in plan order (module docs).
pub(crate) fn build_concurrently(
    ctx: &mut Executor,
    initial: &Initial,
    groups: Option<&Groups>,
    round: &[(usize, usize)],
    built: &mut Vec<Candidate>,
) -> Result<()> {
    let n = round.len();
    let workers = ctx.params.concurrent_candidates.clamp(1, n.max(1));
    let shared_parts = ctx.shared();
    let cap = ctx.params.max_evaluations;
    let state = Mutex::new(Ordered {
        evaluations: ctx.evaluations,
        successes: ctx.successes,
        hooks: &mut *ctx.hooks,
        head: 0,
        cut: n,
        budget_spent: false,
        kept: (0..n).map(|_| Vec::new()).collect(),
        done: (0..n).map(|_| None).collect(),
        failed: (0..n).map(|_| None).collect(),
        cap,
    });
    let next = AtomicUsize::new(0);
    rayon::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|_| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                if i >= n || i >= state.lock().unwrap_or_else(PoisonError::into_inner).cut {
                    break;
                }
                let (m, k) = round[i];
                let mut hooks = ChildHooks {
                    shared: &state,
                    index: i,
                };
                let mut child = shared_parts.executor(&mut hooks);
                let result = build_candidate(&mut child, initial, groups, m, k);
                let counts = child.into_counts();
                state
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .finish(i, (result, counts));
            });
        }
    });
    let state = state.into_inner().unwrap_or_else(PoisonError::into_inner);
    let (cut, budget_spent, mut done, mut failed) =
        (state.cut, state.budget_spent, state.done, state.failed);
    for i in 0..cut.min(n) {
        let Some((result, counts)) = done[i].take() else {
            break;
        };
        ctx.merge(counts);
        if let Some(e) = failed[i].take() {
            return Err(e);
        }
        built.extend(result?);
    }
    if budget_spent {
        // As sequentially: the message for the candidate that does not start.
        over_budget(ctx);
    }
    Ok(())
}
