//! Progress of a run: one indicatif bar per stage (evaluations per second, successes, the current
//! (m, k), an ETA) when stdout is a terminal; otherwise one status line per stage on stderr.
//! Either way the stage lines and the pipeline's messages go to the run log.

use crate::log::Log;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};
use manifam::pipeline::{Event, Stage};
use std::io::IsTerminal;
use std::time::Instant;

struct Current {
    stage: Stage,
    m: usize,
    k: usize,
    evaluations: u64,
    successes: u64,
    replayed: u64,
    started: Instant,
    bar: Option<ProgressBar>,
}

/// Turns pipeline [`Event`]s into bars and log lines.
pub struct Progress {
    log: Log,
    bars: Option<MultiProgress>,
    current: Option<Current>,
}

fn what(stage: Stage, m: usize, k: usize) -> String {
    if m == 0 && k == 0 {
        stage.as_str().to_string()
    } else {
        format!("{} (m={m}, k={k})", stage.as_str())
    }
}

impl Progress {
    /// Bars if stdout is a terminal and `quiet` is false; status lines otherwise.
    pub fn new(log: Log, quiet: bool) -> Progress {
        let bars = (!quiet && std::io::stdout().is_terminal())
            .then(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr()));
        if let Some(b) = &bars {
            log.attach_bars(b.clone());
        }
        Progress {
            log,
            bars,
            current: None,
        }
    }

    fn finish_stage(&mut self) {
        if let Some(c) = self.current.take() {
            if let Some(bar) = &c.bar {
                bar.finish_and_clear();
            }
            let secs = c.started.elapsed().as_secs_f64();
            let replayed = if c.replayed > 0 {
                format!(" ({} from the store)", c.replayed)
            } else {
                String::new()
            };
            self.log.line(&format!(
                "{}: {} evaluations{replayed}, {} successes, {secs:.1} s",
                what(c.stage, c.m, c.k),
                c.evaluations,
                c.successes
            ));
        }
    }

    /// Handles one event.
    pub fn event(&mut self, event: &Event) {
        match event {
            Event::StageStarted {
                stage,
                m,
                k,
                planned,
            } => {
                // The pipeline announces each iteration of a stage; one bar and line per stage.
                if let Some(c) = self
                    .current
                    .as_mut()
                    .filter(|c| (c.stage, c.m, c.k) == (*stage, *m, *k))
                {
                    if let (Some(bar), Some(n)) = (&c.bar, planned) {
                        bar.inc_length(*n);
                    }
                    return;
                }
                self.finish_stage();
                let bar = self.bars.as_ref().map(|bars| {
                    let bar = match planned {
                        Some(n) => ProgressBar::new(*n),
                        None => ProgressBar::new_spinner(),
                    };
                    let template = if planned.is_some() {
                        "{prefix:>28} [{bar:28}] {pos}/{len} {rate:>9} ETA {eta:>4} {msg}"
                    } else {
                        "{prefix:>28} {spinner} {pos} {rate:>9} {msg}"
                    };
                    let style = ProgressStyle::with_template(template)
                        .expect("valid template")
                        .with_key("rate", |s: &ProgressState, w: &mut dyn std::fmt::Write| {
                            // Before the first batch lands there is no rate to show yet.
                            let _ = if s.pos() == 0 {
                                write!(w, "–/s")
                            } else {
                                write!(w, "{:.0}/s", s.per_sec())
                            };
                        })
                        .progress_chars("=> ");
                    bar.set_style(style);
                    bar.set_prefix(what(*stage, *m, *k));
                    // Redraw while a slow first batch runs, so the bar never looks stuck.
                    bar.enable_steady_tick(std::time::Duration::from_millis(250));
                    bars.add(bar)
                });
                self.current = Some(Current {
                    stage: *stage,
                    m: *m,
                    k: *k,
                    evaluations: 0,
                    successes: 0,
                    replayed: 0,
                    started: Instant::now(),
                    bar,
                });
            }
            Event::Batch {
                batch_evaluations,
                batch_successes,
                replayed,
                successes,
                ..
            } => {
                if let Some(c) = self.current.as_mut() {
                    c.evaluations += *batch_evaluations as u64;
                    c.successes += *batch_successes as u64;
                    if *replayed {
                        c.replayed += *batch_evaluations as u64;
                    }
                    if let Some(bar) = &c.bar {
                        bar.inc(*batch_evaluations as u64);
                        bar.set_message(format!("{} successes (run: {successes})", c.successes));
                    }
                }
            }
            // The pipeline explains discarded candidates in a message of its own.
            Event::CandidateFinished {
                m,
                k,
                r,
                success_rate,
                discarded: None,
            } => {
                self.log.line(&format!(
                    "candidate m={m}, k={k}: r = {r:.4}, success rate {success_rate:.4}"
                ));
            }
            Event::Message(m) => self.log.line(m),
            _ => {}
        }
    }

    /// Ends the last stage's bar and prints its status line.
    pub fn finish(&mut self) {
        self.finish_stage();
    }
}
