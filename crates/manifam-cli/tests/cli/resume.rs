//! Killed runs resume to the files of an uninterrupted run; a run directory belongs to one run.

use super::*;

/// The (stage number, ordinal of its first batch, number of batches) of each stage, in run order,
/// read from a finished store.
fn batches_per_stage(dir: &Path) -> Vec<(i64, u64, u64)> {
    let conn = rusqlite::Connection::open(dir.join("run.sqlite")).unwrap();
    let mut stmt = conn
        .prepare(
            "SELECT stage, m, k, iteration, batch FROM evaluations WHERE idx = 0 ORDER BY rowid",
        )
        .unwrap();
    let keys: Vec<[i64; 5]> = stmt
        .query_map([], |r| {
            Ok([r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?])
        })
        .unwrap()
        .map(Result::unwrap)
        .collect();
    let mut runs: Vec<(i64, u64, u64)> = Vec::new();
    for (i, k) in keys.iter().enumerate() {
        match runs.last_mut() {
            Some(last) if last.0 == k[0] => last.2 += 1,
            _ => runs.push((k[0], i as u64 + 1, 1)),
        }
    }
    // Stages recur (refine and variance search once per candidate): keep each one's first run.
    let mut out: Vec<(i64, u64, u64)> = Vec::new();
    for r in runs {
        if !out.iter().any(|o| o.0 == r.0) {
            out.push(r);
        }
    }
    out
}

fn served_and_evaluated(stderr: &str) -> (u64, u64) {
    let line = stderr
        .lines()
        .rev()
        .find(|l| l.contains("served from the store"))
        .expect("a resume summary line");
    let nums: Vec<u64> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect();
    (nums[0], nums[1])
}

#[test]
fn crash_in_every_stage_then_resume_matches_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let reference = tmp.path().join("reference");
    let seed = winning_run(&reference);
    let total = stored_count(&reference);
    let stages = batches_per_stage(&reference);
    assert_eq!(
        stages.iter().map(|s| s.0).collect::<Vec<_>>(),
        // Stage numbers in the order they run: the segment test (6) follows step 1, the
        // volume (7) comes last.
        [0, 1, 6, 2, 3, 4, 5, 7],
        "every stage runs: {stages:?}"
    );
    for (stage, first, count) in stages {
        // Die in the middle of this stage, right after a batch was committed.
        let n = first + count / 2;
        let dir = tmp.path().join(format!("killed-{stage}"));
        let out = quick_run(&dir, seed)
            .env("MANIFAM_TEST_ABORT_AFTER_BATCHES", n.to_string())
            .output()
            .unwrap();
        assert!(
            !out.status.success(),
            "stage {stage}: the run was meant to die after batch {n}"
        );
        assert!(!dir.join("model.json").exists());
        let stored = stored_count(&dir);
        let resumed = run_ok(manifam().arg("resume").arg(&dir).arg("--quiet"));
        let (served, evaluated) = served_and_evaluated(&text(&resumed.stderr));
        assert_eq!(
            served, stored,
            "stage {stage}: every stored evaluation is served, none simulated again"
        );
        assert_eq!(served + evaluated, total, "stage {stage}");
        assert_eq!(stored_count(&dir), total);
        same_outputs(&reference, &dir);
    }
}

#[test]
fn sigkill_at_any_moment_then_resume_matches() {
    let tmp = tempfile::tempdir().unwrap();
    let reference = tmp.path().join("reference");
    let seed = winning_run(&reference);
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(reference.join("summary.json")).unwrap()).unwrap();
    let total = summary["evaluations"].as_u64().unwrap();
    // Early, midway and late: the kill comes once the store holds this share of the run.
    for (i, share) in [0.05, 0.5, 0.9].into_iter().enumerate() {
        let dir = tmp.path().join(format!("killed{i}"));
        let mut child = quick_run(&dir, seed)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let target = (share * total as f64) as u64;
        while !dir.join("run.sqlite").exists() || stored_count(&dir) < target.max(1) {
            assert!(
                child.try_wait().unwrap().is_none(),
                "the run ended before the store held {target} of {total} evaluations"
            );
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        // The kill landed mid-run: part of the evaluations stored, no outputs written.
        let stored = stored_count(&dir);
        assert!(
            stored >= target.max(1) && stored < total,
            "killed after {stored} of {total} evaluations"
        );
        assert!(!dir.join("summary.json").exists());
        let out = run_ok(manifam().arg("resume").arg(&dir));
        let (served, evaluated) = served_and_evaluated(&text(&out.stderr));
        assert_eq!((served, served + evaluated), (stored, total));
        same_outputs(&reference, &dir);
    }
}

#[test]
fn a_store_of_another_run_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let out = quick_run(&dir, 3)
        .env("MANIFAM_TEST_ABORT_AFTER_BATCHES", "2")
        .output()
        .unwrap();
    assert!(!out.status.success());
    // Another seed into the unfinished run: refused, naming the stored seed.
    let other = quick_run(&dir, 4).output().unwrap();
    assert_eq!(other.status.code(), Some(2));
    assert!(
        text(&other.stderr).contains("seed 3"),
        "{}",
        text(&other.stderr)
    );
    // The same run continues where it stopped (whether or not seed 3 finds a winner).
    let out = quick_run(&dir, 3).output().unwrap();
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "{}",
        text(&out.stderr)
    );
    assert!(
        text(&out.stderr).contains("continuing"),
        "{}",
        text(&out.stderr)
    );
    assert!(dir.join("summary.json").exists());
    // A store written by another version is refused by resume.
    let conn = rusqlite::Connection::open(dir.join("run.sqlite")).unwrap();
    conn.execute(
        "UPDATE meta SET value = '0.0.0-other' WHERE key = 'manifam_version'",
        [],
    )
    .unwrap();
    drop(conn);
    let out = manifam().arg("resume").arg(&dir).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("0.0.0-other"),
        "{}",
        text(&out.stderr)
    );
    // No store at all.
    let out = manifam()
        .arg("resume")
        .arg(tmp.path().join("nothing"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn a_second_process_on_one_run_directory_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let out = quick_run(&dir, 3)
        .env("MANIFAM_TEST_ABORT_AFTER_BATCHES", "2")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let before = snapshot(&dir);
    // Hold the directory's lock as a running manifam would.
    let holder = std::fs::OpenOptions::new()
        .write(true)
        .open(dir.join("run.lock"))
        .unwrap();
    holder.try_lock().unwrap();
    for cmd in [quick_run(&dir, 3), {
        let mut c = manifam();
        c.arg("resume").arg(&dir);
        c
    }]
    .iter_mut()
    {
        let out = cmd.output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
        assert!(
            text(&out.stderr).contains("another manifam process"),
            "{}",
            text(&out.stderr)
        );
    }
    let forced = quick_run(&dir, 3).arg("--force").output().unwrap();
    assert_eq!(
        forced.status.code(),
        Some(2),
        "--force does not break a lock either"
    );
    assert_eq!(snapshot(&dir), before, "a refused process changes nothing");
    // Once the holder is gone, the run continues.
    drop(holder);
    let out = manifam()
        .arg("resume")
        .arg(&dir)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "{}",
        text(&out.stderr)
    );
    assert!(dir.join("summary.json").exists());
}

#[test]
fn a_damaged_store_is_named_salvaged_and_resumed_to_the_clean_result() {
    let tmp = tempfile::tempdir().unwrap();
    let clean = tmp.path().join("clean");
    let seed = winning_run(&clean);
    let dir = tmp.path().join("damaged");
    run_ok(&mut quick_run(&dir, seed));
    // Overwrite a page a third of the way into the store (where batch rows lie; with the quick
    // default's larger step 1 the middle page held none, and nothing was lost).
    let store = dir.join("run.sqlite");
    let mut bytes = std::fs::read(&store).unwrap();
    let pages = bytes.len() / 4096;
    assert!(pages > 8, "a store of {pages} pages");
    let at = pages / 3 * 4096;
    bytes[at..at + 4096].fill(0xA5);
    std::fs::write(&store, &bytes).unwrap();

    let out = manifam().arg("resume").arg(&dir).output().unwrap();
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&store.display().to_string())
            && err.contains("damaged")
            && err.contains("manifam salvage"),
        "{err}"
    );
    let out = run_ok(manifam().arg("salvage").arg(&dir));
    assert!(
        text(&out.stdout).contains("salvaged"),
        "{}",
        text(&out.stdout)
    );
    assert!(dir.join("run.sqlite.damaged").is_file());
    let out = run_ok(manifam().arg("resume").arg(&dir));
    let (served, evaluated) = served_and_evaluated(&text(&out.stderr));
    assert!(
        served > 0 && evaluated > 0,
        "{served} served, {evaluated} evaluated again"
    );
    // The same model and candidates, byte for byte; samples.csv holds the same rows, the lost
    // batches (evaluated again) at the end.
    assert_eq!(
        std::fs::read(clean.join("model.json")).unwrap(),
        std::fs::read(dir.join("model.json")).unwrap()
    );
    for e in std::fs::read_dir(clean.join("candidates")).unwrap() {
        let name = e.unwrap().file_name();
        assert!(
            std::fs::read(clean.join("candidates").join(&name)).unwrap()
                == std::fs::read(dir.join("candidates").join(&name)).unwrap(),
            "candidate {name:?} differs"
        );
    }
    let rows = |d: &Path| {
        let mut r: Vec<String> = std::fs::read_to_string(d.join("samples.csv"))
            .unwrap()
            .lines()
            .map(String::from)
            .collect();
        r.sort();
        r
    };
    assert!(rows(&clean) == rows(&dir), "samples.csv holds other rows");
}
