//! External evaluators: `workers` copies of a user's command, spoken to in JSON Lines over
//! stdin/stdout.
//!
//! Request (one line): `{"batch": <integer>, "thetas": [[...], ...]}`.
//! Response (one line): `{"batch": <same integer>, "outcomes": [{"success": <bool>, "score":
//! <number or null>, "label": <string or null>}, ...]}`, one outcome per θ, in order.
//!
//! A batch is split by position into `workers` fixed chunks, sent concurrently, so which θ goes
//! to which process never depends on timing. A worker that exits, hangs past the timeout, writes
//! malformed JSON or the wrong number of outcomes is killed and restarted, and its chunk retried
//! up to `retries` times; then its θ are failures labelled `evaluator_error` and the run goes on.
//! A NaN or infinite score (Python's `json.dumps` writes `NaN`, `Infinity`) is a failure labelled
//! `invalid_score`. Whatever a worker writes to stderr goes to the log.

use crate::log::Log;
use manifam::evaluator::labels;
use manifam::{Evaluator, EvaluatorError, Outcome};
use serde::Deserialize;
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Settings of an external evaluator.
#[derive(Debug, Clone, PartialEq)]
pub struct ExternalConfig {
    /// Program and arguments.
    pub command: Vec<String>,
    /// Processes started.
    pub workers: usize,
    /// Time allowed for one chunk.
    pub timeout: Duration,
    /// Retries of a failed chunk.
    pub retries: u32,
}

struct Worker {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<std::io::Result<String>>,
}

impl Worker {
    fn spawn(config: &ExternalConfig, id: usize, log: &Log) -> Result<Worker, EvaluatorError> {
        let mut child = Command::new(&config.command[0])
            .args(&config.command[1..])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                EvaluatorError(format!(
                    "cannot start evaluator command {:?}: {e}",
                    config.command
                ))
            })?;
        let stdin = child.stdin.take().expect("piped stdin");
        let stdout = child.stdout.take().expect("piped stdout");
        let stderr = child.stderr.take().expect("piped stderr");
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let end = line.is_err();
                if tx.send(line).is_err() || end {
                    break;
                }
            }
        });
        let log = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                log.line(&format!("evaluator worker {id} stderr: {line}"));
            }
        });
        Ok(Worker {
            child,
            stdin: Some(stdin),
            lines,
        })
    }

    fn kill(&mut self) {
        // Already gone is fine: we only need it not to linger.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Sends one request and waits for its answer.
    fn request(
        &mut self,
        batch: u64,
        thetas: &[Vec<f64>],
        timeout: Duration,
    ) -> Result<Vec<Outcome>, String> {
        let mut line = serde_json::json!({"batch": batch, "thetas": thetas}).to_string();
        line.push('\n');
        let stdin = self
            .stdin
            .as_mut()
            .expect("open until the worker is dropped");
        if let Err(e) = stdin.write_all(line.as_bytes()).and_then(|_| stdin.flush()) {
            return Err(format!(
                "could not send the batch ({e}); {}",
                self.exit_status()
            ));
        }
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(Ok(reply)) if reply.trim().is_empty() => continue,
                Ok(Ok(reply)) => return parse_response(&reply, batch, thetas.len()),
                Ok(Err(e)) => return Err(format!("unreadable output: {e}")),
                Err(RecvTimeoutError::Timeout) => {
                    return Err(format!("no answer within {} s", timeout.as_secs_f64()))
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(format!("closed its output; {}", self.exit_status()))
                }
            }
        }
    }

    fn exit_status(&mut self) -> String {
        // The reader saw end of file; give the process a moment to be reaped.
        for _ in 0..50 {
            if let Ok(Some(status)) = self.child.try_wait() {
                return format!("it exited with {status}");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        "it is still running".to_string()
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        // Closing stdin asks the worker to finish (the protocol's end); kill it if it lingers.
        drop(self.stdin.take());
        for _ in 0..100 {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        self.kill();
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Score {
    Number(f64),
    Word(String),
}

#[derive(Deserialize)]
struct WireOutcome {
    success: bool,
    #[serde(default)]
    score: Option<Score>,
    #[serde(default)]
    label: Option<String>,
}

#[derive(Deserialize)]
struct WireResponse {
    batch: u64,
    outcomes: Vec<WireOutcome>,
}

/// Rewrites the bare tokens `NaN`, `Infinity` and `-Infinity` (outside strings) as strings, so a
/// response from Python's `json.dumps` parses and its non-finite scores can be flagged.
fn quote_non_finite(line: &str) -> String {
    let mut out = String::with_capacity(line.len() + 8);
    let mut in_string = false;
    let mut escaped = false;
    let mut rest = line;
    while let Some(c) = rest.chars().next() {
        if in_string {
            out.push(c);
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
            rest = &rest[c.len_utf8()..];
            continue;
        }
        if c == '"' {
            in_string = true;
        }
        let token = ["-Infinity", "Infinity", "NaN"]
            .into_iter()
            .find(|t| rest.starts_with(t));
        if let Some(t) = token {
            out.push('"');
            out.push_str(t);
            out.push('"');
            rest = &rest[t.len()..];
        } else {
            out.push(c);
            rest = &rest[c.len_utf8()..];
        }
    }
    out
}

fn parse_response(reply: &str, batch: u64, n: usize) -> Result<Vec<Outcome>, String> {
    let shown: String = reply.chars().take(200).collect();
    let r: WireResponse = serde_json::from_str(&quote_non_finite(reply))
        .map_err(|e| format!("malformed response ({e}): {shown:?}"))?;
    if r.batch != batch {
        return Err(format!("answered batch {} to batch {batch}", r.batch));
    }
    if r.outcomes.len() != n {
        return Err(format!("sent {} outcomes for {n} θ", r.outcomes.len()));
    }
    r.outcomes
        .into_iter()
        .map(|o| {
            let score = match o.score {
                None => None,
                Some(Score::Number(x)) => Some(x),
                Some(Score::Word(w)) if w == "NaN" => Some(f64::NAN),
                Some(Score::Word(w)) if w == "Infinity" => Some(f64::INFINITY),
                Some(Score::Word(w)) if w == "-Infinity" => Some(f64::NEG_INFINITY),
                Some(Score::Word(w)) => return Err(format!("score {w:?} is not a number or null")),
            };
            Ok(Outcome {
                success: o.success,
                score,
                label: o.label,
            }
            .sanitized())
        })
        .collect()
}

/// An [`Evaluator`] backed by worker processes speaking the JSON Lines protocol.
pub struct ExternalEvaluator {
    config: ExternalConfig,
    workers: Vec<Mutex<Option<Worker>>>,
    next_batch: AtomicU64,
    log: Log,
}

impl ExternalEvaluator {
    /// Starts the workers. Fails if the command cannot be started.
    pub fn start(config: ExternalConfig, log: Log) -> Result<ExternalEvaluator, EvaluatorError> {
        assert!(
            config.workers >= 1 && !config.command.is_empty(),
            "validated by the config"
        );
        let mut workers = Vec::with_capacity(config.workers);
        for id in 0..config.workers {
            workers.push(Mutex::new(Some(Worker::spawn(&config, id, &log)?)));
        }
        Ok(ExternalEvaluator {
            config,
            workers,
            next_batch: AtomicU64::new(0),
            log,
        })
    }

    /// Evaluates one chunk on worker `id`, restarting it and retrying on failure.
    fn run_chunk(&self, id: usize, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        let mut slot = self.workers[id].lock().unwrap_or_else(|p| p.into_inner());
        let attempts = self.config.retries + 1;
        for attempt in 1..=attempts {
            if slot.is_none() {
                *slot = Some(Worker::spawn(&self.config, id, &self.log)?);
            }
            let batch = self.next_batch.fetch_add(1, Ordering::Relaxed);
            let worker = slot.as_mut().expect("spawned above");
            match worker.request(batch, thetas, self.config.timeout) {
                Ok(outcomes) => return Ok(outcomes),
                Err(what) => {
                    worker.kill();
                    *slot = None;
                    let next = if attempt < attempts {
                        format!(
                            "restarting it and retrying ({attempt} of {} retries)",
                            self.config.retries
                        )
                    } else {
                        format!(
                            "giving up: its {} θ are recorded as {}",
                            thetas.len(),
                            labels::EVALUATOR_ERROR
                        )
                    };
                    self.log.line(&format!(
                        "evaluator worker {id}, batch {batch}: {what}; killed it, {next}"
                    ));
                }
            }
        }
        Ok(vec![
            Outcome::failure(labels::EVALUATOR_ERROR);
            thetas.len()
        ])
    }
}

impl Evaluator for ExternalEvaluator {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        match self.evaluate_batch(&[theta.to_vec()]) {
            Ok(mut v) => v.pop().expect("one outcome"),
            Err(e) => {
                self.log.line(&format!("evaluator: {e}"));
                Outcome::failure(labels::EVALUATOR_ERROR)
            }
        }
    }

    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        if thetas.is_empty() {
            return Ok(Vec::new());
        }
        let chunk = thetas.len().div_ceil(self.workers.len());
        let chunks: Vec<&[Vec<f64>]> = thetas.chunks(chunk).collect();
        let results: Vec<Result<Vec<Outcome>, EvaluatorError>> = std::thread::scope(|s| {
            let handles: Vec<_> = chunks
                .iter()
                .enumerate()
                .map(|(id, c)| s.spawn(move || self.run_chunk(id, c)))
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("chunk thread panicked"))
                .collect()
        });
        let mut out = Vec::with_capacity(thetas.len());
        for r in results {
            out.extend(r?);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_tokens_are_quoted_outside_strings_only() {
        assert_eq!(
            quote_non_finite(r#"{"score": NaN, "label": "NaN Infinity", "x": -Infinity}"#),
            r#"{"score": "NaN", "label": "NaN Infinity", "x": "-Infinity"}"#
        );
        assert_eq!(
            quote_non_finite(r#"{"label": "a\"NaN"}"#),
            r#"{"label": "a\"NaN"}"#
        );
    }

    #[test]
    fn responses_are_checked() {
        let ok = r#"{"batch": 3, "outcomes": [{"success": true, "score": 1.5, "label": null}, {"success": true, "score": NaN}]}"#;
        let o = parse_response(ok, 3, 2).unwrap();
        assert_eq!(
            o[0],
            Outcome {
                success: true,
                score: Some(1.5),
                label: None
            }
        );
        assert!(!o[1].success);
        assert_eq!(o[1].label.as_deref(), Some(labels::INVALID_SCORE));
        assert!(parse_response(ok, 4, 2).unwrap_err().contains("batch 3"));
        assert!(parse_response(ok, 3, 3)
            .unwrap_err()
            .contains("2 outcomes for 3"));
        assert!(parse_response("hello", 3, 2)
            .unwrap_err()
            .contains("malformed"));
        assert!(parse_response(r#"{"batch": 3, "outcomes": [{"score": 1}]}"#, 3, 1).is_err());
        assert!(parse_response(
            r#"{"batch": 3, "outcomes": [{"success": true, "score": "high"}]}"#,
            3,
            1
        )
        .is_err());
    }
}
