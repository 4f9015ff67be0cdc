//! External evaluators: `workers` copies of a user's command, spoken to in JSON Lines over
//! stdin/stdout.
//!
//! Request (one line): `{"batch": <integer>, "key": <string>, "thetas": [[...], ...], "seeds":
//! [<integer>, ...]}`; `key` and `seeds` ([`crate::protocol`]) are sent with the batches of a run
//! (not with health probes or `manifam eval`), and a worker may ignore them.
//! Response (one line): `{"batch": <same integer>, "outcomes": [{"success": <bool>, "score":
//! <number or null>, "label": <string or null>}, ...]}`, one outcome per θ, in order.
//!
//! The workers are one pool shared by every batch in flight (a run builds several candidates at
//! once, `concurrent_candidates`, each calling `evaluate_request` from its own thread): each
//! batch is cut by position into chunks, each chunk waits on a thread of its own for the next
//! free worker (first come, first served) and reads its answer from the worker it holds, so
//! outcomes go back to the batch that sent them. The cut depends only on the batch's size,
//! `workers` and `chunk` (by default `min(n, workers)` chunks, with `chunk = c` `ceil(n / c)`
//! chunks, sizes differing by at most one θ), never on timing; which worker serves which chunk
//! does, and is never seen in the results, which a worker must compute from θ (and its seed)
//! alone. A worker serves one request at a time. A worker that exits, hangs past the timeout, writes
//! malformed JSON, a reply line longer than `max_reply_bytes` or the wrong number of outcomes is
//! killed (its whole process group) and restarted, and its chunk retried up to `retries` times,
//! each time on whichever worker is free.
//!
//! A chunk that still fails is one of two things, and they are told apart:
//! - **the evaluator is down** (every worker fails whatever θ it gets: a simulator that cannot
//!   start, a licence server away, a wrong path): `evaluate_batch` returns an error naming the
//!   command and its last stderr lines, nothing of the batch is recorded, and the run stops so
//!   that `manifam resume` evaluates the batch again once the evaluator works;
//! - **poison θ** (θ that make a working evaluator crash or hang): the failed chunk is sent
//!   again one θ at a time; the θ that fail alone (after `retries` retries each) are failures
//!   labelled `evaluator_error`, their reason is kept ([`ExternalEvaluator::fault_reason`]) and
//!   the run goes on; with [`OnError::Abort`] the first such θ stops the run instead, resumably,
//!   as an outage does. The evaluator counts as working when a θ it answered before (or, at the
//!   start, the batch's first or last θ alone) is answered again, which is checked after every θ
//!   that fails alone.
//!
//! A NaN or infinite score (Python's `json.dumps` writes `NaN`, `Infinity`) is a failure labelled
//! `invalid_score`. Whatever a worker writes to stderr goes to the log.
//!
//! Workers start in their own process group; a timeout, a retry, the end of the evaluator and
//! SIGINT/SIGTERM/SIGHUP (with [`kill_workers_on_signals`]) kill the whole group, so a worker's
//! own children (`sh -c "python3 sim.py"`) are never left behind.

use crate::log::Log;
use manifam::evaluator::labels;
use manifam::{Evaluator, EvaluatorError, Outcome};
use serde::Deserialize;
use std::collections::{BTreeSet, HashMap, VecDeque};
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Default cap on one reply line of a worker, in bytes (16 MiB).
pub const DEFAULT_MAX_REPLY_BYTES: usize = 16 << 20;

/// How many of the workers' last stderr lines an outage message quotes.
const RECENT_STDERR_LINES: usize = 8;

/// What a run does with a θ that fails alone after every retry.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnError {
    /// Record it as a failure labelled `evaluator_error` and go on (the default).
    #[default]
    Record,
    /// Stop the run, recording nothing of the batch: once the simulator is fixed, resuming
    /// evaluates the batch again.
    Abort,
}

impl OnError {
    /// Whether this is the default, [`OnError::Record`] (left out of stored configurations,
    /// so that they keep their bytes).
    pub fn is_record(&self) -> bool {
        *self == OnError::Record
    }
}

/// What one request carries besides θ: the batch's key and each θ's seed.
#[derive(Clone, Copy)]
struct Tags<'a> {
    key: &'a str,
    seeds: &'a [u64],
}

impl<'a> Tags<'a> {
    fn slice(self, range: std::ops::Range<usize>) -> Tags<'a> {
        Tags {
            key: self.key,
            seeds: &self.seeds[range],
        }
    }
}

/// Settings of an external evaluator.
#[derive(Debug, Clone, PartialEq)]
pub struct ExternalConfig {
    /// Program and arguments.
    pub command: Vec<String>,
    /// Working directory of the workers (`None`: the current directory).
    pub dir: Option<PathBuf>,
    /// Processes started.
    pub workers: usize,
    /// Most θ per request (`None`: each batch is cut into one chunk per worker).
    pub chunk: Option<usize>,
    /// What a θ that fails alone after every retry does to the run.
    pub on_error: OnError,
    /// Time allowed for one chunk.
    pub timeout: Duration,
    /// Retries of a failed chunk.
    pub retries: u32,
    /// Longest reply line accepted, in bytes; a longer one is a malformed reply.
    pub max_reply_bytes: usize,
    /// Whether workers' stderr lines are echoed to the terminal as well as logged.
    pub echo_stderr: bool,
}

/// Process groups of the live workers of this process, killed on SIGINT/SIGTERM/SIGHUP.
static GROUPS: Mutex<BTreeSet<i32>> = Mutex::new(BTreeSet::new());

fn groups() -> std::sync::MutexGuard<'static, BTreeSet<i32>> {
    GROUPS.lock().unwrap_or_else(|p| p.into_inner())
}

/// Sends SIGKILL to process group `pgid` (a worker and everything it started).
fn kill_group(pgid: i32) {
    // SAFETY: killpg only sends a signal; a group that no longer exists gives ESRCH, ignored.
    unsafe {
        libc::killpg(pgid, libc::SIGKILL);
    }
}

/// Makes SIGINT, SIGTERM and SIGHUP kill every worker's process group before the process dies of
/// the signal as it would have. Workers live in their own process groups, so a Ctrl-C at the
/// terminal does not reach them; without this they would outlive manifam.
///
/// Call it once, before any other thread starts: it blocks the signals in the calling thread (new
/// threads inherit the mask; child processes get a clean one) and waits for them on a thread of
/// its own.
pub fn kill_workers_on_signals() {
    // SAFETY: plain libc signal-set calls on a local, zero-initialised set.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
            libc::sigaddset(&mut set, sig);
        }
        if libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut()) != 0 {
            return;
        }
        std::thread::spawn(move || {
            let mut sig: libc::c_int = 0;
            if libc::sigwait(&set, &mut sig) != 0 {
                return;
            }
            // The registry stays locked until the process is gone: a request that sees its
            // worker die now would otherwise start a new one (a retry) between these kills and
            // the exit, and that worker, in a group of its own, would outlive manifam.
            let registry = groups();
            for pgid in registry.iter() {
                kill_group(*pgid);
            }
            std::mem::forget(registry);
            // Die of the signal, as without the handler (shells report 130 / 143).
            libc::signal(sig, libc::SIG_DFL);
            let mut one: libc::sigset_t = std::mem::zeroed();
            libc::sigemptyset(&mut one);
            libc::sigaddset(&mut one, sig);
            libc::raise(sig);
            libc::pthread_sigmask(libc::SIG_UNBLOCK, &one, std::ptr::null_mut());
            std::process::exit(128 + sig);
        });
    }
}

/// Why one request to a worker failed.
#[derive(Debug, Clone)]
struct Fault {
    /// A short, stable reason (no batch numbers, no process ids): counted in `summary.json`.
    reason: String,
    /// The whole story, for the log.
    detail: String,
}

impl Fault {
    fn new(reason: impl Into<String>, detail: impl Into<String>) -> Fault {
        Fault {
            reason: reason.into(),
            detail: detail.into(),
        }
    }
}

/// Reads one line of at most `cap` bytes (without its newline). `Ok(None)` at end of file.
fn read_line_capped(r: &mut impl BufRead, cap: usize) -> Result<Option<String>, Fault> {
    let mut buf = Vec::new();
    loop {
        let avail = r
            .fill_buf()
            .map_err(|e| Fault::new("unreadable output", format!("unreadable output: {e}")))?;
        if avail.is_empty() {
            if buf.is_empty() {
                return Ok(None);
            }
            break;
        }
        let (take, end) = match avail.iter().position(|&b| b == b'\n') {
            Some(i) => (i, true),
            None => (avail.len(), false),
        };
        if buf.len() + take > cap {
            return Err(Fault::new(
                "reply line too long",
                format!("wrote a reply line longer than max_reply_bytes = {cap} bytes"),
            ));
        }
        buf.extend_from_slice(&avail[..take]);
        r.consume(if end { take + 1 } else { take });
        if end {
            break;
        }
    }
    if buf.last() == Some(&b'\r') {
        buf.pop();
    }
    String::from_utf8(buf)
        .map(Some)
        .map_err(|_| Fault::new("malformed reply", "wrote a reply that is not UTF-8"))
}

/// The workers' last stderr lines, shared by every worker of an evaluator.
type Recent = Arc<Mutex<VecDeque<String>>>;

struct Worker {
    child: Child,
    pgid: i32,
    /// Set once the group was killed: its id may be reused afterwards, so it is never signalled again.
    killed: bool,
    stdin: Option<ChildStdin>,
    lines: Receiver<Result<String, Fault>>,
}

impl Worker {
    fn spawn(
        config: &ExternalConfig,
        id: usize,
        log: &Log,
        recent: &Recent,
    ) -> Result<Worker, Fault> {
        use std::os::unix::process::CommandExt as _;
        let mut command = Command::new(&config.command[0]);
        command
            .args(&config.command[1..])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .process_group(0);
        if let Some(dir) = &config.dir {
            command.current_dir(dir);
        }
        // Register the group before anyone can deliver SIGTERM between spawn and insert.
        let mut registry = groups();
        let mut child = command.spawn().map_err(|e| {
            Fault::new(
                "cannot start the command",
                format!("cannot start evaluator command {:?}: {e}", config.command),
            )
        })?;
        let pgid = child.id() as i32;
        registry.insert(pgid);
        drop(registry);
        let stdin = child.stdin.take().expect("piped stdin");
        let stdout = child.stdout.take().expect("piped stdout");
        let stderr = child.stderr.take().expect("piped stderr");
        let (tx, lines) = std::sync::mpsc::channel();
        let cap = config.max_reply_bytes;
        std::thread::spawn(move || {
            let mut reader = BufReader::new(stdout);
            loop {
                match read_line_capped(&mut reader, cap) {
                    Ok(None) => break,
                    Ok(Some(line)) => {
                        if tx.send(Ok(line)).is_err() {
                            break;
                        }
                    }
                    Err(fault) => {
                        let _ = tx.send(Err(fault));
                        break;
                    }
                }
            }
        });
        let log = log.clone();
        let recent = recent.clone();
        let echo = config.echo_stderr;
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let line = format!("evaluator worker {id} stderr: {line}");
                {
                    let mut r = recent.lock().unwrap_or_else(|p| p.into_inner());
                    if r.len() == RECENT_STDERR_LINES {
                        r.pop_front();
                    }
                    r.push_back(line.clone());
                }
                if echo {
                    log.line(&line);
                } else {
                    log.file_line(&line);
                }
            }
        });
        Ok(Worker {
            child,
            pgid,
            killed: false,
            stdin: Some(stdin),
            lines,
        })
    }

    /// Kills the worker's process group and reaps the worker.
    fn kill(&mut self) {
        if self.killed {
            return;
        }
        self.killed = true;
        // Out of the registry first, so a signal arriving now does not hit a reused id later.
        let mut registry = groups();
        kill_group(self.pgid);
        registry.remove(&self.pgid);
        drop(registry);
        let _ = self.child.wait();
    }

    /// Sends one request and waits for its answer.
    fn request(
        &mut self,
        batch: u64,
        thetas: &[Vec<f64>],
        tags: Option<Tags<'_>>,
        timeout: Duration,
    ) -> Result<Vec<Outcome>, Fault> {
        let mut line = match tags {
            None => serde_json::json!({"batch": batch, "thetas": thetas}),
            Some(t) => serde_json::json!({
                "batch": batch, "key": t.key, "thetas": thetas, "seeds": t.seeds
            }),
        }
        .to_string();
        line.push('\n');
        let stdin = self
            .stdin
            .as_mut()
            .expect("open until the worker is dropped");
        if let Err(e) = stdin.write_all(line.as_bytes()).and_then(|_| stdin.flush()) {
            let status = self.exit_status();
            return Err(Fault::new(
                format!("exited ({status})"),
                format!("could not send the batch ({e}); it {status}"),
            ));
        }
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(Ok(reply)) if reply.trim().is_empty() => continue,
                Ok(Ok(reply)) => return parse_response(&reply, batch, thetas.len()),
                Ok(Err(fault)) => return Err(fault),
                Err(RecvTimeoutError::Timeout) => {
                    let s = timeout.as_secs_f64();
                    return Err(Fault::new(
                        format!("no answer within {s} s"),
                        format!("no answer within {s} s"),
                    ));
                }
                Err(RecvTimeoutError::Disconnected) => {
                    let status = self.exit_status();
                    return Err(Fault::new(
                        format!("exited ({status})"),
                        format!("closed its output; it {status}"),
                    ));
                }
            }
        }
    }

    fn exit_status(&mut self) -> String {
        // The reader saw end of file; give the process a moment to be reaped.
        for _ in 0..50 {
            if let Ok(Some(status)) = self.child.try_wait() {
                return format!("exited with {status}");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        "closed its output but is still running".to_string()
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        // Closing stdin asks the worker to finish (the protocol's end); kill it if it lingers.
        // The group is killed either way, so nothing the worker started outlives it.
        drop(self.stdin.take());
        for _ in 0..100 {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                break;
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

fn parse_response(reply: &str, batch: u64, n: usize) -> Result<Vec<Outcome>, Fault> {
    let shown: String = reply.chars().take(200).collect();
    let r: WireResponse = serde_json::from_str(&quote_non_finite(reply)).map_err(|e| {
        Fault::new(
            "malformed reply",
            format!("malformed response ({e}): {shown:?}"),
        )
    })?;
    if r.batch != batch {
        return Err(Fault::new(
            "answered another batch",
            format!("answered batch {} to batch {batch}", r.batch),
        ));
    }
    if r.outcomes.len() != n {
        return Err(Fault::new(
            "wrong number of outcomes",
            format!("sent {} outcomes for {n} θ", r.outcomes.len()),
        ));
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
                Some(Score::Word(w)) => {
                    return Err(Fault::new(
                        "malformed reply",
                        format!("score {w:?} is not a number or null"),
                    ))
                }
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

/// Bit patterns of θ: the key under which a poison θ's reason is kept.
fn theta_key(theta: &[f64]) -> Vec<u64> {
    theta.iter().map(|x| x.to_bits()).collect()
}

/// An [`Evaluator`] backed by worker processes speaking the JSON Lines protocol.
pub struct ExternalEvaluator {
    config: ExternalConfig,
    pool: Pool,
    next_batch: AtomicU64,
    log: Log,
    recent: Recent,
    /// A θ the evaluator answered: asking it again tells a working evaluator from one that is down.
    known_good: Mutex<Option<Vec<f64>>>,
    /// Why each poison θ of this process failed.
    faults: Mutex<HashMap<Vec<u64>, String>>,
}

/// The worker processes, shared by every batch in flight: requests take the free workers in
/// the order they asked (first come, first served, so no batch's chunks wait behind later
/// batches), each the longest idle one, and give them back when answered.
struct Pool {
    /// Worker `id`'s process, `None` until (re)started.
    slots: Vec<Mutex<Option<Worker>>>,
    queue: Mutex<Queue>,
    /// Signalled when a worker is given back.
    freed: Condvar,
}

/// Who gets the next free worker.
struct Queue {
    /// Ids of the workers no request holds, longest idle first.
    free: VecDeque<usize>,
    /// The ticket the next request to ask gets.
    next_ticket: u64,
    /// The ticket served next: requests are served in ticket order.
    serving: u64,
}

/// A worker held by one request; given back to the pool when dropped.
struct Lease<'p> {
    pool: &'p Pool,
    id: usize,
}

impl Pool {
    fn new(slots: Vec<Mutex<Option<Worker>>>) -> Pool {
        let free = (0..slots.len()).collect();
        Pool {
            slots,
            queue: Mutex::new(Queue {
                free,
                next_ticket: 0,
                serving: 0,
            }),
            freed: Condvar::new(),
        }
    }

    fn len(&self) -> usize {
        self.slots.len()
    }

    fn queue(&self) -> std::sync::MutexGuard<'_, Queue> {
        self.queue.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Waits for this request's turn and a free worker, and holds it.
    fn lease(&self) -> Lease<'_> {
        let mut q = self.queue();
        let ticket = q.next_ticket;
        q.next_ticket += 1;
        loop {
            if q.serving == ticket {
                if let Some(id) = q.free.pop_front() {
                    q.serving += 1;
                    drop(q);
                    // The next in line may find a free worker too.
                    self.freed.notify_all();
                    return Lease { pool: self, id };
                }
            }
            q = self.freed.wait(q).unwrap_or_else(|p| p.into_inner());
        }
    }
}

impl Drop for Lease<'_> {
    fn drop(&mut self) {
        self.pool.queue().free.push_back(self.id);
        // Every waiter checks whether it is the one in line.
        self.pool.freed.notify_all();
    }
}

/// Where batch `n` (of `n` θ) is cut: `(start, end)` of each chunk, in order, cut by position
/// only (never by timing). By default `min(n, workers)` chunks; with a chunk cap `c`,
/// `ceil(n / c)` chunks. Chunk sizes differ by at most one θ.
fn chunk_ranges(n: usize, workers: usize, cap: Option<usize>) -> Vec<(usize, usize)> {
    if n == 0 {
        return Vec::new();
    }
    let k = match cap {
        Some(c) => n.div_ceil(c.max(1)),
        None => n.min(workers.max(1)),
    };
    let (base, extra) = (n / k, n % k);
    let mut out = Vec::with_capacity(k);
    let mut start = 0;
    for i in 0..k {
        let len = base + usize::from(i < extra);
        out.push((start, start + len));
        start += len;
    }
    out
}

/// A chunk's outcomes, or for each θ the fault it failed with.
type ChunkResult = Vec<Result<Outcome, Fault>>;

impl ExternalEvaluator {
    /// Starts the workers. Fails if the command cannot be started.
    pub fn start(config: ExternalConfig, log: Log) -> Result<ExternalEvaluator, EvaluatorError> {
        assert!(
            config.workers >= 1 && !config.command.is_empty(),
            "validated by the config"
        );
        let recent = Recent::default();
        let mut workers = Vec::with_capacity(config.workers);
        for id in 0..config.workers {
            let w =
                Worker::spawn(&config, id, &log, &recent).map_err(|f| EvaluatorError(f.detail))?;
            workers.push(Mutex::new(Some(w)));
        }
        Ok(ExternalEvaluator {
            config,
            pool: Pool::new(workers),
            next_batch: AtomicU64::new(0),
            log,
            recent,
            known_good: Mutex::new(None),
            faults: Mutex::new(HashMap::new()),
        })
    }

    /// Why θ ended as `evaluator_error` in this process, if it did (a short, stable reason such
    /// as `"exited (exited with exit status: 3)"` or `"no answer within 60 s"`).
    pub fn fault_reason(&self, theta: &[f64]) -> Option<String> {
        self.faults
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(&theta_key(theta))
            .cloned()
    }

    /// Tells the evaluator a θ it answered before (e.g. in the run store), to check its health
    /// against when a batch fails.
    pub fn set_known_good(&self, theta: Vec<f64>) {
        *self.known_good.lock().unwrap_or_else(|p| p.into_inner()) = Some(theta);
    }

    fn known_good(&self) -> Option<Vec<f64>> {
        self.known_good
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// One request of `thetas` to whichever worker is free first (started if needed); a failed
    /// worker is killed.
    fn attempt(&self, thetas: &[Vec<f64>], tags: Option<Tags<'_>>) -> Result<Vec<Outcome>, Fault> {
        let lease = self.pool.lease();
        let id = lease.id;
        let mut slot = self.pool.slots[id]
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        if slot.is_none() {
            *slot = Some(Worker::spawn(&self.config, id, &self.log, &self.recent)?);
        }
        let batch = self.next_batch.fetch_add(1, Ordering::Relaxed);
        let worker = slot.as_mut().expect("spawned above");
        let result = worker.request(batch, thetas, tags, self.config.timeout);
        if let Err(fault) = &result {
            worker.kill();
            *slot = None;
            self.log.line(&format!(
                "evaluator worker {id}, batch {batch} ({} θ): {}; killed it",
                thetas.len(),
                fault.detail
            ));
        }
        result
    }

    /// `attempts` tries of one chunk, each on whichever worker is free; the last fault if all fail.
    fn with_retries(
        &self,
        thetas: &[Vec<f64>],
        tags: Option<Tags<'_>>,
        attempts: u32,
    ) -> Result<Vec<Outcome>, Fault> {
        let mut last = None;
        for attempt in 1..=attempts {
            match self.attempt(thetas, tags) {
                Ok(o) => return Ok(o),
                Err(f) => {
                    if attempt < attempts {
                        self.log.line(&format!(
                            "evaluator: restarting it and retrying the {} θ on the next free worker ({attempt} of {} retries)",
                            thetas.len(),
                            attempts - 1
                        ));
                    }
                    last = Some(f);
                }
            }
        }
        Err(last.expect("at least one attempt"))
    }

    /// Sends a failed chunk again one θ at a time (each with every retry), so that only the θ
    /// that fail alone are errors; θ answered on the way keep their outcomes. After each θ that
    /// fails, the evaluator's health is checked on a θ it answered: `Err` when that fails too
    /// (the evaluator went down, the θ are not to blame).
    fn isolate(&self, thetas: &[Vec<f64>], tags: Option<Tags<'_>>) -> Result<ChunkResult, Fault> {
        let attempts = self.config.retries + 1;
        let mut out = ChunkResult::with_capacity(thetas.len());
        for (i, theta) in thetas.iter().enumerate() {
            let tags = tags.map(|t| t.slice(i..i + 1));
            match self.with_retries(std::slice::from_ref(theta), tags, attempts) {
                Ok(o) => {
                    self.set_known_good(theta.clone());
                    out.extend(o.into_iter().map(Ok));
                }
                Err(f) if self.answers_known_good() => out.push(Err(f)),
                Err(f) => return Err(f),
            }
        }
        Ok(out)
    }

    /// Whether a worker answers a θ answered before (one attempt); false if there is none.
    fn answers_known_good(&self) -> bool {
        match self.known_good() {
            Some(t) => self.attempt(std::slice::from_ref(&t), None).is_ok(),
            None => false,
        }
    }

    /// Whether the evaluator answers θ it can answer: a θ answered before, or else (at the start)
    /// the first or the last θ of `thetas` alone. One attempt each.
    fn alive(&self, thetas: &[Vec<f64>]) -> bool {
        let probes: Vec<Vec<f64>> = match self.known_good() {
            Some(t) => vec![t],
            None if thetas.len() > 1 => vec![thetas[0].clone(), thetas[thetas.len() - 1].clone()],
            None => Vec::new(),
        };
        for p in probes {
            if self.attempt(std::slice::from_ref(&p), None).is_ok() {
                self.set_known_good(p);
                return true;
            }
        }
        false
    }

    /// The error that stops the run: the evaluator does not work, whatever θ it is given.
    fn outage(&self, fault: &Fault, what: &str) -> EvaluatorError {
        let recent = self.recent.lock().unwrap_or_else(|p| p.into_inner());
        let stderr = if recent.is_empty() {
            "its workers wrote nothing to stderr".to_string()
        } else {
            format!(
                "the last lines its workers wrote to stderr:\n    {}",
                recent.iter().cloned().collect::<Vec<_>>().join("\n    ")
            )
        };
        let dir = match &self.config.dir {
            Some(d) => format!(" (started in {})", d.display()),
            None => String::new(),
        };
        EvaluatorError(format!(
            "the evaluator is down: {what}. Command {:?}{dir}; last fault: {}; {stderr}",
            self.config.command, fault.detail
        ))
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

    /// A batch without key or seeds (`manifam eval`); a run's batches come with both through
    /// [`Evaluator::evaluate_request`].
    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        self.evaluate_tagged(thetas, None)
    }

    fn evaluate_request(
        &self,
        request: &manifam::batch::BatchRequest<'_>,
    ) -> Result<Vec<Outcome>, EvaluatorError> {
        let tags = Tags {
            key: request.key,
            seeds: request.seeds,
        };
        self.evaluate_tagged(request.thetas, Some(tags))
    }
}

impl ExternalEvaluator {
    /// One batch over the workers; `tags` carry the batch's key and seeds when it is a run's.
    fn evaluate_tagged(
        &self,
        thetas: &[Vec<f64>],
        tags: Option<Tags<'_>>,
    ) -> Result<Vec<Outcome>, EvaluatorError> {
        if thetas.is_empty() {
            return Ok(Vec::new());
        }
        let ranges = chunk_ranges(thetas.len(), self.pool.len(), self.config.chunk);
        let chunks: Vec<&[Vec<f64>]> = ranges.iter().map(|&(a, b)| &thetas[a..b]).collect();
        let chunk_tags = |i: usize| tags.map(|t| t.slice(ranges[i].0..ranges[i].1));
        let attempts = self.config.retries + 1;
        // One thread per chunk; each waits for a free worker of the shared pool, so the chunks
        // of every batch in flight are served in turn by whichever worker is free.
        let first: Vec<Result<Vec<Outcome>, Fault>> = std::thread::scope(|s| {
            let handles: Vec<_> = chunks
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    let t = chunk_tags(i);
                    s.spawn(move || self.with_retries(c, t, attempts))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("chunk thread panicked"))
                .collect()
        });
        if let Some(i) = first.iter().position(Result::is_ok) {
            self.set_known_good(chunks[i][0].clone());
        } else {
            let fault = first[0].as_ref().expect_err("every chunk failed").clone();
            if !self.alive(thetas) {
                return Err(self.outage(
                    &fault,
                    &format!(
                        "every chunk of a batch failed ({attempts} attempts each) and no θ was answered"
                    ),
                ));
            }
        }
        // Send the failed chunks again θ by θ, to find the θ that fail alone.
        let results: Vec<Result<ChunkResult, Fault>> = std::thread::scope(|s| {
            let handles: Vec<_> = chunks
                .iter()
                .zip(first)
                .enumerate()
                .map(|(i, (c, r))| {
                    let t = chunk_tags(i);
                    s.spawn(move || match r {
                        Ok(o) => Ok(o.into_iter().map(Ok).collect()),
                        Err(f) if c.len() == 1 && self.answers_known_good() => Ok(vec![Err(f)]),
                        Err(f) if c.len() == 1 => Err(f),
                        Err(_) => self.isolate(c, t),
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("chunk thread panicked"))
                .collect()
        });
        let mut all = ChunkResult::with_capacity(thetas.len());
        for r in results {
            match r {
                Ok(r) => all.extend(r),
                Err(fault) => {
                    return Err(self.outage(
                        &fault,
                        "a θ failed alone and then a θ it had answered failed too",
                    ))
                }
            }
        }
        let results = all;
        if self.config.on_error == OnError::Abort {
            if let Some((t, f)) = results
                .iter()
                .zip(thetas)
                .find_map(|(r, t)| r.as_ref().err().map(|f| (t, f)))
            {
                return Err(EvaluatorError(format!(
                    "θ = {t:?} fails alone ({}) after {attempts} attempts, and evaluator.on_error = \"abort\": the run stops with nothing of this batch recorded. Command {:?}; last fault: {}",
                    f.reason, self.config.command, f.detail
                )));
            }
        }
        let mut faults = self.faults.lock().unwrap_or_else(|p| p.into_inner());
        Ok(results
            .into_iter()
            .zip(thetas)
            .map(|(r, t)| match r {
                Ok(o) => o,
                Err(f) => {
                    self.log.line(&format!(
                        "evaluator: θ = {t:?} fails alone ({}): recorded as {}",
                        f.reason,
                        labels::EVALUATOR_ERROR
                    ));
                    faults.insert(theta_key(t), f.reason);
                    Outcome::failure(labels::EVALUATOR_ERROR)
                }
            })
            .collect())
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

    /// A pool of `n` workers that were never started (leasing does not start them).
    fn idle_pool(n: usize) -> Pool {
        Pool::new((0..n).map(|_| Mutex::new(None)).collect())
    }

    #[test]
    fn the_pool_lends_each_worker_to_one_request_at_a_time() {
        let pool = idle_pool(3);
        let held = Mutex::new(BTreeSet::new());
        let most = AtomicU64::new(0);
        std::thread::scope(|s| {
            for _ in 0..12 {
                s.spawn(|| {
                    for _ in 0..20 {
                        let lease = pool.lease();
                        let n = {
                            let mut h = held.lock().unwrap();
                            assert!(h.insert(lease.id), "worker {} lent twice", lease.id);
                            h.len() as u64
                        };
                        most.fetch_max(n, Ordering::SeqCst);
                        std::thread::sleep(Duration::from_micros(200));
                        held.lock().unwrap().remove(&lease.id);
                    }
                });
            }
        });
        assert_eq!(
            most.load(Ordering::SeqCst),
            3,
            "every worker was used at once"
        );
        assert_eq!(pool.queue().free.len(), 3, "every worker was given back");
    }

    #[test]
    fn the_pool_serves_requests_in_the_order_they_asked() {
        // One worker: each request gets it only once the one before has given it back.
        let pool = idle_pool(1);
        let first = pool.lease();
        let order = Mutex::new(Vec::new());
        std::thread::scope(|s| {
            for i in 0..6u64 {
                let (pool, order) = (&pool, &order);
                s.spawn(move || {
                    let _lease = pool.lease();
                    order.lock().unwrap().push(i);
                });
                // Request i holds its ticket before request i + 1 asks.
                while pool.queue().next_ticket < 2 + i {
                    std::thread::yield_now();
                }
            }
            drop(first);
        });
        assert_eq!(*order.lock().unwrap(), (0..6).collect::<Vec<_>>());
    }

    #[test]
    fn batches_are_cut_by_position_into_nearly_equal_chunks() {
        let sizes = |n, w, c| -> Vec<usize> {
            let r = chunk_ranges(n, w, c);
            assert!(r.windows(2).all(|p| p[0].1 == p[1].0), "contiguous: {r:?}");
            assert_eq!(r.first().map_or(0, |x| x.0), 0);
            assert_eq!(r.last().map_or(0, |x| x.1), n);
            r.iter().map(|(a, b)| b - a).collect()
        };
        // 33 θ on 32 workers: every worker gets work, not 17 chunks of 2.
        let s = sizes(33, 32, None);
        assert_eq!((s.len(), s[0], s[31]), (32, 2, 1));
        assert_eq!(sizes(10, 4, None), vec![3, 3, 2, 2]);
        assert_eq!(sizes(3, 8, None), vec![1, 1, 1]);
        assert_eq!(sizes(10, 4, Some(4)), vec![4, 3, 3]);
        // A cap larger than the batch: the whole batch in one request (a bridge to a cluster).
        assert_eq!(sizes(500, 6, Some(100_000)), vec![500]);
        assert_eq!(sizes(5, 2, Some(1)), vec![1; 5]);
        assert!(sizes(0, 4, None).is_empty());
    }

    #[test]
    fn reply_lines_are_capped() {
        let mut r = std::io::Cursor::new(b"short\r\nlonger line\nend".to_vec());
        assert_eq!(
            read_line_capped(&mut r, 8).unwrap().as_deref(),
            Some("short")
        );
        let e = read_line_capped(&mut r, 8).unwrap_err();
        assert_eq!(e.reason, "reply line too long");
        let mut r = std::io::BufReader::with_capacity(3, &b"abcdefgh\nxy"[..]);
        assert_eq!(
            read_line_capped(&mut r, 8).unwrap().as_deref(),
            Some("abcdefgh")
        );
        assert_eq!(read_line_capped(&mut r, 8).unwrap().as_deref(), Some("xy"));
        assert_eq!(read_line_capped(&mut r, 8).unwrap(), None);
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
        assert!(parse_response(ok, 4, 2)
            .unwrap_err()
            .detail
            .contains("batch 3"));
        assert!(parse_response(ok, 3, 3)
            .unwrap_err()
            .detail
            .contains("2 outcomes for 3"));
        assert!(parse_response("hello", 3, 2)
            .unwrap_err()
            .detail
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
