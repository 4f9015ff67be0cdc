//! `manifam report DIR`: a self-contained HTML report of a finished run.
//!
//! [`write_report`] reads the run directory's pinned files (`summary.json`, `samples.csv`,
//! `model.json`) and writes `DIR/report.html` with its pictures in `DIR/report_files/`. The page
//! needs no network and runs no script; it shows
//! - the run's Table 2 (Sun, King and Pollard 2021, §4.1): every candidate GMM_{m,k} with its
//!   variance scale r, squared distance to the test set, success rate and evaluations; the
//!   success volume with its 95 % interval when the run estimated it;
//! - the run's Figure 3 (§4.3) on a 2-D slice of θ: the data after stratified sampling, after
//!   relaxed-Gaussian sampling, after refinement, samples of the final mixture at r = 1 and at the
//!   reduced r, coloured by outcome label, with the winner's Gaussians as 1σ and 2σ ellipses;
//! - one card per Gaussian of the winner (a strategy): weight, success rate on fresh samples,
//!   and its rollouts when the task can be simulated (Figure 5 and the supplementary videos);
//! - evaluations and wall time per stage, the configuration and the seed.
//!
//! All user text (task, parameter and label names, configuration) is escaped (see [`html`]).

pub mod geometry;
pub mod html;
pub mod input;
pub mod rollouts;

use crate::plot::{self, LabelColours, ScatterPoint, SliceGaussian, SlicePlot};
use anyhow::{bail, Context, Result};
use geometry::Strategies;
use html::{escape, Page};
use input::{Sample, Samples, Summary};
use manifam::family::Family;
use rollouts::RolloutMedia;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Name of the directory beside `report.html` that holds its pictures.
pub const ASSETS_DIR: &str = "report_files";

/// Options of [`write_report`].
#[derive(Debug, Clone, PartialEq)]
pub struct ReportOptions {
    /// The two θ dimensions (0-based) of the plotted slice. Default: the run's `slice_dims`
    /// (for the 2D hand, dimensions 7 and 8 in the paper's 1-based numbering), else (0, 1).
    pub slice: Option<(usize, usize)>,
    /// Most samples drawn in each of Figure 3's model panels (rows 4 and 5). Default 1000, as the paper.
    pub model_samples: usize,
    /// Sampled rollouts overlaid in each strategy's animation. Default 6.
    pub rollouts_per_strategy: usize,
}

impl Default for ReportOptions {
    fn default() -> Self {
        ReportOptions {
            slice: None,
            model_samples: 1000,
            rollouts_per_strategy: 6,
        }
    }
}

/// Writes `run_dir/report.html` (pictures in `run_dir/report_files/`) and returns its path.
pub fn write_report(run_dir: &Path, opts: &ReportOptions) -> Result<PathBuf> {
    let summary = Summary::load(&run_dir.join("summary.json"))?;
    let samples = Samples::load(&run_dir.join("samples.csv"))?;
    let model_path = run_dir.join("model.json");
    let family = match (&summary.best, model_path.exists()) {
        (Some(_), true) => Some(
            Family::load(&model_path)
                .with_context(|| format!("reading {}", model_path.display()))?,
        ),
        _ => None,
    };
    let d = samples.names.len();
    let slice = opts
        .slice
        .or(summary.slice_dims.map(|[a, b]| (a, b)))
        .unwrap_or((0, 1.min(d.saturating_sub(1))));
    if d == 0 {
        bail!("samples.csv has no parameter columns");
    }
    if slice.0 >= d || slice.1 >= d {
        bail!("slice ({}, {}) is out of range: the task has {d} parameters, numbered 0 to {} (0-based)", slice.0, slice.1, d - 1);
    }
    if let Some(f) = &family {
        if f.dim() != d {
            bail!("model.json has {} parameters but samples.csv has {d}: they come from different runs", f.dim());
        }
    }

    let assets = run_dir.join(ASSETS_DIR);
    if assets.exists() {
        std::fs::remove_dir_all(&assets)
            .with_context(|| format!("clearing {}", assets.display()))?;
    }
    std::fs::create_dir_all(&assets).with_context(|| format!("creating {}", assets.display()))?;

    let ctx = Context_ {
        summary: &summary,
        samples: &samples,
        family: family.as_ref(),
        slice,
        opts,
        assets: &assets,
    };
    let page = ctx.render()?;
    let out = run_dir.join("report.html");
    let tmp = run_dir.join("report.html.tmp");
    std::fs::write(&tmp, page).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &out).with_context(|| format!("writing {}", out.display()))?;
    Ok(out)
}

/// Everything one rendering needs.
struct Context_<'a> {
    summary: &'a Summary,
    samples: &'a Samples,
    family: Option<&'a Family>,
    slice: (usize, usize),
    opts: &'a ReportOptions,
    assets: &'a Path,
}

/// A Figure 3 panel: the file, its caption and how many points it shows.
struct Panel {
    file: String,
    title: String,
    caption: String,
}

const STYLE: &str = r#"
:root { --ink:#1d2330; --muted:#5c6475; --line:#dfe3ea; --accent:#2557a7; --win:#e8f4ea; --winline:#2e9e44; }
* { box-sizing: border-box; }
body { margin: 0; font-family: "DejaVu Sans", "Helvetica Neue", Arial, sans-serif; color: var(--ink); background: #f6f7f9; line-height: 1.45; }
main { max-width: 1320px; margin: 0 auto; padding: 28px 32px 48px; background: #fff; }
h1 { font-size: 26px; margin: 0 0 4px; font-weight: 600; }
h2 { font-size: 20px; margin: 36px 0 10px; padding-bottom: 6px; border-bottom: 2px solid var(--line); font-weight: 600; }
h3 { font-size: 16px; margin: 0 0 8px; font-weight: 600; }
p, li { font-size: 14px; }
.sub { color: var(--muted); font-size: 14px; margin: 0 0 18px; }
.facts { display: flex; flex-wrap: wrap; gap: 12px; margin: 16px 0 8px; }
.fact { border: 1px solid var(--line); border-radius: 6px; padding: 8px 14px; min-width: 130px; }
.fact .k { color: var(--muted); font-size: 12px; text-transform: uppercase; letter-spacing: .04em; }
.fact .v { font-size: 18px; font-variant-numeric: tabular-nums; }
table { border-collapse: collapse; font-size: 13.5px; margin: 8px 0; }
th, td { padding: 5px 12px; border-bottom: 1px solid var(--line); text-align: right; font-variant-numeric: tabular-nums; }
th { background: #f0f2f5; font-weight: 600; }
td.l, th.l, .table2 th:last-child, .stages th:first-child, .outcomes th:first-child { text-align: left; }
tr.winner td { background: var(--win); font-weight: 600; }
tr.winner td:first-child { border-left: 4px solid var(--winline); }
tr.discarded td { color: #9aa0aa; }
.tag { display: inline-block; font-size: 11.5px; padding: 1px 7px; border-radius: 9px; background: #eceff3; color: var(--muted); font-weight: 500; }
.tag.win { background: var(--winline); color: #fff; }
.legend { display: flex; flex-wrap: wrap; gap: 6px 18px; font-size: 13px; margin: 8px 0 14px; }
.swatch { display: inline-block; width: 11px; height: 11px; border-radius: 50%; margin-right: 6px; vertical-align: -1px; }
.grid { display: grid; grid-template-columns: repeat(3, 1fr); gap: 18px; }
figure { margin: 0; }
figure img { width: 100%; height: auto; border: 1px solid var(--line); border-radius: 4px; }
figcaption { font-size: 12.5px; color: var(--muted); margin-top: 4px; }
.cards { display: grid; grid-template-columns: repeat(3, 1fr); gap: 18px; }
.cards.wide { grid-template-columns: 1fr; }
.cards.wide .media { grid-template-columns: 1fr 1fr; }
.cards.wide .media figure.strip { grid-column: 1 / span 2; }
.panel-note { font-size: 13px; }
.panel-note table { width: 100%; font-size: 12.5px; }
.panel-note th, .panel-note td { padding: 4px 6px; white-space: nowrap; }
.card { border: 1px solid var(--line); border-radius: 8px; padding: 14px 16px; }
.card .media { display: grid; grid-template-columns: 1fr; gap: 10px; margin-top: 10px; }
.card .media img { width: 100%; border: 1px solid var(--line); border-radius: 4px; }
.note { font-size: 12.5px; color: var(--muted); background: #f6f7f9; border-left: 3px solid var(--line); padding: 6px 10px; margin: 8px 0 0; }
.warn { font-size: 14px; background: #fff6e0; border-left: 3px solid #e0a000; padding: 8px 12px; }
pre { background: #f6f7f9; border: 1px solid var(--line); border-radius: 6px; padding: 10px 14px; font-size: 12.5px; overflow-x: auto; }
pre.config { column-count: 2; column-gap: 36px; column-rule: 1px solid var(--line); }
pre { white-space: pre-wrap; overflow-wrap: anywhere; }
code { font-family: "DejaVu Sans Mono", Menlo, Consolas, monospace; font-size: 12.5px; }
footer { margin-top: 40px; color: var(--muted); font-size: 12px; }
"#;

/// Figure 3's samples: the successes of stratified, relaxed and refinement sampling, and the
/// winner's fresh samples at r = 1 (showcase) and at its r (final validation).
struct StageSamples<'a> {
    stratified: Vec<&'a Sample>,
    relaxed: Vec<&'a Sample>,
    refine: Vec<&'a Sample>,
    showcase: Vec<&'a Sample>,
    validate: Vec<&'a Sample>,
}

/// One Figure 3 panel before it is drawn: points, ellipses, title, caption.
type PanelSpec = (Vec<ScatterPoint>, Vec<SliceGaussian>, String, String);

/// One strategy of the winner with the validation samples assigned to it.
struct StrategyRow<'a> {
    /// The Gaussian's index.
    index: usize,
    /// Validation samples (at r) it most likely produced.
    samples: Vec<&'a Sample>,
    /// Successes among them.
    successes: usize,
    /// Their success rate (none without samples).
    rate: Option<f64>,
    /// Success rate of the showcase samples (at r = 1) it most likely produced.
    rate_showcase: Option<f64>,
    /// Those showcase samples.
    showcase: usize,
}

/// The winner's strategies by weight, heaviest first, each with the samples assigned to it.
fn strategy_rows<'a>(
    st: &Strategies,
    validate: &[&'a Sample],
    showcase: &[&'a Sample],
) -> Vec<StrategyRow<'a>> {
    let assigned: Vec<usize> = validate.iter().map(|s| st.assign(&s.theta)).collect();
    let assigned_showcase: Vec<usize> = showcase.iter().map(|s| st.assign(&s.theta)).collect();
    let mut order: Vec<usize> = (0..st.len()).collect();
    order.sort_by(|&i, &j| st.weight(j).total_cmp(&st.weight(i)).then(i.cmp(&j)));
    order
        .into_iter()
        .map(|i| {
            let samples: Vec<&Sample> = validate
                .iter()
                .zip(&assigned)
                .filter(|(_, &a)| a == i)
                .map(|(s, _)| *s)
                .collect();
            let successes = samples.iter().filter(|s| s.success).count();
            let n_show = assigned_showcase.iter().filter(|&&a| a == i).count();
            let ok_show = showcase
                .iter()
                .zip(&assigned_showcase)
                .filter(|(s, &a)| a == i && s.success)
                .count();
            StrategyRow {
                index: i,
                rate: (!samples.is_empty()).then(|| successes as f64 / samples.len() as f64),
                rate_showcase: (n_show > 0).then(|| ok_show as f64 / n_show as f64),
                showcase: n_show,
                samples,
                successes,
            }
        })
        .collect()
}

/// The table of strategies: weight, success at r and at r = 1.
fn strategies_table(page: &mut Page, st: &Strategies, rows: &[StrategyRow<'_>], r: f64) {
    let table_rows: Vec<(String, Vec<String>)> = rows
        .iter()
        .map(|row| {
            (
                String::new(),
                vec![
                    (row.index + 1).to_string(),
                    format!("{:.3}", st.weight(row.index)),
                    format!(
                        "{} ({}/{})",
                        fmt_rate(row.rate),
                        row.successes,
                        row.samples.len()
                    ),
                    format!("{} ({})", fmt_rate(row.rate_showcase), row.showcase),
                ],
            )
        })
        .collect();
    page.table(
        "strategies",
        &[
            "strategy",
            "weight",
            &format!("success at r = {r:.3}"),
            "success at r = 1",
        ],
        &table_rows,
    );
}

fn fmt_rate(rate: Option<f64>) -> String {
    rate.map(|r| format!("{:.1}%", 100.0 * r))
        .unwrap_or_else(|| "–".into())
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "–".into())
}

fn fmt_seconds(s: f64) -> String {
    if s >= 120.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{s:.2} s")
    }
}

fn fmt_count(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push('\u{2009}');
        }
        out.push(c);
    }
    out
}

impl Context_<'_> {
    fn winner(&self) -> Option<(usize, usize)> {
        self.summary.best.as_ref().map(|b| (b.m, b.k))
    }

    fn rows_of<'s>(
        &'s self,
        stage: &'s str,
        mk: Option<(usize, usize)>,
    ) -> impl Iterator<Item = &'s Sample> + 's {
        self.samples
            .rows
            .iter()
            .filter(move |s| s.stage == stage && mk.is_none_or(|(m, k)| s.m == m && s.k == k))
    }

    /// The validation samples of candidate (m, k) at its final r: the last validation batch (an
    /// earlier one, at a larger r, missed the target and sent the search lower).
    fn final_validation(&self, mk: (usize, usize)) -> Vec<&Sample> {
        let last = self
            .rows_of("validate", Some(mk))
            .map(|s| s.iteration)
            .max();
        self.rows_of("validate", Some(mk))
            .filter(|s| Some(s.iteration) == last)
            .collect()
    }

    /// The built-in evaluator the run used: the config's `evaluator.builtin.name`, else the task
    /// name when the config names no evaluator; `None` for external evaluators.
    fn simulator(&self) -> Option<String> {
        match self.summary.config.get("evaluator") {
            Some(e) => e
                .get("builtin")
                .and_then(|b| b.get("name"))
                .and_then(|n| n.as_str())
                .map(str::to_string),
            None => Some(self.summary.task.clone()),
        }
    }

    /// The run's `[hand]` table (`evaluator.builtin.hand`), when it set one.
    fn hand(&self) -> Option<serde_json::Map<String, serde_json::Value>> {
        self.summary
            .config
            .get("evaluator")?
            .get("builtin")?
            .get("hand")?
            .as_object()
            .cloned()
    }

    fn name(&self, i: usize) -> String {
        self.samples.names[i].clone()
    }

    fn render(&self) -> Result<String> {
        let s = self.summary;
        let colours = LabelColours::new(
            self.samples
                .rows
                .iter()
                .map(|r| (r.display_label(), r.success, 1)),
        );
        let mut page = Page::default();
        page.raw("<main>");
        page.element("h1", "", &format!("Manipulation family of “{}”", s.task));
        page.element(
            "p",
            "sub",
            &format!(
                "Run report · seed {} · manifam {} · {} thread{} · method of Sun, King and Pollard (2021)",
                s.seed,
                s.manifam_version.as_deref().unwrap_or("?"),
                s.threads.map(|t| t.to_string()).unwrap_or_else(|| "?".into()),
                if s.threads == Some(1) { "" } else { "s" }
            ),
        );
        self.facts(&mut page);
        self.table2(&mut page);
        self.figure3(&mut page, &colours)?;
        self.strategies(&mut page, &colours)?;
        self.stages(&mut page);
        self.config(&mut page);
        page.raw("<footer>");
        page.text(&format!(
            "Generated by manifam {} from summary.json, samples.csv and model.json. Pictures are in {ASSETS_DIR}/ beside this file.",
            s.manifam_version.as_deref().unwrap_or("")
        ));
        page.raw("</footer></main>");
        Ok(page.finish(&format!("manifam report: {}", s.task), STYLE))
    }

    fn facts(&self, page: &mut Page) {
        let s = self.summary;
        let rate = if s.evaluations > 0 {
            Some(s.successes as f64 / s.evaluations as f64)
        } else {
            None
        };
        let mut facts = vec![
            ("Task", s.task.clone()),
            ("Seed", s.seed.to_string()),
            ("Evaluations", fmt_count(s.evaluations)),
            (
                "Successes",
                format!("{} ({})", fmt_count(s.successes), fmt_rate(rate)),
            ),
            ("Wall time", fmt_seconds(s.seconds)),
        ];
        match &s.best {
            Some(b) => {
                let label = if s.target_met {
                    "Winner"
                } else {
                    "Closest (target not met)"
                };
                facts.push((label, format!("m = {}, k = {}", b.m, b.k)));
                facts.push(("Variance scale r", format!("{:.3}", b.r)));
                facts.push(("Success rate at r", fmt_rate(b.success_rate)));
                if let Some(iv) = &b.success_interval {
                    facts.push((
                        "Its 95 % Wilson interval",
                        format!(
                            "{} to {} ({:.0} effective trials)",
                            fmt_rate(Some(iv.low)),
                            fmt_rate(Some(iv.high)),
                            iv.trials
                        ),
                    ));
                }
            }
            None => facts.push(("Winner", "none".into())),
        }
        if let Some(v) = &s.volume {
            facts.push((
                "Success volume (of Ω)",
                format!(
                    "{:.3e} (95 %: {:.3e} – {:.3e}; {} evaluations)",
                    v.fraction,
                    v.low,
                    v.high,
                    fmt_count(v.evaluations)
                ),
            ));
        }
        page.raw("<div class=\"facts\">");
        for (k, v) in facts {
            page.raw("<div class=\"fact\">")
                .element("div", "k", k)
                .element("div", "v", &v)
                .raw("</div>");
        }
        page.raw("</div>");
        if s.best.is_some() && !s.target_met {
            page.element(
                "p",
                "warn",
                "No candidate model reached the target success rate: model.json holds the one that came closest (\"target_met\": false), shown here. Check its success rate before planning with it.",
            );
        } else if s.best.is_none() {
            page.element(
                "p",
                "warn",
                "No candidate model reached the target success rate, so there is no winning family: the figures show the sampled data only.",
            );
        } else if self.family.is_none() {
            page.element("p", "warn", "The run names a winner but model.json is missing, so the model's figures are left out.");
        }
    }

    fn table2(&self, page: &mut Page) {
        page.element("h2", "", "Candidate models (the run's Table 2)");
        page.element(
            "p",
            "",
            "Each candidate is a Gaussian mixture GMM_{m,k} with k Gaussians on the first m principal components, refined by \
             inverse-model sampling and then narrowed by the variance scale r until it reaches the target success rate (§3.4). \
             The winner has the smallest squared distance to the unbiased test set (§3.5.1).",
        );
        let winner = self.winner();
        let rows: Vec<(String, Vec<String>)> = self
            .summary
            .candidates
            .iter()
            .map(|c| {
                let is_winner = winner == Some((c.m, c.k)) && !c.discarded.is_discarded();
                let status = if is_winner {
                    "<span class=\"tag win\">winner</span>".to_string()
                } else if c.discarded.is_discarded() {
                    format!(
                        "<span class=\"tag\">discarded</span> {}",
                        escape(c.discarded.reason().unwrap_or(""))
                    )
                } else {
                    "kept".to_string()
                };
                let class = if is_winner {
                    "winner"
                } else if c.discarded.is_discarded() {
                    "discarded"
                } else {
                    ""
                };
                (
                    class.to_string(),
                    vec![
                        c.m.to_string(),
                        c.k.to_string(),
                        fmt_opt(c.r, 3),
                        fmt_opt(c.squared_distance, 1),
                        fmt_rate(c.success_rate),
                        fmt_count(c.evaluations),
                        format!("<span style=\"display:block;text-align:left\">{status}</span>"),
                    ],
                )
            })
            .collect();
        if rows.is_empty() {
            page.element("p", "note", "The run built no candidate models.");
        } else {
            page.table(
                "table2",
                &[
                    "m",
                    "k",
                    "variance scale r",
                    "squared distance",
                    "success rate",
                    "evaluations",
                    "status",
                ],
                &rows,
            );
        }
    }

    /// Plot ranges for the slice: the extent of everything Figure 3 draws, padded, inside Ω.
    fn ranges(
        &self,
        panels: &[&[ScatterPoint]],
        gaussians: &[SliceGaussian],
    ) -> ((f64, f64), (f64, f64)) {
        let (mut x, mut y) = (
            (f64::INFINITY, f64::NEG_INFINITY),
            (f64::INFINITY, f64::NEG_INFINITY),
        );
        let mut grow = |px: f64, py: f64| {
            if px.is_finite() && py.is_finite() {
                x = (x.0.min(px), x.1.max(px));
                y = (y.0.min(py), y.1.max(py));
            }
        };
        for p in panels.iter().flat_map(|p| p.iter()) {
            grow(p.x, p.y);
        }
        for g in gaussians {
            for (px, py) in plot::ellipse_outline(g.mean, g.cov, 2.0, 32) {
                grow(px, py);
            }
        }
        if !x.0.is_finite() {
            return ((0.0, 1.0), (0.0, 1.0));
        }
        let pad = |(lo, hi): (f64, f64), bounds: Option<(f64, f64)>| {
            let w = (hi - lo).max(1e-9);
            let (mut a, mut b) = (lo - 0.05 * w, hi + 0.05 * w);
            if let Some((l, u)) = bounds.filter(|(l, u)| l.is_finite() && u.is_finite() && u > l) {
                a = a.max(l);
                b = b.min(u);
            }
            (a, b)
        };
        let bounds = |i: usize| self.family.map(|f| (f.lower[i], f.upper[i]));
        (pad(x, bounds(self.slice.0)), pad(y, bounds(self.slice.1)))
    }

    fn point(&self, s: &Sample, colour: plotters::style::RGBColor) -> ScatterPoint {
        ScatterPoint {
            x: s.theta[self.slice.0],
            y: s.theta[self.slice.1],
            colour,
        }
    }

    /// Draws Figure 3's panels (points, ellipses, title, caption) on common ranges into the
    /// assets directory as `figure3-1.png`, `figure3-2.png`, ….
    fn slice_panels(
        &self,
        specs: impl Iterator<Item = (Vec<ScatterPoint>, Vec<SliceGaussian>, String, String)>,
        ranges: ((f64, f64), (f64, f64)),
    ) -> Result<Vec<Panel>> {
        let (a, b) = self.slice;
        let mut panels = Vec::new();
        for (i, (points, gaussians, title, caption)) in specs.enumerate() {
            let file = format!("figure3-{}.png", i + 1);
            let plot = SlicePlot {
                title: title.clone(),
                x_label: self.name(a),
                y_label: self.name(b),
                x_range: ranges.0,
                y_range: ranges.1,
                points,
                gaussians,
                size: (800, 800),
            };
            plot::slice_png(&plot, &self.assets.join(&file))?;
            panels.push(Panel {
                file,
                title,
                caption,
            });
        }
        Ok(panels)
    }

    /// The successes of the sampling stages and the winner's fresh samples, Figure 3's rows.
    fn stage_samples(&self, winner: Option<(usize, usize)>) -> StageSamples<'_> {
        let stratified: Vec<&Sample> = self
            .rows_of("stratified", None)
            .filter(|s| s.success)
            .collect();
        let relaxed: Vec<&Sample> = self
            .rows_of("relaxed", None)
            .filter(|s| s.success)
            .collect();
        let refine: Vec<&Sample> = match winner {
            Some(mk) => self
                .rows_of("refine", Some(mk))
                .filter(|s| s.success)
                .collect(),
            None => Vec::new(),
        };
        let showcase: Vec<&Sample> = match winner {
            Some(mk) => self
                .rows_of("showcase", Some(mk))
                .chain(self.rows_of("showcase", None).filter(|s| s.m == 0))
                .take(self.opts.model_samples)
                .collect(),
            None => Vec::new(),
        };
        let validate: Vec<&Sample> = match winner {
            Some(mk) => self
                .final_validation(mk)
                .into_iter()
                .take(self.opts.model_samples)
                .collect(),
            None => Vec::new(),
        };
        StageSamples {
            stratified,
            relaxed,
            refine,
            showcase,
            validate,
        }
    }

    /// Figure 3: the slice through the data at five stages, one panel each.
    fn figure3(&self, page: &mut Page, colours: &LabelColours) -> Result<()> {
        self.figure3_intro(page);
        let winner = self.winner();
        let samples = self.stage_samples(winner);
        let rows = self.figure3_points(&samples, colours);
        let (e1, er, r) = self.winner_ellipses();
        let all_rows: Vec<&[ScatterPoint]> = rows.iter().map(Vec::as_slice).collect();
        let (xr, yr) = self.ranges(&all_rows, &[e1.clone(), er.clone()].concat());
        let specs = self.figure3_specs(rows, &samples, (e1, er, r), winner);
        // Without a winner only the sampling stages have anything to show.
        let shown = if winner.is_some() { specs.len() } else { 2 };
        let panels = self.slice_panels(specs.into_iter().take(shown), (xr, yr))?;
        legend(page, colours);
        page.raw("<div class=\"grid\">");
        for p in &panels {
            page.raw("<figure>")
                .image(&format!("{ASSETS_DIR}/{}", p.file), &p.title, 400)
                .raw("<figcaption>")
                .text(&p.caption)
                .raw("</figcaption></figure>");
        }
        if winner.is_some() {
            outcomes_note(page, colours, &samples.showcase, &samples.validate, r);
        }
        page.raw("</div>");
        Ok(())
    }

    /// Figure 3's heading and the paragraph that explains its slice and rows.
    fn figure3_intro(&self, page: &mut Page) {
        let (a, b) = self.slice;
        page.element("h2", "", "Sampled data at five stages (the run's Figure 3)");
        page.element(
            "p",
            "",
            &format!(
                "Slice of θ: “{}” (dimension {a}) against “{}” (dimension {b}), 0-based; choose another with --slice I,J. \
                 Rows 1–3 show the successful data set as it grows (grey: carried over from earlier stages); rows 4–5 show fresh \
                 samples of the winning family coloured by outcome. Ellipses are the winner's Gaussians (1σ solid, 2σ faint), numbered as the strategies below.",
                self.name(a),
                self.name(b)
            ),
        );
    }

    /// The points of Figure 3's five panels: the growing successful data set (earlier stages
    /// grey), then fresh samples of the winner by label.
    fn figure3_points(
        &self,
        s: &StageSamples<'_>,
        colours: &LabelColours,
    ) -> [Vec<ScatterPoint>; 5] {
        let carried = |rows: &[&Sample]| {
            rows.iter()
                .map(|s| self.point(s, plot::CARRIED))
                .collect::<Vec<_>>()
        };
        let fresh = |rows: &[&Sample]| {
            rows.iter()
                .map(|s| self.point(s, plot::SUCCESS))
                .collect::<Vec<_>>()
        };
        let initial: Vec<&Sample> = s
            .stratified
            .iter()
            .chain(s.relaxed.iter())
            .copied()
            .collect();
        [
            fresh(&s.stratified),
            [carried(&s.stratified), fresh(&s.relaxed)].concat(),
            [carried(&initial), fresh(&s.refine)].concat(),
            self.labelled_points(&s.showcase, colours),
            self.labelled_points(&s.validate, colours),
        ]
    }

    /// `rows` coloured by label, failures first and successes on top, so the family's shape
    /// stays visible.
    fn labelled_points(&self, rows: &[&Sample], colours: &LabelColours) -> Vec<ScatterPoint> {
        let mut pts: Vec<(bool, ScatterPoint)> = rows
            .iter()
            .map(|s| {
                (
                    s.success,
                    self.point(s, colours.colour(s.display_label(), s.success)),
                )
            })
            .collect();
        pts.sort_by_key(|(ok, _)| *ok);
        pts.into_iter().map(|(_, p)| p).collect()
    }

    /// The winner's Gaussians in the slice at r = 1 and at its variance scale r, and r (1 when
    /// there is no winner).
    fn winner_ellipses(&self) -> (Vec<SliceGaussian>, Vec<SliceGaussian>, f64) {
        let strategies = self.family.map(Strategies::new);
        let ellipses = |scale: f64| -> Vec<SliceGaussian> {
            strategies
                .as_ref()
                .map(|st| {
                    (0..st.len())
                        .map(|i| st.slice(i, self.slice, scale))
                        .collect()
                })
                .unwrap_or_default()
        };
        let r = strategies
            .as_ref()
            .map(|s| s.variance_scale())
            .unwrap_or(1.0);
        (ellipses(1.0), ellipses(r), r)
    }

    /// Figure 3's panels: points, ellipses, title and caption of each.
    fn figure3_specs(
        &self,
        [row1, row2, row3, row4, row5]: [Vec<ScatterPoint>; 5],
        s: &StageSamples<'_>,
        (e1, er, r): (Vec<SliceGaussian>, Vec<SliceGaussian>, f64),
        winner: Option<(usize, usize)>,
    ) -> Vec<PanelSpec> {
        let n_strat = self.rows_of("stratified", None).count();
        let n_relaxed = self.rows_of("relaxed", None).count();
        let mk = winner
            .map(|(m, k)| format!("GMM_{{{m},{k}}}"))
            .unwrap_or_else(|| "no winner".into());
        vec![
            (
                row1,
                vec![],
                "1 · Stratified sampling".into(),
                format!(
                    "{} successes of {} stratified samples of Ω.",
                    s.stratified.len(),
                    n_strat
                ),
            ),
            (
                row2,
                vec![],
                "2 · Relaxed-Gaussian sampling".into(),
                format!(
                    "{} successes added from {} samples of relaxed Gaussians N(μ, sΣ).",
                    s.relaxed.len(),
                    n_relaxed
                ),
            ),
            (
                row3,
                e1.clone(),
                "3 · After refinement".into(),
                format!(
                    "{} successes added by refining {mk} with its inverse model.",
                    s.refine.len()
                ),
            ),
            (
                row4,
                e1,
                "4 · Final GMM, r = 1".into(),
                format!(
                    "{} fresh samples of {mk} before variance reduction, by label.",
                    s.showcase.len()
                ),
            ),
            (
                row5,
                er,
                format!("5 · After variance reduction, r = {r:.3}"),
                format!(
                    "{} fresh samples of {mk} at r = {r:.3}, by label.",
                    s.validate.len()
                ),
            ),
        ]
    }

    /// The section on the winner's strategies: a table of their success rates, then one card
    /// per strategy with its scatter plot and rollouts.
    fn strategies(&self, page: &mut Page, colours: &LabelColours) -> Result<()> {
        page.element("h2", "", "Strategies of the winning family");
        let (Some(family), Some((m, k))) = (self.family, self.winner()) else {
            page.element(
                "p",
                "note",
                "There is no winning family, hence no strategies to show.",
            );
            return Ok(());
        };
        let st = Strategies::new(family);
        let r = st.variance_scale();
        page.element(
            "p",
            "",
            &format!(
                "Each Gaussian of GMM_{{{m},{k}}} is one strategy. Its success rate is measured on the run's fresh samples of the family at r = {r:.3}, \
                 each assigned to the Gaussian most likely to have produced it."
            ),
        );
        let validate = self.final_validation((m, k));
        let showcase: Vec<&Sample> = self
            .rows_of("showcase", Some((m, k)))
            .chain(self.rows_of("showcase", None).filter(|s| s.m == 0))
            .collect();
        let rows = strategy_rows(&st, &validate, &showcase);
        strategies_table(page, &st, &rows, r);
        let media = self.strategy_pictures(&st, &rows, &validate, colours)?;
        self.strategy_cards(page, &st, &rows, &media, colours)
    }

    /// Each strategy's scatter plot (its own validation samples over everyone's, grey) and its
    /// rollouts, in the order of `rows`.
    fn strategy_pictures(
        &self,
        st: &Strategies,
        rows: &[StrategyRow<'_>],
        validate: &[&Sample],
        colours: &LabelColours,
    ) -> Result<Vec<(String, RolloutMedia)>> {
        let r = st.variance_scale();
        let all_gaussians: Vec<SliceGaussian> =
            (0..st.len()).map(|i| st.slice(i, self.slice, r)).collect();
        let carried: Vec<ScatterPoint> = validate
            .iter()
            .map(|s| self.point(s, plot::CARRIED))
            .collect();
        let (xr, yr) = self.ranges(&[&carried], &all_gaussians);
        let mut media = Vec::new();
        for row in rows {
            let i = row.index;
            let stem = format!("strategy-{}", i + 1);
            let mut points = carried.clone();
            points.extend(self.labelled_points(&row.samples, colours));
            let mut gaussians = all_gaussians.clone();
            gaussians[i].highlight = true;
            let scatter = format!("{stem}-scatter.png");
            let plot = SlicePlot {
                title: format!("Strategy {} · w = {:.3}", i + 1, st.weight(i)),
                x_label: self.name(self.slice.0),
                y_label: self.name(self.slice.1),
                x_range: xr,
                y_range: yr,
                points,
                gaussians,
                size: (800, 800),
            };
            plot::slice_png(&plot, &self.assets.join(&scatter))?;
            let success = row
                .samples
                .iter()
                .find(|s| s.success)
                .map(|s| s.theta.as_slice());
            let sampled: Vec<Vec<f64>> = row
                .samples
                .iter()
                .take(self.opts.rollouts_per_strategy)
                .map(|s| s.theta.clone())
                .collect();
            media.push((
                scatter,
                rollouts::rollout_media(
                    self.simulator().as_deref(),
                    self.hand().as_ref(),
                    success,
                    &sampled,
                    self.assets,
                    &stem,
                )?,
            ));
        }
        Ok(media)
    }

    /// One card per strategy (its line and pictures), after a note when no strategy could be
    /// animated for one reason.
    fn strategy_cards(
        &self,
        page: &mut Page,
        st: &Strategies,
        rows: &[StrategyRow<'_>],
        media: &[(String, RolloutMedia)],
        colours: &LabelColours,
    ) -> Result<()> {
        let r = st.variance_scale();
        let wide = media
            .iter()
            .any(|(_, m)| matches!(m, RolloutMedia::Pictures { .. }));
        let reasons: Vec<&str> = media
            .iter()
            .filter_map(|(_, m)| match m {
                RolloutMedia::Unavailable(reason) => Some(reason.as_str()),
                RolloutMedia::Pictures { .. } => None,
            })
            .collect();
        if let Some(first) = reasons.first().filter(|f| reasons.iter().all(|r| r == *f)) {
            page.element("p", "note", &format!("No animation: {first}."));
        }
        page.raw(if wide {
            "<div class=\"cards wide\">"
        } else {
            "<div class=\"cards\">"
        });
        for (row, (scatter, media)) in rows.iter().zip(media) {
            let i = row.index;
            page.raw("<div class=\"card\">");
            page.element("h3", "", &format!("Strategy {}", i + 1));
            let line = strategy_line(
                st.weight(i),
                row.rate,
                row.successes,
                &row.samples,
                r,
                colours,
            );
            page.raw("<p>").raw(&line).raw("</p>");
            page.raw("<div class=\"media\">");
            self.strategy_media(page, media, scatter, row.samples.len(), &reasons)?;
            page.raw("</div></div>");
        }
        page.raw("</div>");
        Ok(())
    }

    /// A strategy card's pictures: the rollouts when there are any, and its scatter plot.
    fn strategy_media(
        &self,
        page: &mut Page,
        media: &RolloutMedia,
        scatter: &str,
        samples: usize,
        reasons: &[&str],
    ) -> Result<()> {
        match media {
            RolloutMedia::Pictures {
                filmstrip,
                overlay,
                overlay_caption,
            } => {
                let file = |p: &PathBuf| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .map(str::to_string)
                        .context("rollout picture without a file name")
                };
                page.raw("<figure class=\"strip\">").image(
                    &format!("{ASSETS_DIR}/{}", file(filmstrip)?),
                    "filmstrip",
                    1200,
                );
                page.raw("<figcaption>")
                    .text("One successful rollout of this strategy, left to right (as the paper's Figure 5).")
                    .raw("</figcaption></figure>");
                page.raw("<figure>").image(
                    &format!("{ASSETS_DIR}/{}", file(overlay)?),
                    "animation",
                    600,
                );
                let caption = overlay_caption.clone().unwrap_or_else(|| {
                    format!(
                        "{} sampled rollouts of this strategy overlaid.",
                        self.opts.rollouts_per_strategy.min(samples)
                    )
                });
                page.raw("<figcaption>")
                    .text(&caption)
                    .raw("</figcaption></figure>");
                page.raw("<figure>").image(
                    &format!("{ASSETS_DIR}/{scatter}"),
                    "strategy scatter",
                    600,
                );
                page.raw("<figcaption>")
                    .text("Fresh samples of this strategy by outcome; grey: the other strategies.")
                    .raw("</figcaption></figure>");
            }
            RolloutMedia::Unavailable(reason) => {
                page.raw("<figure>").image(
                    &format!("{ASSETS_DIR}/{scatter}"),
                    "strategy scatter",
                    400,
                );
                page.raw("<figcaption>")
                    .text("Fresh samples of this strategy by outcome; grey: the other strategies.")
                    .raw("</figcaption></figure>");
                if reasons.iter().any(|r| r != reason) {
                    page.element("p", "note", &format!("No animation: {reason}."));
                }
            }
        }
        Ok(())
    }

    fn stages(&self, page: &mut Page) {
        page.element("h2", "", "Evaluations and time per stage");
        let total_seconds: f64 = self.summary.stages.iter().map(|s| s.seconds).sum();
        let mut rows: Vec<(String, Vec<String>)> = self
            .summary
            .stages
            .iter()
            .map(|s| {
                let rate = (s.evaluations > 0).then(|| s.successes as f64 / s.evaluations as f64);
                let share = if total_seconds > 0.0 {
                    format!("{:.0}%", 100.0 * s.seconds / total_seconds)
                } else {
                    "–".into()
                };
                (
                    String::new(),
                    vec![
                        format!(
                            "<span style=\"display:block;text-align:left\">{}</span>",
                            escape(&s.stage)
                        ),
                        fmt_count(s.evaluations),
                        fmt_count(s.successes),
                        fmt_rate(rate),
                        fmt_seconds(s.seconds),
                        share,
                        s.evaluator_seconds
                            .map(fmt_seconds)
                            .unwrap_or_else(|| "–".into()),
                        s.store_seconds
                            .map(fmt_seconds)
                            .unwrap_or_else(|| "–".into()),
                        match (s.evaluator_seconds, s.store_seconds) {
                            (Some(e), Some(st)) => fmt_seconds((s.seconds - e - st).max(0.0)),
                            _ => "–".into(),
                        },
                    ],
                )
            })
            .collect();
        let s = self.summary;
        let rate = (s.evaluations > 0).then(|| s.successes as f64 / s.evaluations as f64);
        rows.push((
            "total".into(),
            vec![
                "<b style=\"display:block;text-align:left\">whole run</b>".into(),
                fmt_count(s.evaluations),
                fmt_count(s.successes),
                fmt_rate(rate),
                fmt_seconds(s.seconds),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
            ],
        ));
        page.table(
            "stages",
            &[
                "stage",
                "evaluations",
                "successes",
                "success rate",
                "wall time",
                "share of time",
                "in the evaluator",
                "in the store",
                "the rest (fitting, sampling)",
            ],
            &rows,
        );
        if let Some(e) = self
            .summary
            .evaluator_errors
            .as_ref()
            .filter(|e| e.count > 0)
        {
            let why: Vec<String> = e
                .reasons
                .iter()
                .map(|(r, n)| format!("{n} × {r}"))
                .collect();
            page.element(
                "p",
                "",
                &format!(
                    "{} θ ended as evaluator_error (the evaluator failed on them alone; they count as failures): {}. The run log has each one.",
                    e.count,
                    why.join(", ")
                ),
            );
        }
    }

    fn config(&self, page: &mut Page) {
        let s = self.summary;
        page.element("h2", "", "Configuration");
        let mut p = String::new();
        let _ = write!(
            p,
            "Seed <b>{}</b>; task “{}”. The configuration as the run recorded it:",
            s.seed,
            escape(&s.task)
        );
        page.raw("<p>").raw(&p).raw("</p>");
        let mut text = String::new();
        readable_json(&s.config, 0, &mut text);
        // Long configurations flow into two columns; short ones stay in one.
        page.raw(if text.lines().count() > 40 {
            "<pre class=\"config\"><code>"
        } else {
            "<pre><code>"
        })
        .text(&text)
        .raw("</code></pre>");
    }
}

/// Pretty JSON with arrays of plain values on one line (bounds, name lists), so a configuration
/// reads as a page rather than a column of numbers.
fn readable_json(v: &serde_json::Value, indent: usize, out: &mut String) {
    use serde_json::Value;
    let pad = |n: usize| "  ".repeat(n);
    match v {
        Value::Object(map) if !map.is_empty() => {
            out.push_str("{\n");
            for (i, (k, v)) in map.iter().enumerate() {
                let _ = write!(out, "{}{}: ", pad(indent + 1), Value::String(k.clone()));
                readable_json(v, indent + 1, out);
                out.push_str(if i + 1 < map.len() { ",\n" } else { "\n" });
            }
            let _ = write!(out, "{}}}", pad(indent));
        }
        Value::Array(items) if items.iter().any(|x| x.is_object() || x.is_array()) => {
            out.push_str("[\n");
            for (i, x) in items.iter().enumerate() {
                out.push_str(&pad(indent + 1));
                readable_json(x, indent + 1, out);
                out.push_str(if i + 1 < items.len() { ",\n" } else { "\n" });
            }
            let _ = write!(out, "{}]", pad(indent));
        }
        Value::Array(items) => {
            let parts: Vec<String> = items.iter().map(|x| x.to_string()).collect();
            let _ = write!(out, "[{}]", parts.join(", "));
        }
        other => out.push_str(&other.to_string()),
    }
}

/// The sixth cell of Figure 3: the outcome mix of rows 4 and 5, the numbers behind their colours.
fn outcomes_note(
    page: &mut Page,
    colours: &LabelColours,
    showcase: &[&Sample],
    validate: &[&Sample],
    r: f64,
) {
    // The sixth cell: the outcome mix of rows 4 and 5, the numbers behind their colours.
    let count = |rows: &[&Sample], label: &str, ok: bool| {
        rows.iter()
            .filter(|s| s.success == ok && s.display_label() == label)
            .count()
    };
    let pct = |n: usize, of: usize| {
        if of > 0 {
            format!("{n} ({:.1}%)", 100.0 * n as f64 / of as f64)
        } else {
            "–".into()
        }
    };
    let table: Vec<(String, Vec<String>)> = colours
            .entries()
            .iter()
            .map(|e| {
                let name = format!(
                    "<span style=\"display:block;text-align:left\"><span class=\"swatch\" style=\"background:{}\"></span>{}</span>",
                    plot::hex(e.colour),
                    escape(&e.label)
                );
                (
                    String::new(),
                    vec![
                        name,
                        pct(count(showcase, &e.label, e.success), showcase.len()),
                        pct(count(validate, &e.label, e.success), validate.len()),
                    ],
                )
            })
            .filter(|(_, cells)| !(cells[1].starts_with("0 ") && cells[2].starts_with("0 ")))
            .collect();
    page.raw("<div class=\"panel-note\">")
        .element("h3", "", "Outcomes of the fresh samples");
    page.table(
        "outcomes",
        &["label", "row 4 (r = 1)", &format!("row 5 (r = {r:.3})")],
        &table,
    );
    page.element(
            "p",
            "note",
            "Rows 4 and 5 sample the winning family itself, so their success rates are the family's before and after variance reduction.",
        );
    page.raw("</div>");
}

/// A strategy card's first line: weight, success rate and the failures by label, as HTML.
fn strategy_line(
    weight: f64,
    rate: Option<f64>,
    ok: usize,
    mine: &[&Sample],
    r: f64,
    colours: &LabelColours,
) -> String {
    let mut failures: Vec<(String, usize)> = Vec::new();
    for s in mine.iter().filter(|s| !s.success) {
        match failures.iter_mut().find(|(l, _)| l == s.display_label()) {
            Some(f) => f.1 += 1,
            None => failures.push((s.display_label().to_string(), 1)),
        }
    }
    failures.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut line = format!(
        "weight <b>{:.3}</b> · success <b>{}</b> ({ok} of {} fresh samples at r = {r:.3})",
        weight,
        fmt_rate(rate),
        mine.len()
    );
    if !failures.is_empty() {
        line.push_str(" · failures: ");
        let parts: Vec<String> = failures
            .iter()
            .map(|(l, n)| {
                format!(
                    "<span class=\"swatch\" style=\"background:{}\"></span>{} {n}",
                    plot::hex(colours.colour(l, false)),
                    escape(l)
                )
            })
            .collect();
        line.push_str(&parts.join(", "));
    }
    line
}

fn legend(page: &mut Page, colours: &LabelColours) {
    page.raw("<div class=\"legend\">");
    for e in colours.entries() {
        let _ = page.raw(&format!(
            "<span><span class=\"swatch\" style=\"background:{}\"></span>",
            plot::hex(e.colour)
        ));
        page.text(&e.label).raw(&format!(
            " <span style=\"color:#8a909c\">({})</span></span>",
            fmt_count(e.count)
        ));
    }
    page.raw(&format!(
        "<span><span class=\"swatch\" style=\"background:{}\"></span>earlier stages</span>",
        plot::hex(plot::CARRIED)
    ));
    page.raw("</div>");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readable_json_keeps_plain_arrays_on_one_line_and_stays_valid() {
        let v = serde_json::json!({"a": [1, 2.5, "x"], "b": {"c": [[1, 2], [3]], "d": null}, "e": {}, "f": []});
        let mut text = String::new();
        readable_json(&v, 0, &mut text);
        assert!(text.contains("\"a\": [1, 2.5, \"x\"]"), "{text}");
        assert!(
            text.contains("\n      [1, 2],\n      [3]\n    ],"),
            "{text}"
        );
        let back: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(back, v);
    }

    #[test]
    fn counts_are_grouped_by_thousands() {
        assert_eq!(fmt_count(7), "7");
        assert_eq!(fmt_count(1234567), "1\u{2009}234\u{2009}567");
    }
}
