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
#![warn(missing_docs)]

pub mod error;
pub mod evaluator;
pub mod family;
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
