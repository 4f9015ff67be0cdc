//! # manifam: continuous manipulation families
//!
//! A user has a controller φ(θ, t) driven by a parameter vector θ in a box Ω ⊂ ℝᵈ and an
//! evaluator that says whether θ achieves a goal. manifam finds many successful θ, models them
//! as Gaussian mixtures in PCA-reduced spaces for several (m, k), and keeps the model that covers
//! an unbiased test set best (Sun, King and Pollard, *Characterizing Continuous Manipulation
//! Families for Dexterous Soft Robot Hands*, Frontiers in Robotics and AI, 2021, Algorithms 1–2).
//!
//! This crate holds the method only: no physics. Simulators and robots attach through the
//! [`Evaluator`] trait; stores, progress bars and checkpoints attach through the pipeline's hooks.
//!
//! # Example
//! A robot (here a stand-in: θ succeeds inside a disc of Ω = [0, 1]²) as an [`Evaluator`], the
//! method run on it from a seed, and actions drawn from the family it found
//! (`crates/manifam/examples/custom_evaluator.rs` is the same with more comments):
//!
//! ```
//! use manifam::pipeline::{run, NoHooks, PipelineParams};
//! use manifam::{Evaluator, Outcome, ParamSpace};
//!
//! struct Disc;
//! impl Evaluator for Disc {
//!     fn evaluate(&self, theta: &[f64]) -> Outcome {
//!         let r2 = (theta[0] - 0.5).powi(2) + (theta[1] - 0.5).powi(2);
//!         if r2 < 0.09 { Outcome::success() } else { Outcome::failure("missed") }
//!     }
//! }
//!
//! let omega = ParamSpace::new(vec![0.0, 0.0], vec![1.0, 1.0], None)?;
//! let params = PipelineParams::quick();
//! let result = run(&omega, &Disc, &params, 7, "disc", &mut NoHooks)?;
//! let best = result.require_best(&params)?;
//! let actions = best.family.sample(5, None, &mut manifam::rng::from_seed(1))?;
//! assert_eq!(actions.shape(), (5, 2));
//! # Ok::<(), manifam::Error>(())
//! ```
//!
//! # The steps by hand
//! [`pipeline::run`] is a short driver over public steps; a program that wants to look at or
//! act between them (a store, a different plan, a step of its own after selection) calls them
//! itself. Each step takes the run's [`pipeline::Executor`] (evaluator, hooks, seed, counters)
//! and returns an owned value; here on the built-in test task `ring6`:
//!
//! ```
//! use manifam::pipeline::{self, Executor, NoHooks, PipelineParams};
//! use manifam::testfns::ring6;
//! use manifam::Task;
//!
//! let task = ring6();
//! let params = PipelineParams::quick().check(task.space().dim())?;
//! let mut hooks = NoHooks;
//! let mut exec = Executor::new(task.space(), &task, &params, 7, task.name(), &mut hooks)?;
//!
//! // Step 1: Θ_initial, then (default variant) the groups of the segment test.
//! let initial = pipeline::collect(&mut exec)?;
//! assert!(initial.len() >= 2);
//! let groups = pipeline::find_groups(&mut exec, &initial)?;
//!
//! // Step 2: one candidate per (m, k) of the plan, each built from Θ_initial and the groups.
//! let m = pipeline::plan_m_values(&exec, groups.as_ref())[0];
//! let k = params.first_k();
//! let mut candidates = Vec::new();
//! candidates.extend(pipeline::build_candidate(&mut exec, &initial, groups.as_ref(), m, k)?);
//!
//! // Step 3: score on Θ_test (every success seen so far) and pick the winner.
//! let mut selected = pipeline::select(&mut exec, &initial, candidates);
//! if let Some(best) = selected.best_candidate() {
//!     assert!(best.success_rate >= params.c_succ_rate - params.eps_succ);
//! }
//!
//! // After selection: the task's success volume around the model handed out.
//! let volume = pipeline::volume::estimate_selected(&mut exec, &initial, &mut selected)?;
//! let mut result = exec.finish(&initial, selected);
//! result.volume = volume;
//! assert_eq!(result.initial_successes, initial.len());
//! # Ok::<(), manifam::Error>(())
//! ```
#![warn(missing_docs)]

pub mod batch;
pub mod error;
pub mod evaluator;
pub mod family;
pub mod io;
pub mod pipeline;
pub mod rng;
pub mod space;
pub mod stats;
pub mod task;
pub mod testfns;

pub use error::{Error, Result};
pub use evaluator::{Evaluator, EvaluatorError, Outcome};
pub use space::ParamSpace;
pub use task::Task;
