//! The run directory's pinned files, read leniently: unknown fields are ignored so that newer runs
//! still render.

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// `summary.json`'s `evaluator_errors`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EvaluatorErrorsSummary {
    /// θ labelled `evaluator_error`.
    #[serde(default)]
    pub count: u64,
    /// Reason → θ.
    #[serde(default)]
    pub reasons: std::collections::BTreeMap<String, u64>,
}

/// `summary.json` of a finished run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Task name (user text).
    pub task: String,
    /// Run seed.
    pub seed: u64,
    /// The winning model, `null` when no candidate reached the target.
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
    /// Per-stage totals.
    #[serde(default)]
    pub stages: Vec<StageSummary>,
    /// The configuration the run used.
    #[serde(default)]
    pub config: serde_json::Value,
    /// θ recorded as `evaluator_error`, and why (absent in older summaries).
    #[serde(default)]
    pub evaluator_errors: Option<EvaluatorErrorsSummary>,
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

/// One row of `samples.csv`: an evaluated θ.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Stage name.
    pub stage: String,
    /// PCA dimension of the candidate (0 outside model building).
    pub m: usize,
    /// Gaussians of the candidate (0 outside model building).
    pub k: usize,
    /// Iteration within the stage.
    pub iteration: u64,
    /// Batch within the iteration.
    pub batch: u64,
    /// Index within the batch.
    pub index: u64,
    /// Whether θ succeeded.
    pub success: bool,
    /// Score, when the evaluator gave one.
    pub score: Option<f64>,
    /// Label, when the evaluator gave one.
    pub label: Option<String>,
    /// θ.
    pub theta: Vec<f64>,
}

impl Sample {
    /// The label shown in legends: the given one, or `success` / `failure`.
    pub fn display_label(&self) -> &str {
        match &self.label {
            Some(l) => l,
            None if self.success => "success",
            None => "failure",
        }
    }
}

/// `samples.csv`: parameter names and every evaluated θ.
#[derive(Debug, Clone, PartialEq)]
pub struct Samples {
    /// Parameter names, from the header after the fixed columns.
    pub names: Vec<String>,
    /// The rows in file order.
    pub rows: Vec<Sample>,
}

/// The fixed leading columns of `samples.csv`.
pub const FIXED_COLUMNS: [&str; 9] = [
    "stage",
    "m",
    "k",
    "iteration",
    "batch",
    "index",
    "success",
    "score",
    "label",
];

impl Samples {
    /// Reads `samples.csv` with a quoted-field CSV parser (labels are arbitrary user text).
    pub fn load(path: &Path) -> Result<Samples> {
        let file =
            std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
        Samples::from_reader(file).with_context(|| format!("parsing {}", path.display()))
    }

    /// Parses CSV text in the `samples.csv` layout.
    pub fn from_reader(reader: impl std::io::Read) -> Result<Samples> {
        let mut csv = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(false)
            .from_reader(reader);
        let header = csv.headers().context("no header line")?.clone();
        let fixed: Vec<&str> = header.iter().take(FIXED_COLUMNS.len()).collect();
        if fixed != FIXED_COLUMNS {
            bail!(
                "the header must start with {}; found {}",
                FIXED_COLUMNS.join(","),
                fixed.join(",")
            );
        }
        let names: Vec<String> = header
            .iter()
            .skip(FIXED_COLUMNS.len())
            .map(str::to_string)
            .collect();
        let mut rows = Vec::new();
        for (i, record) in csv.records().enumerate() {
            let line = i + 2;
            let record = record.with_context(|| format!("line {line}"))?;
            let field = |j: usize| record.get(j).unwrap_or("");
            let int = |j: usize| -> Result<u64> {
                field(j).trim().parse::<u64>().with_context(|| {
                    format!(
                        "line {line}: column {} is not an integer: {:?}",
                        FIXED_COLUMNS[j],
                        field(j)
                    )
                })
            };
            let success = match field(6).trim() {
                "true" | "1" => true,
                "false" | "0" => false,
                other => bail!("line {line}: success must be true or false, not {other:?}"),
            };
            let score = match field(7).trim() {
                "" => None,
                s => Some(
                    s.parse::<f64>()
                        .with_context(|| format!("line {line}: score {s:?} is not a number"))?,
                ),
            };
            let label = Some(field(8)).filter(|l| !l.is_empty()).map(str::to_string);
            let theta = (FIXED_COLUMNS.len()..record.len())
                .map(|j| {
                    field(j).trim().parse::<f64>().with_context(|| {
                        format!(
                            "line {line}: parameter {:?} is not a number: {:?}",
                            header.get(j).unwrap_or(""),
                            field(j)
                        )
                    })
                })
                .collect::<Result<Vec<f64>>>()?;
            rows.push(Sample {
                stage: field(0).to_string(),
                m: int(1)? as usize,
                k: int(2)? as usize,
                iteration: int(3)?,
                batch: int(4)?,
                index: int(5)?,
                success,
                score,
                label,
                theta,
            });
        }
        Ok(Samples { names, rows })
    }
}

fn yes() -> bool {
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_labels_and_names_survive_parsing() {
        let text = "stage,m,k,iteration,batch,index,success,score,label,a,\"b,\"\"c\"\"\"\n\
                    stratified,0,0,0,0,0,false,,\"x,\"\"y\"\"\n<z>\",0.5,-1\n\
                    validate,3,2,0,1,4,true,0.25,,1e-3,2\n";
        let s = Samples::from_reader(text.as_bytes()).unwrap();
        assert_eq!(s.names, ["a", "b,\"c\""]);
        assert_eq!(s.rows.len(), 2);
        assert_eq!(s.rows[0].label.as_deref(), Some("x,\"y\"\n<z>"));
        assert_eq!(s.rows[0].display_label(), "x,\"y\"\n<z>");
        assert_eq!(s.rows[0].theta, [0.5, -1.0]);
        assert_eq!(s.rows[1].display_label(), "success");
        assert_eq!(
            (s.rows[1].m, s.rows[1].k, s.rows[1].batch, s.rows[1].index),
            (3, 2, 1, 4)
        );
        assert_eq!(s.rows[1].score, Some(0.25));
    }

    #[test]
    fn a_wrong_header_or_field_is_an_error_naming_the_line() {
        assert!(Samples::from_reader("stage,m\nx,1\n".as_bytes()).is_err());
        let bad =
            "stage,m,k,iteration,batch,index,success,score,label,a\nrelaxed,0,0,0,0,0,maybe,,,1\n";
        let err = format!("{:#}", Samples::from_reader(bad.as_bytes()).unwrap_err());
        assert!(err.contains("line 2"), "{err}");
    }

    #[test]
    fn summary_accepts_reasons_flags_and_nulls() {
        let json = r#"{"task":"t","seed":3,"best":null,"candidates":[
            {"m":1,"k":1,"r":0.5,"squared_distance":null,"success_rate":0.1,"discarded":"r fell below 0.01","evaluations":10},
            {"m":2,"k":1,"r":1.0,"squared_distance":3.0,"success_rate":0.9,"discarded":false,"evaluations":20},
            {"m":2,"k":2,"r":1.0,"squared_distance":3.0,"success_rate":0.9,"discarded":null,"evaluations":20}],
            "evaluations":50,"successes":7,"seconds":1.5,"stages":[],"config":{},"slice_dims":[0,1],"extra":1}"#;
        let s: Summary = serde_json::from_str(json).unwrap();
        assert!(s.candidates[0].discarded.is_discarded());
        assert_eq!(
            s.candidates[0].discarded.reason(),
            Some("r fell below 0.01")
        );
        assert!(!s.candidates[1].discarded.is_discarded());
        assert!(!s.candidates[2].discarded.is_discarded());
        assert_eq!(s.slice_dims, Some([0, 1]));
    }
}
