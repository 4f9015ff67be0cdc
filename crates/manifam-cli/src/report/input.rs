//! The run directory's pinned files, read leniently: unknown fields are ignored so that newer runs
//! still render.

use anyhow::{bail, Context, Result};
use std::path::Path;

pub use manifam_run::summary::{
    BestSummary, CandidateSummary, Discarded, StageSummary, Summary, VolumeSummary,
};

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

/// The fixed leading columns of `samples.csv`, as the run writes them.
pub use manifam_run::config::SAMPLES_COLUMNS as FIXED_COLUMNS;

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
