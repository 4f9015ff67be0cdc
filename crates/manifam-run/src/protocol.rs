//! What a batch carries to an evaluator besides its θ: a stable key and one seed per θ.
//!
//! The rules are the core's ([`manifam::batch`]): the key `"{stage}/m{m}/k{k}/i{iteration}/b{batch}"`
//! and the seeds below 2⁵³ derived from the run seed, the batch and the position of each θ (and,
//! with `repeats`, of each repeat).

pub use manifam::batch::{batch_key, repeat_seeds, theta_seeds};
