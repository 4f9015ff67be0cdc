//! `manifam compare DIR…`: the success volumes of two or more finished runs side by side.
//!
//! Each run's `summary.json` gives its volume V with the 95 % interval [low, high], its success
//! rate, strategies and evaluations. The ratio of run i to the first run is V_i / V_1 with a
//! 95 % interval from the delta method on the logarithm, the runs being independent:
//! SE(ln V) ≈ (high − low) / (2 · 1.96 · V), SE(ln V_i − ln V_1)² = SE(ln V_i)² + SE(ln V_1)², and
//! the interval is exp(ln(V_i / V_1) ± 1.96 · SE).
//!
//! Runs are comparable only when they ask the same question: the same Ω (bounds and names) and
//! the same task criteria (the configuration's task name and evaluator). What may differ is how
//! the hand is built (the `hand` table) and the pipeline's settings and seed.

use crate::plot::{ensure_font, FONT, SUCCESS};
use crate::report::input::Summary;
use anyhow::{anyhow, Context, Result};
use manifam_run::error::bad_input;
use plotters::prelude::*;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const Z95: f64 = 1.959_963_984_540_054;

/// One run in the comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The run directory as given.
    pub dir: PathBuf,
    /// Its summary.
    pub summary: Summary,
}

impl Row {
    fn volume(&self) -> Option<&crate::report::input::VolumeSummary> {
        self.summary.volume.as_ref()
    }
}

/// The ratio V_i / V_first with its 95 % interval (module docs); `None` without both volumes.
pub fn ratio(a: &Row, first: &Row) -> Option<(f64, f64, f64)> {
    let (va, vf) = (a.volume()?, first.volume()?);
    if va.fraction <= 0.0 || vf.fraction <= 0.0 {
        return None;
    }
    let se = |v: &crate::report::input::VolumeSummary| (v.high - v.low) / (2.0 * Z95 * v.fraction);
    let r = va.fraction / vf.fraction;
    let s = (se(va).powi(2) + se(vf).powi(2)).sqrt();
    Some((r, r * (-Z95 * s).exp(), r * (Z95 * s).exp()))
}

/// Reads the runs and refuses the ones that are not comparable with the first.
pub fn load(dirs: &[PathBuf]) -> Result<Vec<Row>> {
    if dirs.len() < 2 {
        return Err(bad_input(format!(
            "compare needs at least two run directories, got {}",
            dirs.len()
        )));
    }
    let rows: Vec<Row> = dirs
        .iter()
        .map(|d| {
            Ok(Row {
                dir: d.clone(),
                summary: Summary::load(&d.join(manifam_run::output::SUMMARY_FILE)).map_err(
                    |e| bad_input(format!("{} is not a finished run: {e:#}", d.display())),
                )?,
            })
        })
        .collect::<Result<_>>()?;
    let first = &rows[0];
    for r in &rows[1..] {
        for (what, key) in [("Ω", "space")] {
            if first.summary.config.get(key) != r.summary.config.get(key) {
                return Err(bad_input(format!(
                    "{} and {} have different {what} ({} vs {}): a volume is a fraction of Ω, so runs over different spaces cannot be compared; run both over the same space",
                    first.dir.display(),
                    r.dir.display(),
                    describe(first.summary.config.get(key)),
                    describe(r.summary.config.get(key))
                )));
            }
        }
        let (a, b) = (criteria(&first.summary.config), criteria(&r.summary.config));
        if a != b {
            return Err(bad_input(format!(
                "{} and {} have different task criteria ({} vs {}): compare runs of the same task, differing only in the hand",
                first.dir.display(),
                r.dir.display(),
                describe(Some(&a)),
                describe(Some(&b))
            )));
        }
    }
    Ok(rows)
}

/// What decides success: the task name and the evaluator, without the hand it runs on.
fn criteria(config: &Value) -> Value {
    let mut evaluator = config.get("evaluator").cloned().unwrap_or(Value::Null);
    if let Some(b) = evaluator.get_mut("builtin").and_then(Value::as_object_mut) {
        b.remove("hand");
    }
    serde_json::json!({
        "task": config.get("task"),
        "evaluator": evaluator,
    })
}

fn describe(v: Option<&Value>) -> String {
    v.map_or("absent".into(), |v| {
        let s = v.to_string();
        if s.len() > 200 {
            format!("{}…", &s[..200])
        } else {
            s
        }
    })
}

fn sci(v: f64) -> String {
    format!("{v:.3e}")
}

/// The table `compare` prints.
pub fn table(rows: &[Row]) -> String {
    let mut out = String::new();
    let header = [
        "run",
        "volume (fraction of Ω)",
        "95 % interval",
        "ratio to first",
        "95 % interval",
        "success rate",
        "strategies",
        "evaluations",
    ];
    let mut cells: Vec<Vec<String>> = vec![header.iter().map(|s| s.to_string()).collect()];
    for (i, r) in rows.iter().enumerate() {
        let s = &r.summary;
        let (v, iv) = match r.volume() {
            Some(v) => (sci(v.fraction), format!("{} – {}", sci(v.low), sci(v.high))),
            None => ("not estimated".into(), String::new()),
        };
        let (q, iq) = match ratio(r, &rows[0]) {
            _ if i == 0 => ("1 (reference)".into(), String::new()),
            Some((q, lo, hi)) => (format!("{q:.3}"), format!("{lo:.3} – {hi:.3}")),
            None => ("–".into(), String::new()),
        };
        let best = s.best.as_ref();
        cells.push(vec![
            r.dir.display().to_string(),
            v,
            iv,
            q,
            iq,
            best.and_then(|b| b.success_rate)
                .map_or("–".into(), |x| format!("{x:.3}")),
            best.map_or("–".into(), |b| b.k.to_string()),
            s.evaluations.to_string(),
        ]);
    }
    let widths: Vec<usize> = (0..header.len())
        .map(|c| {
            cells
                .iter()
                .map(|row| row[c].chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    for row in &cells {
        let line: Vec<String> = row
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:<w$}"))
            .collect();
        let _ = writeln!(out, "{}", line.join("  ").trim_end());
    }
    out
}

/// The picture: each run's volume as a dot with its 95 % interval, in the report's style.
pub fn plot(rows: &[Row], path: &Path) -> Result<()> {
    ensure_font()?;
    let size = (800u32, 120 + 60 * rows.len() as u32);
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let vols: Vec<(f64, f64, f64)> = rows
        .iter()
        .filter_map(|r| r.volume().map(|v| (v.fraction, v.low, v.high)))
        .collect();
    if vols.is_empty() {
        return Err(bad_input(
            "none of the runs has a volume estimate: run them with pipeline.volume.evaluations > 0",
        ));
    }
    let hi = vols.iter().map(|v| v.2).fold(0.0, f64::max) * 1.1;
    let n = rows.len() as f64;
    let labels: Vec<String> = rows
        .iter()
        .map(|r| {
            r.dir.file_name().map_or(r.dir.display().to_string(), |f| {
                f.to_string_lossy().into_owned()
            })
        })
        .collect();
    let mut chart = ChartBuilder::on(&root)
        .caption("success volume, 95 % interval", (FONT, 30))
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(200)
        .build_cartesian_2d(0.0..hi.max(f64::MIN_POSITIVE), -0.5..n - 0.5)
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc("fraction of Ω")
        .axis_desc_style((FONT, 24))
        .label_style((FONT, 20))
        .x_labels(6)
        .x_label_formatter(&|v| format!("{v:.2e}"))
        .y_labels(rows.len())
        .y_label_formatter(&|y| {
            let i = y.round();
            if (y - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
                labels[i as usize].clone()
            } else {
                String::new()
            }
        })
        .light_line_style(RGBColor(0xee, 0xee, 0xee))
        .bold_line_style(RGBColor(0xdd, 0xdd, 0xdd))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for (i, r) in rows.iter().enumerate() {
        if let Some(v) = r.volume() {
            let y = i as f64;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(v.low, y), (v.high, y)],
                    SUCCESS.stroke_width(4),
                )))
                .map_err(|e| anyhow!("{e}"))?;
            chart
                .draw_series(std::iter::once(Circle::new(
                    (v.fraction, y),
                    8,
                    SUCCESS.filled(),
                )))
                .map_err(|e| anyhow!("{e}"))?;
        }
    }
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
