//! `scripts/reproduce.py` on the real binary: a quick run of the paper's task A, the markdown it
//! writes beside the paper's Table 2, and a second call that resumes instead of running again.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

/// `python3 scripts/reproduce.py --quick --tasks a --seed SEED` into `dir`.
fn reproduce(dir: &Path, seed: u64) -> Command {
    let mut c = Command::new("python3");
    c.arg(repo_root().join("scripts/reproduce.py"))
        .arg("--out")
        .arg(dir.join("runs"))
        .arg("--manifam")
        .arg(env!("CARGO_BIN_EXE_manifam"))
        .args([
            "--quick",
            "--tasks",
            "a",
            "--threads",
            "2",
            "--seed",
            &seed.to_string(),
        ])
        .arg("--markdown")
        .arg(dir.join("REPRODUCTION.md"))
        .arg("--figures-dir")
        .arg(dir.join("docs/reproduction"));
    c.env_remove("MANIFAM_TEST_ABORT_AFTER_BATCHES");
    c
}

fn run_ok(cmd: &mut Command) {
    let out = cmd
        .output()
        .expect("python3 starts (the reproduction script needs Python 3.11)");
    assert!(
        out.status.success(),
        "failed: {cmd:?}\nstdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `n` with thousands separators, as the markdown prints counts.
fn grouped(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, ch) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(ch);
    }
    out
}

/// Targets of the markdown's image links `![alt](target)`.
fn image_links(md: &str) -> Vec<String> {
    md.match_indices("![")
        .filter_map(|(i, _)| {
            let rest = &md[i..];
            let open = rest.find("](")? + 2;
            let close = rest[open..].find(')')?;
            Some(rest[open..open + close].to_string())
        })
        .collect()
}

#[test]
fn quick_reproduction_of_task_a_writes_markdown_beside_the_paper() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    run_ok(&mut reproduce(dir, 3));

    let md_path = dir.join("REPRODUCTION.md");
    let md = std::fs::read_to_string(&md_path).expect("the script writes the markdown");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("runs/rotate2d-a/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["task"], "rotate2d-a");
    assert_eq!(summary["seed"], 3);

    // The task, the paper's numbers (§4.1 and Table 2 of task A) and ours.
    assert!(md.contains("rotate2d-a") && md.contains("Task A"), "{md}");
    for paper in ["1,990", "31,250", "572.9", "103.9", "5.5 h", "1.6 h"] {
        assert!(md.contains(paper), "the paper's {paper} is missing:\n{md}");
    }
    assert!(
        md.contains(&grouped(summary["evaluations"].as_u64().unwrap())),
        "our evaluations are missing:\n{md}"
    );
    assert!(
        md.contains(&grouped(summary["successes"].as_u64().unwrap())),
        "our final successes are missing:\n{md}"
    );
    let stages = summary["stages"].as_array().unwrap();
    let initial: u64 = stages
        .iter()
        .filter(|s| s["stage"] == "stratified" || s["stage"] == "relaxed")
        .map(|s| s["successes"].as_u64().unwrap())
        .sum();
    // Step 1 alone: the default variant's segment test has a stage and a row of its own.
    let segment = stages
        .iter()
        .find(|s| s["stage"] == "segment_test")
        .expect("the summary lists every stage");
    let (segment_evaluations, segment_successes) = (
        segment["evaluations"].as_u64().unwrap(),
        segment["successes"].as_u64().unwrap(),
    );
    assert!(
        md.contains(&format!("| 1,990 | {} |", grouped(initial))),
        "initial successes not beside the paper's:\n{md}"
    );
    if segment_evaluations > 0 {
        let row = format!(
            "| segment test (grouping the initial successes) | – | {} | {} |",
            grouped(segment_successes),
            grouped(segment_evaluations)
        );
        assert!(md.contains(&row), "no segment-test row {row}:\n{md}");
    }
    assert!(
        md.contains(&format!(
            "test set of {}",
            grouped(summary["test_set_size"].as_u64().unwrap())
        )),
        "{md}"
    );

    // Every candidate has a row; the winner's is bold with SS / best = 1.00; m = 13 is judged.
    for c in summary["candidates"].as_array().unwrap() {
        let row = format!("| {} | {} |", c["m"], c["k"]);
        assert!(
            md.lines().any(|l| l.starts_with(&row)),
            "no row {row}:\n{md}"
        );
    }
    match summary["best"].as_object() {
        Some(best) => {
            let row = format!("| {} | {} |", best["m"], best["k"]);
            let line = md.lines().find(|l| l.starts_with(&row)).unwrap();
            let ss = best["squared_distance"].as_f64().unwrap();
            assert!(line.contains(&format!("**{ss:.1}** | 1.00 |")), "{line}");
            let fewer = if best["m"].as_u64().unwrap() < 13 {
                "ours **yes**"
            } else {
                "ours **no**"
            };
            assert!(md.contains(fewer), "{md}");
        }
        None => assert!(md.contains("Winner, ours: **none**"), "{md}"),
    }
    assert!(md.contains("--quick"), "a quick run must say so:\n{md}");
    assert!(
        md.contains("## Discussion") && md.contains("<!-- discussion -->"),
        "{md}"
    );
    assert!(
        !md.contains(&dir.to_string_lossy().into_owned()),
        "machine paths leak into the markdown:\n{md}"
    );

    // Figures: relative links, every one present, small.
    let links = image_links(&md);
    assert!(
        links.iter().any(|l| l.contains("figure3-1")),
        "no Figure 3 panel referenced:\n{md}"
    );
    for link in &links {
        assert!(!Path::new(link).is_absolute(), "{link} is not relative");
        let file = dir.join(link);
        let size = std::fs::metadata(&file)
            .unwrap_or_else(|e| panic!("{} referenced but missing: {e}", file.display()))
            .len();
        assert!(size <= 1_000_000, "{} is {size} bytes", file.display());
    }

    // A second call finds the finished run and neither runs it again nor changes its outputs.
    let summary_path = dir.join("runs/rotate2d-a/summary.json");
    let before = (
        std::fs::read(&summary_path).unwrap(),
        std::fs::metadata(&summary_path)
            .unwrap()
            .modified()
            .unwrap(),
    );
    std::fs::remove_file(&md_path).unwrap();
    run_ok(&mut reproduce(dir, 3));
    let after = (
        std::fs::read(&summary_path).unwrap(),
        std::fs::metadata(&summary_path)
            .unwrap()
            .modified()
            .unwrap(),
    );
    assert_eq!(before, after, "the finished run was run again");
    assert_eq!(
        std::fs::read_to_string(&md_path).unwrap(),
        md,
        "the markdown depends only on the runs"
    );
}

#[test]
fn a_finished_run_with_a_winner_is_reported_with_its_figures() {
    // A quick run of task A made by hand with a target the quick budget reaches, so that a winner
    // exists; the script must take it as finished (same seed and variant) and report it.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let cfg = dir.join("low-target.toml");
    std::fs::write(
        &cfg,
        "[evaluator]\nbuiltin = \"rotate2d-a\"\n[pipeline]\nc_succ_rate = 0.6\neps_succ = 0.1\n",
    )
    .unwrap();
    let run_dir = dir.join("runs/rotate2d-a");
    let mut run = Command::new(env!("CARGO_BIN_EXE_manifam"));
    run.arg("run")
        .arg(&cfg)
        .args([
            "--quick",
            "--quiet",
            "--seed",
            "0",
            "--threads",
            "2",
            "--out",
        ])
        .arg(&run_dir);
    run_ok(&mut run);
    let summary_text = std::fs::read_to_string(run_dir.join("summary.json")).unwrap();
    run_ok(&mut reproduce(dir, 0));
    assert_eq!(
        std::fs::read_to_string(run_dir.join("summary.json")).unwrap(),
        summary_text,
        "the finished run was run again"
    );

    let md = std::fs::read_to_string(dir.join("REPRODUCTION.md")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&summary_text).unwrap();
    let best = summary["best"]
        .as_object()
        .expect("the low target gives a winner");
    let row = format!("| {} | {} |", best["m"], best["k"]);
    let line = md
        .lines()
        .find(|l| l.starts_with(&row))
        .unwrap_or_else(|| panic!("no row {row}:\n{md}"));
    let ss = best["squared_distance"].as_f64().unwrap();
    assert!(
        line.contains(&format!("**{ss:.1}** | 1.00 |")),
        "the winner's row is not marked: {line}"
    );
    assert!(
        md.contains(&format!(
            "Winner, ours: m = {}, k = {}",
            best["m"], best["k"]
        )),
        "{md}"
    );
    let fewer = if best["m"].as_u64().unwrap() < 13 {
        "ours **yes**"
    } else {
        "ours **no**"
    };
    assert!(md.contains(fewer), "{md}");
    let links = image_links(&md);
    for i in 1..=5 {
        assert!(
            links
                .iter()
                .any(|l| l.ends_with(&format!("rotate2d-a-figure3-{i}.png"))),
            "Figure 3 row {i} missing:\n{md}"
        );
    }
    assert!(
        links
            .iter()
            .any(|l| l.ends_with("rotate2d-a-filmstrip.png")),
        "no filmstrip:\n{md}"
    );
    for link in &links {
        let bytes = std::fs::read(dir.join(link))
            .unwrap_or_else(|e| panic!("{link} referenced but missing: {e}"));
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{link} is not a PNG"
        );
    }
}

#[test]
fn a_finished_run_with_another_seed_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let run_dir = tmp.path().join("runs/rotate2d-a");
    std::fs::create_dir_all(&run_dir).unwrap();
    std::fs::write(
        run_dir.join("summary.json"),
        r#"{"task": "rotate2d-a", "seed": 99, "config": {"pipeline": {"variant": "manifam"}}}"#,
    )
    .unwrap();
    let out = reproduce(tmp.path(), 3).output().expect("python3 starts");
    assert!(
        !out.status.success(),
        "a foreign run must not be reported as this one"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("seed 99") && err.contains("--force"), "{err}");
    let md = std::fs::read_to_string(tmp.path().join("REPRODUCTION.md")).unwrap();
    assert!(
        md.contains("This task's run failed") && md.contains("572.9"),
        "{md}"
    );
}
