//! `summary.json`: one typed struct, written by the run ([`crate::output`]) and read by the
//! report. Readers are lenient: unknown fields are ignored and fields that older runs lack take
//! defaults, so that summaries of other versions still read.

use crate::store::EvaluatorErrors;
use anyhow::{Context, Result};
use manifam::stats::RateInterval;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// `summary.json`'s `volume`: the pipeline's estimate as written.
pub use manifam::pipeline::Volume as VolumeSummary;

/// `summary.json` of a finished run. The run writes it as `Summary<&RunConfig>`; readers (the
/// report) take the configuration as JSON (`Summary`), so that runs of other versions still read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary<C = serde_json::Value> {
    /// Task name (user text).
    pub task: String,
    /// Run seed.
    pub seed: u64,
    /// The model written to model.json: the winner, or the closest candidate (`null` when
    /// there is none).
    #[serde(default)]
    pub best: Option<BestSummary>,
    /// Whether `best` reached the success target (absent in older summaries: it did).
    #[serde(default = "yes")]
    pub target_met: bool,
    /// Every candidate in the order built.
    #[serde(default)]
    pub candidates: Vec<CandidateSummary>,
    /// Evaluations of the run.
    #[serde(default)]
    pub evaluations: u64,
    /// Successes of the run.
    #[serde(default)]
    pub successes: u64,
    /// Wall time of the run in seconds.
    #[serde(default)]
    pub seconds: f64,
    /// θ in the test set Θ_test of the selection.
    #[serde(default)]
    pub test_set_size: usize,
    /// Per-stage totals.
    #[serde(default)]
    pub stages: Vec<StageSummary>,
    /// The task's success volume as a fraction of Ω, with its 95 % interval and the evaluations
    /// spent on it (absent when the run did not estimate it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub volume: Option<VolumeSummary>,
    /// θ recorded as `evaluator_error`, and why (absent in older summaries).
    #[serde(default)]
    pub evaluator_errors: Option<EvaluatorErrors>,
    /// The configuration the run used.
    #[serde(default)]
    pub config: C,
    /// Default 0-based slice dimensions for plots.
    #[serde(default)]
    pub slice_dims: Option<[usize; 2]>,
    /// Version of manifam that made the run.
    #[serde(default)]
    pub manifam_version: Option<String>,
    /// Worker threads of the run.
    #[serde(default)]
    pub threads: Option<u64>,
}

/// The winner in `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BestSummary {
    /// PCA dimension.
    pub m: usize,
    /// Gaussians.
    pub k: usize,
    /// Variance scale.
    pub r: f64,
    /// Squared distance to the test set.
    #[serde(default)]
    pub squared_distance: Option<f64>,
    /// Success rate at r.
    #[serde(default)]
    pub success_rate: Option<f64>,
    /// Its 95 % Wilson interval (`manifam::stats::binomial`), absent in files of older runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub success_interval: Option<RateInterval>,
}

/// Why a candidate was discarded: `false`/`null` (kept), `true`, or the reason.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(untagged)]
pub enum Discarded {
    /// Kept.
    #[default]
    Kept,
    /// A flag.
    Flag(bool),
    /// Discarded, with the reason.
    Reason(String),
}

impl Discarded {
    /// Whether the candidate was discarded.
    pub fn is_discarded(&self) -> bool {
        matches!(self, Discarded::Flag(true) | Discarded::Reason(_))
    }
    /// The reason, when one was given.
    pub fn reason(&self) -> Option<&str> {
        match self {
            Discarded::Reason(r) => Some(r),
            _ => None,
        }
    }
}

/// One candidate row of `summary.json` (a row of Table 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateSummary {
    /// PCA dimension.
    pub m: usize,
    /// Gaussians.
    pub k: usize,
    /// Variance scale r.
    #[serde(default)]
    pub r: Option<f64>,
    /// Squared distance to the test set; `null` for discarded models.
    #[serde(default)]
    pub squared_distance: Option<f64>,
    /// Success rate on fresh samples at r.
    #[serde(default)]
    pub success_rate: Option<f64>,
    /// Its 95 % Wilson interval (`manifam::stats::binomial`), absent in files of older runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub success_interval: Option<RateInterval>,
    /// Whether (and why) it was discarded.
    #[serde(default)]
    pub discarded: Discarded,
    /// Evaluations spent on it.
    #[serde(default)]
    pub evaluations: u64,
}

/// One stage row of `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageSummary {
    /// Stage name (`stratified`, `relaxed`, …).
    pub stage: String,
    /// Evaluations made in it.
    #[serde(default)]
    pub evaluations: u64,
    /// Successes among them.
    #[serde(default)]
    pub successes: u64,
    /// Wall time in seconds.
    #[serde(default)]
    pub seconds: f64,
    /// Of which inside the evaluator (absent in runs made before it was recorded).
    #[serde(default)]
    pub evaluator_seconds: Option<f64>,
    /// Of which inside the run store.
    #[serde(default)]
    pub store_seconds: Option<f64>,
}

impl Summary {
    /// Reads `summary.json`.
    pub fn load(path: &Path) -> Result<Summary> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text)
            .with_context(|| format!("{} is not a run summary", path.display()))
    }
}

fn yes() -> bool {
    true
}
