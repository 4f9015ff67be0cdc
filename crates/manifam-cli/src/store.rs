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

/// Version of the store's schema; stores of another version are refused.
pub const STORE_FORMAT: u32 = 1;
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

/// The stage with number `n`, if any.
pub fn stage_from_number(n: u64) -> Option<Stage> {
    [
        Stage::Stratified,
        Stage::Relaxed,
        Stage::Refine,
        Stage::VarianceSearch,
        Stage::Validate,
        Stage::Showcase,
    ]
    .into_iter()
    .find(|s| *s as u64 == n)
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
        let conn = Store::connect(path)?;
        let store = Store {
            conn,
            path: path.to_path_buf(),
        };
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
        assert_eq!(thetas.len(), outcomes.len(), "one outcome per θ");
        let tx = self.conn.transaction()?;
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
        let mut header: Vec<String> = [
            "stage",
            "m",
            "k",
            "iteration",
            "batch",
            "index",
            "success",
            "score",
            "label",
        ]
        .map(String::from)
        .to_vec();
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
