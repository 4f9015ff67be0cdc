//! The run store: every evaluation of a run in one SQLite file (`run.sqlite`), committed before
//! its outcome is used, so a run killed at any moment (kill -9 included) resumes where it stopped.
//!
//! Resuming re-executes the deterministic pipeline from the stored seed and configuration; each
//! batch, identified by its [`StreamKey`] (stage, m, k, iteration, batch), is served from the store
//! when present. The stored θ must equal the requested ones bit for bit, otherwise the store
//! belongs to another run and is refused. θ is stored as a BLOB of little-endian `f64`, so the
//! comparison is exact.
//!
//! The database runs in WAL mode with `synchronous = NORMAL`: a committed batch survives a crash of
//! the process (what resume needs); only a power loss may drop the last batches, which resume then
//! simply evaluates again.

use crate::error::bad_input;
use anyhow::{Context, Result};
use manifam::pipeline::{Stage, StreamKey};
use manifam::Outcome;
use rusqlite::{params, Connection, OptionalExtension};
use std::path::{Path, PathBuf};

/// Version of the store's schema; stores of another version are refused. Format 2 gives the
/// segment test its own stage (format 1 stored it as stage `relaxed`, iterations 2³² − 1 to
/// 2³² + 1), so a format-1 run cannot be resumed as it was begun.
pub const STORE_FORMAT: u32 = 2;
/// File name of the store inside a run directory.
pub const STORE_FILE: &str = "run.sqlite";

/// What identifies a run: a store is only resumed by the same version with the same config and seed.
#[derive(Debug, Clone, PartialEq)]
pub struct RunMeta {
    /// `manifam` version that created the store.
    pub manifam_version: String,
    /// The run seed.
    pub seed: u64,
    /// The resolved configuration as JSON ([`crate::config::RunConfig`]).
    pub config_json: String,
}

impl RunMeta {
    /// Meta for this build of manifam.
    pub fn current(seed: u64, config_json: String) -> Self {
        RunMeta {
            manifam_version: env!("CARGO_PKG_VERSION").to_string(),
            seed,
            config_json,
        }
    }
}

/// One stored evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredEvaluation {
    /// The batch's key.
    pub key: StreamKey,
    /// Position in the batch.
    pub index: usize,
    /// The parameter vector.
    pub theta: Vec<f64>,
    /// Its outcome.
    pub outcome: Outcome,
}

/// A stored batch: (θ, outcome) in order.
pub type StoredBatch = Vec<(Vec<f64>, Outcome)>;

/// How many θ of a run ended as `evaluator_error`, and why (for `summary.json`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EvaluatorErrors {
    /// θ labelled `evaluator_error`.
    #[serde(default)]
    pub count: u64,
    /// Their reasons (e.g. `"no answer within 60 s"`) with the number of θ of each.
    #[serde(default)]
    pub reasons: std::collections::BTreeMap<String, u64>,
}

impl EvaluatorErrors {
    /// `"3 × no answer within 60 s, 1 × exited (...)"`.
    pub fn describe(&self) -> String {
        self.reasons
            .iter()
            .map(|(r, n)| format!("{n} × {r}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The table of reasons for θ recorded as `evaluator_error` (added to stores as they are opened).
const FAULTS_TABLE: &str = "CREATE TABLE IF NOT EXISTS evaluator_errors (
     stage INTEGER NOT NULL, m INTEGER NOT NULL, k INTEGER NOT NULL,
     iteration INTEGER NOT NULL, batch INTEGER NOT NULL, idx INTEGER NOT NULL,
     reason TEXT NOT NULL,
     PRIMARY KEY (stage, m, k, iteration, batch, idx));";

/// Whether an SQLite error means the file itself is damaged (or not a database at all).
fn is_damage(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        matches!(
            c.downcast_ref::<rusqlite::Error>(),
            Some(rusqlite::Error::SqliteFailure(f, _))
                if matches!(f.code, rusqlite::ErrorCode::DatabaseCorrupt | rusqlite::ErrorCode::NotADatabase)
        )
    })
}

/// The SQLite run store.
pub struct Store {
    conn: Connection,
    path: PathBuf,
}

fn theta_blob(theta: &[f64]) -> Vec<u8> {
    theta.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn blob_theta(blob: &[u8]) -> Result<Vec<f64>> {
    anyhow::ensure!(
        blob.len().is_multiple_of(8),
        "stored θ of {} bytes is not a whole number of f64",
        blob.len()
    );
    Ok(blob
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect())
}

fn i(x: u64) -> i64 {
    // SQLite integers are signed; keys are small or u64::MAX (kept bit for bit).
    x as i64
}

/// The error for a damaged store file: names it and says what can be saved and how.
fn damaged(path: &Path, e: anyhow::Error) -> anyhow::Error {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    bad_input(format!(
        "run store {} is damaged ({e:#}). The batches in its readable pages can be saved: `manifam salvage {}` copies them into a fresh store (the damaged file is kept as {}.damaged) and `manifam resume {}` then evaluates only what was lost; or start over with `manifam run ... --out {} --force`",
        path.display(),
        dir.display(),
        path.display(),
        dir.display(),
        dir.display()
    ))
}

/// The stage with number `n`, if any.
pub fn stage_from_number(n: u64) -> Option<Stage> {
    Stage::from_number(n)
}

impl Store {
    /// Path of the store in run directory `dir`.
    pub fn path_in(dir: &Path) -> PathBuf {
        dir.join(STORE_FILE)
    }

    fn connect(path: &Path) -> Result<Connection> {
        let conn = Connection::open(path)
            .with_context(|| format!("opening run store {}", path.display()))?;
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "NORMAL")?;
        conn.busy_timeout(std::time::Duration::from_secs(10))?;
        conn.execute_batch(FAULTS_TABLE)?;
        Ok(conn)
    }

    /// Creates a new store at `path` (which must not exist) for the run `meta`. The store is built
    /// under a temporary name and renamed into place, so a crash never leaves a store without its
    /// run description.
    pub fn create(path: &Path, meta: &RunMeta) -> Result<Store> {
        anyhow::ensure!(
            !path.exists(),
            "run store {} already exists",
            path.display()
        );
        let tmp = path.with_extension("sqlite.new");
        for stale in [
            tmp.clone(),
            tmp.with_extension("new-journal"),
            tmp.with_extension("new-wal"),
            tmp.with_extension("new-shm"),
        ] {
            if stale.exists() {
                std::fs::remove_file(&stale)
                    .with_context(|| format!("removing {}", stale.display()))?;
            }
        }
        {
            let conn = Connection::open(&tmp)
                .with_context(|| format!("creating run store {}", tmp.display()))?;
            let tx = conn.unchecked_transaction()?;
            tx.execute_batch(
                "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
                 CREATE TABLE evaluations (
                     stage INTEGER NOT NULL, m INTEGER NOT NULL, k INTEGER NOT NULL,
                     iteration INTEGER NOT NULL, batch INTEGER NOT NULL, idx INTEGER NOT NULL,
                     theta BLOB NOT NULL, success INTEGER NOT NULL, score REAL, label TEXT,
                     PRIMARY KEY (stage, m, k, iteration, batch, idx));",
            )?;
            tx.execute_batch(FAULTS_TABLE)?;
            for (k, v) in [
                ("store_format", STORE_FORMAT.to_string()),
                ("manifam_version", meta.manifam_version.clone()),
                ("seed", meta.seed.to_string()),
                ("config", meta.config_json.clone()),
                ("status", "running".to_string()),
            ] {
                tx.execute(
                    "INSERT INTO meta (key, value) VALUES (?1, ?2)",
                    params![k, v],
                )?;
            }
            tx.commit()?;
        }
        std::fs::rename(&tmp, path)
            .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
        Ok(Store {
            conn: Store::connect(path)?,
            path: path.to_path_buf(),
        })
    }

    /// Switches `synchronous` to FULL (fsync at every commit, surviving power loss) or back to
    /// NORMAL (the default: survives a crash of the process). For measuring the difference.
    pub fn set_synchronous_full(&self, full: bool) -> Result<()> {
        self.conn
            .pragma_update(None, "synchronous", if full { "FULL" } else { "NORMAL" })?;
        Ok(())
    }

    /// Opens an existing store; refuses one of another store format.
    pub fn open(path: &Path) -> Result<Store> {
        if !path.is_file() {
            return Err(bad_input(format!(
                "no run store {}: start a run with `manifam run ... --out DIR`",
                path.display()
            )));
        }
        let conn =
            Store::connect(path).map_err(|e| if is_damage(&e) { damaged(path, e) } else { e })?;
        let store = Store {
            conn,
            path: path.to_path_buf(),
        };
        store.check_integrity()?;
        let format = store.get_meta("store_format").map_err(|e| {
            bad_input(format!(
                "{} is not a manifam run store ({e:#}): use another directory or --force",
                path.display()
            ))
        })?;
        if format != STORE_FORMAT.to_string() {
            return Err(bad_input(format!(
                "run store {} has format {format}, this manifam reads format {STORE_FORMAT}: start a new run in another directory",
                path.display()
            )));
        }
        Ok(store)
    }

    /// Reads every page of the store (SQLite's `quick_check`), so a damaged file is refused when
    /// it is opened, with advice, not in the middle of a run.
    pub fn check_integrity(&self) -> Result<()> {
        let verdict: Result<String> = self
            .conn
            .query_row("PRAGMA quick_check(1)", [], |r| r.get(0))
            .map_err(anyhow::Error::from);
        match verdict {
            Ok(v) if v == "ok" => Ok(()),
            Ok(v) => Err(damaged(
                &self.path,
                anyhow::anyhow!("{}", v.lines().collect::<Vec<_>>().join("; ")),
            )),
            Err(e) => Err(damaged(&self.path, e)),
        }
    }

    fn get_meta(&self, key: &str) -> Result<String> {
        self.conn
            .query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| {
                r.get::<_, String>(0)
            })
            .optional()?
            .with_context(|| format!("run store {} has no {key:?} entry", self.path.display()))
    }

    /// The run this store belongs to.
    pub fn meta(&self) -> Result<RunMeta> {
        Ok(RunMeta {
            manifam_version: self.get_meta("manifam_version")?,
            seed: self.get_meta("seed")?.parse().context("stored seed")?,
            config_json: self.get_meta("config")?,
        })
    }

    /// Refuses a store made by another manifam version (its pipeline may differ), or for another
    /// configuration or seed than `expected`.
    pub fn check_belongs_to(&self, expected: &RunMeta) -> Result<()> {
        let stored = self.meta()?;
        let p = self.path.display();
        if stored.manifam_version != expected.manifam_version {
            return Err(bad_input(format!(
                "run store {p} was written by manifam {}, this is manifam {}: a resumed run could diverge; resume it with manifam {} or start a new run",
                stored.manifam_version, expected.manifam_version, stored.manifam_version
            )));
        }
        if stored.seed != expected.seed {
            return Err(bad_input(format!(
                "run store {p} belongs to a run with seed {}, not {}: pass --seed {}, another --out directory, or --force to start over",
                stored.seed, expected.seed, stored.seed
            )));
        }
        if stored.config_json != expected.config_json {
            return Err(bad_input(format!(
                "run store {p} belongs to a run with another configuration: use `manifam resume` to continue it, another --out directory, or --force to start over"
            )));
        }
        Ok(())
    }

    /// Whether the run finished (all outputs written).
    pub fn is_finished(&self) -> Result<bool> {
        Ok(self.get_meta("status")? == "finished")
    }

    /// Marks the run finished and folds the write-ahead log into the database, so a finished store
    /// is one file that [`Store::is_finished_read_only`] can read without writing anything.
    pub fn mark_finished(&self) -> Result<()> {
        self.conn.execute(
            "UPDATE meta SET value = 'finished' WHERE key = 'status'",
            [],
        )?;
        self.conn.pragma_update(None, "journal_mode", "DELETE")?;
        Ok(())
    }

    /// Whether the store at `path` holds a finished run, read without modifying anything.
    pub fn is_finished_read_only(path: &Path) -> Result<bool> {
        use rusqlite::OpenFlags;
        // An unfinished store is in WAL mode and may need its -shm file; it is never "finished".
        let conn = match Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        ) {
            Ok(c) => c,
            Err(_) => return Ok(false),
        };
        let status: Option<String> = conn
            .query_row("SELECT value FROM meta WHERE key = 'status'", [], |r| {
                r.get(0)
            })
            .optional()
            .unwrap_or(None);
        Ok(status.as_deref() == Some("finished"))
    }

    /// The stored batch `key`, in order, if any.
    pub fn batch(&self, key: &StreamKey) -> Result<Option<StoredBatch>> {
        let mut stmt = self.conn.prepare_cached(
            "SELECT theta, success, score, label FROM evaluations
             WHERE stage = ?1 AND m = ?2 AND k = ?3 AND iteration = ?4 AND batch = ?5 ORDER BY idx",
        )?;
        let rows = stmt.query_map(
            params![
                i(key.stage),
                i(key.m),
                i(key.k),
                i(key.iteration),
                i(key.batch)
            ],
            |r| {
                Ok((
                    r.get::<_, Vec<u8>>(0)?,
                    r.get::<_, bool>(1)?,
                    r.get::<_, Option<f64>>(2)?,
                    r.get::<_, Option<String>>(3)?,
                ))
            },
        )?;
        let mut out = Vec::new();
        for row in rows {
            let (blob, success, score, label) = row?;
            out.push((
                blob_theta(&blob)?,
                Outcome {
                    success,
                    score,
                    label,
                },
            ));
        }
        Ok(if out.is_empty() { None } else { Some(out) })
    }

    /// Stores one batch in one transaction.
    pub fn insert_batch(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
        outcomes: &[Outcome],
    ) -> Result<()> {
        self.insert_batch_with_reasons(key, thetas, outcomes, &[])
    }

    /// Stores one batch and the reasons of its `evaluator_error` θ (position, reason) in one
    /// transaction.
    pub fn insert_batch_with_reasons(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
        outcomes: &[Outcome],
        reasons: &[(usize, String)],
    ) -> Result<()> {
        assert_eq!(thetas.len(), outcomes.len(), "one outcome per θ");
        let tx = self.conn.transaction()?;
        {
            let mut stmt = tx.prepare_cached(
                "INSERT INTO evaluator_errors (stage, m, k, iteration, batch, idx, reason)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
            )?;
            for (idx, reason) in reasons {
                stmt.execute(params![
                    i(key.stage),
                    i(key.m),
                    i(key.k),
                    i(key.iteration),
                    i(key.batch),
                    *idx as i64,
                    reason
                ])?;
            }
        }
        {
            let mut stmt = tx.prepare_cached(
                "INSERT INTO evaluations (stage, m, k, iteration, batch, idx, theta, success, score, label)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
            )?;
            for (idx, (theta, o)) in thetas.iter().zip(outcomes).enumerate() {
                stmt.execute(params![
                    i(key.stage),
                    i(key.m),
                    i(key.k),
                    i(key.iteration),
                    i(key.batch),
                    idx as i64,
                    theta_blob(theta),
                    o.success,
                    o.score,
                    o.label
                ])?;
            }
        }
        tx.commit()?;
        Ok(())
    }

    /// How many stored θ are `evaluator_error`, by reason (`"unknown"` for none stored).
    pub fn evaluator_errors(&self) -> Result<EvaluatorErrors> {
        let mut stmt = self.conn.prepare(
            "SELECT COALESCE(f.reason, 'unknown'), COUNT(*) FROM evaluations e
             LEFT JOIN evaluator_errors f USING (stage, m, k, iteration, batch, idx)
             WHERE e.label = ?1 GROUP BY 1",
        )?;
        let rows = stmt.query_map([manifam::evaluator::labels::EVALUATOR_ERROR], |r| {
            Ok((r.get::<_, String>(0)?, r.get::<_, i64>(1)? as u64))
        })?;
        let mut out = EvaluatorErrors::default();
        for row in rows {
            let (reason, n) = row?;
            out.count += n;
            out.reasons.insert(reason, n);
        }
        Ok(out)
    }

    /// The last stored θ the evaluator answered (not `evaluator_error`, not `out_of_bounds`).
    pub fn last_answered_theta(&self) -> Result<Option<Vec<f64>>> {
        use manifam::evaluator::labels;
        let blob: Option<Vec<u8>> = self
            .conn
            .query_row(
                "SELECT theta FROM evaluations WHERE label IS NULL OR label NOT IN (?1, ?2, ?3)
                 ORDER BY rowid DESC LIMIT 1",
                [
                    labels::EVALUATOR_ERROR,
                    labels::OUT_OF_BOUNDS,
                    labels::EVALUATOR_PANIC,
                ],
                |r| r.get(0),
            )
            .optional()?;
        blob.map(|b| blob_theta(&b)).transpose()
    }

    /// Number of stored evaluations.
    pub fn evaluation_count(&self) -> Result<u64> {
        Ok(self
            .conn
            .query_row("SELECT COUNT(*) FROM evaluations", [], |r| {
                r.get::<_, i64>(0)
            })? as u64)
    }

    /// Every stored evaluation in the order recorded.
    pub fn evaluations(&self) -> Result<Vec<StoredEvaluation>> {
        let mut stmt = self.conn.prepare(
            "SELECT stage, m, k, iteration, batch, idx, theta, success, score, label FROM evaluations ORDER BY rowid",
        )?;
        let rows = stmt.query_map([], |r| {
            Ok((
                [
                    r.get::<_, i64>(0)?,
                    r.get(1)?,
                    r.get(2)?,
                    r.get(3)?,
                    r.get(4)?,
                    r.get(5)?,
                ],
                r.get::<_, Vec<u8>>(6)?,
                r.get::<_, bool>(7)?,
                r.get::<_, Option<f64>>(8)?,
                r.get::<_, Option<String>>(9)?,
            ))
        })?;
        let mut out = Vec::new();
        for row in rows {
            let (n, blob, success, score, label) = row?;
            let key = StreamKey {
                stage: n[0] as u64,
                m: n[1] as u64,
                k: n[2] as u64,
                iteration: n[3] as u64,
                batch: n[4] as u64,
            };
            out.push(StoredEvaluation {
                key,
                index: n[5] as usize,
                theta: blob_theta(&blob)?,
                outcome: Outcome {
                    success,
                    score,
                    label,
                },
            });
        }
        Ok(out)
    }

    /// Writes `samples.csv`: `stage,m,k,iteration,batch,index,success,score,label,<names...>`,
    /// one row per stored evaluation in the order recorded.
    pub fn write_samples_csv<W: std::io::Write>(&self, names: &[String], out: W) -> Result<()> {
        let mut w = csv::Writer::from_writer(out);
        let mut header: Vec<String> = crate::config::SAMPLES_COLUMNS.map(String::from).to_vec();
        header.extend(names.iter().cloned());
        w.write_record(&header)?;
        for e in self.evaluations()? {
            let stage = stage_from_number(e.key.stage)
                .map(|s| s.as_str().to_string())
                .unwrap_or_else(|| e.key.stage.to_string());
            let mut rec = vec![
                stage,
                e.key.m.to_string(),
                e.key.k.to_string(),
                e.key.iteration.to_string(),
                e.key.batch.to_string(),
                e.index.to_string(),
                if e.outcome.success { "1" } else { "0" }.to_string(),
                e.outcome
                    .score
                    .map(|s| format!("{s:?}"))
                    .unwrap_or_default(),
                e.outcome.label.clone().unwrap_or_default(),
            ];
            rec.extend(e.theta.iter().map(|x| format!("{x:?}")));
            w.write_record(&rec)?;
        }
        w.flush()?;
        Ok(())
    }
}

/// What [`salvage`] saved.
#[derive(Debug, Clone, PartialEq)]
pub struct Salvaged {
    /// Evaluations copied into the fresh store.
    pub evaluations: u64,
    /// Whole batches copied.
    pub batches: u64,
    /// Rows that could not be read.
    pub unreadable_rows: u64,
    /// Batches dropped because some of their rows were lost.
    pub incomplete_batches: u64,
    /// Where the damaged file was moved.
    pub damaged: PathBuf,
}

type Row = (i64, [i64; 6], Vec<u8>, bool, Option<f64>, Option<String>);

/// The six key columns (stage, m, k, iteration, batch, idx) of a row, from column `first` on.
fn batch_key(r: &rusqlite::Row<'_>, first: usize) -> rusqlite::Result<[i64; 6]> {
    let mut key = [0; 6];
    for (i, v) in key.iter_mut().enumerate() {
        *v = r.get(first + i)?;
    }
    Ok(key)
}

/// Copies the run description and every whole, readable batch of the damaged store at `path`
/// into a fresh store, in the order recorded, moves the damaged file to `run.sqlite.damaged`, and
/// puts the fresh store in its place (marked unfinished). `manifam resume` then evaluates only
/// the lost batches; with a deterministic evaluator it ends exactly as the uninterrupted run.
pub fn salvage(path: &Path) -> Result<Salvaged> {
    if !path.is_file() {
        return Err(bad_input(format!("no run store {}", path.display())));
    }
    let src = Connection::open(path).with_context(|| format!("opening {}", path.display()))?;
    let meta = |key: &str| -> Result<String> {
        src.query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
            .map_err(|e| {
                bad_input(format!(
                    "run store {}: its run description ({key}) is unreadable ({e}): nothing can be resumed from it; start over with `manifam run ... --force`",
                    path.display()
                ))
            })
    };
    let run = RunMeta {
        manifam_version: meta("manifam_version")?,
        seed: meta("seed")?.parse().context("stored seed")?,
        config_json: meta("config")?,
    };
    // Rows one rowid range at a time, then row by row where a range is unreadable.
    let max_rowid: i64 = src
        .query_row("SELECT MAX(rowid) FROM evaluations", [], |r| {
            r.get::<_, Option<i64>>(0)
        })
        .ok()
        .flatten()
        .unwrap_or(0);
    let read = |lo: i64, hi: i64| -> rusqlite::Result<Vec<Row>> {
        let mut stmt = src.prepare(
            "SELECT rowid, stage, m, k, iteration, batch, idx, theta, success, score, label
             FROM evaluations WHERE rowid BETWEEN ?1 AND ?2 ORDER BY rowid",
        )?;
        let rows = stmt.query_map([lo, hi], |r| {
            Ok((
                r.get(0)?,
                batch_key(r, 1)?,
                r.get(7)?,
                r.get(8)?,
                r.get(9)?,
                r.get(10)?,
            ))
        })?;
        rows.collect()
    };
    let mut rows: Vec<Row> = Vec::new();
    let mut unreadable: Vec<i64> = Vec::new();
    let step = 256;
    let mut lo = 1;
    while lo <= max_rowid {
        let hi = (lo + step - 1).min(max_rowid);
        match read(lo, hi) {
            Ok(r) => rows.extend(r),
            Err(_) => {
                for id in lo..=hi {
                    match read(id, id) {
                        Ok(r) => rows.extend(r),
                        Err(_) => unreadable.push(id),
                    }
                }
            }
        }
        lo = hi + 1;
    }
    // Whole batches only: positions 0..n, contiguous rowids, no unreadable row right after.
    let mut batches: Vec<Vec<Row>> = Vec::new();
    for row in rows {
        match batches.last_mut() {
            Some(b) if b[0].1[..5] == row.1[..5] && b.last().expect("non-empty").0 + 1 == row.0 => {
                b.push(row)
            }
            _ => batches.push(vec![row]),
        }
    }
    let total = batches.len();
    let whole: Vec<Vec<Row>> = batches
        .into_iter()
        .filter(|b| {
            let last = b.last().expect("non-empty").0;
            b.iter().enumerate().all(|(i, r)| r.1[5] == i as i64)
                && !unreadable.contains(&(last + 1))
                && !unreadable.contains(&(b[0].0 - 1))
        })
        .collect();
    let reasons: Vec<([i64; 6], String)> = src
        .prepare("SELECT stage, m, k, iteration, batch, idx, reason FROM evaluator_errors")
        .and_then(|mut st| {
            st.query_map([], |r| Ok((batch_key(r, 0)?, r.get(6)?)))?
                .collect()
        })
        .unwrap_or_default();
    drop(src);

    let fresh = path.with_extension("sqlite.salvaged");
    for stale in [
        fresh.clone(),
        fresh.with_extension("salvaged-wal"),
        fresh.with_extension("salvaged-shm"),
    ] {
        let _ = std::fs::remove_file(stale);
    }
    let mut store = Store::create(&fresh, &run)?;
    let mut evaluations = 0;
    for b in &whole {
        let n = b[0].1;
        let key = StreamKey {
            stage: n[0] as u64,
            m: n[1] as u64,
            k: n[2] as u64,
            iteration: n[3] as u64,
            batch: n[4] as u64,
        };
        let thetas: Vec<Vec<f64>> = b.iter().map(|r| blob_theta(&r.2)).collect::<Result<_>>()?;
        let outcomes: Vec<Outcome> = b
            .iter()
            .map(|r| Outcome {
                success: r.3,
                score: r.4,
                label: r.5.clone(),
            })
            .collect();
        let why: Vec<(usize, String)> = reasons
            .iter()
            .filter(|(k, _)| k[..5] == n[..5])
            .map(|(k, r)| (k[5] as usize, r.clone()))
            .collect();
        store.insert_batch_with_reasons(&key, &thetas, &outcomes, &why)?;
        evaluations += b.len() as u64;
    }
    drop(store);
    let damaged = path.with_extension("sqlite.damaged");
    std::fs::rename(path, &damaged)
        .with_context(|| format!("moving {} to {}", path.display(), damaged.display()))?;
    for side in ["sqlite-wal", "sqlite-shm"] {
        let p = path.with_extension(side);
        if p.exists() {
            let _ = std::fs::rename(
                &p,
                damaged.with_extension(format!("damaged-{}", &side[7..])),
            );
        }
    }
    std::fs::rename(&fresh, path)
        .with_context(|| format!("renaming {} to {}", fresh.display(), path.display()))?;
    Ok(Salvaged {
        evaluations,
        batches: whole.len() as u64,
        unreadable_rows: unreadable.len() as u64,
        incomplete_batches: (total - whole.len()) as u64,
        damaged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(batch: u64) -> StreamKey {
        StreamKey {
            stage: 2,
            m: 3,
            k: 5,
            iteration: 1,
            batch,
        }
    }

    fn meta() -> RunMeta {
        RunMeta::current(7, "{\"a\":1}".into())
    }

    #[test]
    fn batches_round_trip_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let path = Store::path_in(dir.path());
        let mut s = Store::create(&path, &meta()).unwrap();
        let thetas = vec![vec![0.1 + 0.2, -0.0, 1e-300], vec![f64::MAX, 5e-324, 3.0]];
        let outcomes = vec![
            Outcome {
                success: true,
                score: Some(-0.25),
                label: None,
            },
            Outcome {
                success: false,
                score: None,
                label: Some("dropped, \"hard\"".into()),
            },
        ];
        s.insert_batch(&key(4), &thetas, &outcomes).unwrap();
        assert!(s.batch(&key(5)).unwrap().is_none());
        drop(s);
        let s = Store::open(&path).unwrap();
        let got = s.batch(&key(4)).unwrap().unwrap();
        for ((t, o), (te, oe)) in got.iter().zip(thetas.iter().zip(&outcomes)) {
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(t), bits(te));
            assert_eq!(o, oe);
        }
        assert_eq!(s.evaluation_count().unwrap(), 2);
        assert_eq!(s.meta().unwrap(), meta());
        assert!(!s.is_finished().unwrap());
        s.mark_finished().unwrap();
        assert!(s.is_finished().unwrap());
    }

    #[test]
    fn refuses_other_runs() {
        let dir = tempfile::tempdir().unwrap();
        let path = Store::path_in(dir.path());
        let s = Store::create(&path, &meta()).unwrap();
        s.check_belongs_to(&meta()).unwrap();
        let mut other = meta();
        other.seed = 8;
        assert!(s
            .check_belongs_to(&other)
            .unwrap_err()
            .to_string()
            .contains("seed 7"));
        let mut other = meta();
        other.config_json = "{}".into();
        assert!(s
            .check_belongs_to(&other)
            .unwrap_err()
            .to_string()
            .contains("another configuration"));
        let mut other = meta();
        other.manifam_version = "0.0.1".into();
        assert!(s.check_belongs_to(&other).is_err());
    }

    #[test]
    fn refuses_a_store_of_format_1_and_says_so() {
        let dir = tempfile::tempdir().unwrap();
        let path = Store::path_in(dir.path());
        drop(Store::create(&path, &meta()).unwrap());
        Connection::open(&path)
            .unwrap()
            .execute("UPDATE meta SET value = '1' WHERE key = 'store_format'", [])
            .unwrap();
        let e = format!("{:#}", Store::open(&path).err().expect("refused"));
        assert!(
            e.contains("has format 1, this manifam reads format 2: start a new run"),
            "{e}"
        );
    }

    #[test]
    fn refuses_a_file_that_is_not_a_store() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.sqlite");
        std::fs::write(
            &path,
            b"not a database at all, just some text that is long enough",
        )
        .unwrap();
        assert!(Store::open(&path).is_err());
    }

    #[test]
    fn samples_csv_has_the_pinned_columns_and_quotes_labels() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Store::create(&Store::path_in(dir.path()), &meta()).unwrap();
        let k = StreamKey {
            stage: Stage::Relaxed as u64,
            m: 0,
            k: 0,
            iteration: 0,
            batch: 3,
        };
        s.insert_batch(
            &k,
            &[vec![0.5, 0.25], vec![1.0, 2.0]],
            &[
                Outcome {
                    success: true,
                    score: Some(1.5),
                    label: None,
                },
                Outcome::failure("a,b"),
            ],
        )
        .unwrap();
        let mut buf = Vec::new();
        s.write_samples_csv(&["x".into(), "y".into()], &mut buf)
            .unwrap();
        let text = String::from_utf8(buf).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "stage,m,k,iteration,batch,index,success,score,label,x,y"
        );
        assert_eq!(lines[1], "relaxed,0,0,0,3,0,1,1.5,,0.5,0.25");
        assert_eq!(lines[2], "relaxed,0,0,0,3,1,0,,\"a,b\",1.0,2.0");
    }
}
