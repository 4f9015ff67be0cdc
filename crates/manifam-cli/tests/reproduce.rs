//! `scripts/reproduce.py` on the real binary: a quick run of the paper's task A, the markdown it
//! writes beside the paper's Table 2, and a second call that resumes instead of running again;
//! then the whole document (both variants and the 3-D section) assembled from finished runs.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

/// `python3 scripts/reproduce.py --quick --tasks a --variant manifam --seed SEED` into `dir`: the
/// default variant only, as a real run of the paper variant would double the time.
fn reproduce(dir: &Path, seed: u64) -> Command {
    reproduce_tasks(dir, seed, &["--tasks", "a", "--variant", "manifam"])
}

/// `python3 scripts/reproduce.py --quick --seed SEED ARGS` into `dir`.
fn reproduce_tasks(dir: &Path, seed: u64, args: &[&str]) -> Command {
    let mut c = Command::new("python3");
    c.arg(repo_root().join("scripts/reproduce.py"))
        .arg("--out")
        .arg(dir.join("runs"))
        .arg("--manifam")
        .arg(env!("CARGO_BIN_EXE_manifam"))
        .args(["--quick", "--threads", "2", "--seed", &seed.to_string()])
        .args(args)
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

#[test]
fn a_paper_variant_run_where_the_default_belongs_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let run_dir = tmp.path().join("runs/rotate2d-a");
    std::fs::create_dir_all(&run_dir).unwrap();
    std::fs::write(
        run_dir.join("summary.json"),
        r#"{"task": "rotate2d-a", "seed": 3, "config": {"pipeline": {"variant": "paper"}}}"#,
    )
    .unwrap();
    let out = reproduce(tmp.path(), 3).output().expect("python3 starts");
    assert!(!out.status.success(), "a paper run reported as the default");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("variant paper") && err.contains("rotate2d-a-paper"),
        "the message must say where the paper variant's run belongs: {err}"
    );
}

/// Finished runs kept as fixtures (`tests/fixtures/reproduce/RUN/summary.json`, from real quick
/// runs), one per task and variant of the document.
const FIXTURE_RUNS: [(&str, &str, &str); 4] = [
    ("rotate2d-a-paper", "Task A", "paper"),
    ("rotate2d-a", "Task A", "manifam"),
    ("rotate3d-paper", "The 3-D task", "paper"),
    ("rotate3d", "The 3-D task", "manifam"),
];

/// The smallest valid PNG (one grey pixel), standing in for a report's pictures.
const TINY_PNG: &[u8] = b"\x89PNG\r\n\x1a\n\x00\x00\x00\x0dIHDR\x00\x00\x00\x01\x00\x00\x00\x01\x08\x00\x00\x00\x00\x3a\x7e\x9b\x55\x00\x00\x00\x0aIDAT\x78\x9c\x63\x68\x00\x00\x00\x82\x00\x81\x77\xcd\x72\xb6\x00\x00\x00\x00IEND\xae\x42\x60\x82";

/// Copies a fixture run into `runs/NAME` as the script leaves a finished quick run: its summary,
/// marker, and a report (newer than the summary, so it is not made again) with pictures.
fn finished_run(runs: &Path, name: &str, variant: &str) -> serde_json::Value {
    let fixture = repo_root()
        .join("crates/manifam-cli/tests/fixtures/reproduce")
        .join(name);
    let dir = runs.join(name);
    std::fs::create_dir_all(dir.join("report_files")).unwrap();
    std::fs::copy(fixture.join("summary.json"), dir.join("summary.json")).unwrap();
    std::fs::write(
        dir.join("reproduce.json"),
        format!(r#"{{"seed": 0, "variant": "{variant}", "quick": true}}"#),
    )
    .unwrap();
    for i in 1..=5 {
        std::fs::write(dir.join(format!("report_files/figure3-{i}.png")), TINY_PNG).unwrap();
    }
    std::fs::write(dir.join("report_files/strategy-1-filmstrip.png"), TINY_PNG).unwrap();
    std::fs::write(dir.join("report.html"), "<html></html>").unwrap();
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The part of `md` under the heading line `heading`, up to the next heading of its level or above.
fn section<'a>(md: &'a str, heading: &str) -> &'a str {
    let level = heading.chars().take_while(|&c| c == '#').count();
    let start = md
        .find(&format!("\n{heading}\n"))
        .unwrap_or_else(|| panic!("no heading {heading}:\n{md}"))
        + 1;
    let body = &md[start + heading.len()..];
    let end = body
        .match_indices("\n#")
        .find(|(i, _)| {
            let hashes = body[i + 1..].chars().take_while(|&c| c == '#').count();
            hashes <= level && body[i + 1 + hashes..].starts_with(' ')
        })
        .map_or(body.len(), |(i, _)| i);
    &md[start..start + heading.len() + end]
}

/// The paper's Table 2 rows of `task`, as `| m | k | r | SS |` prefixes (scripts/paper_table2.json).
fn paper_rows(task: &str) -> (serde_json::Value, Vec<String>) {
    let paper: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(repo_root().join("scripts/paper_table2.json")).unwrap(),
    )
    .unwrap();
    let (sim, entry) = paper["simulations"]
        .as_array()
        .unwrap()
        .iter()
        .find_map(|s| {
            let t = s["tasks"].as_array()?.iter().find(|t| t["task"] == task)?;
            Some((s.clone(), t.clone()))
        })
        .unwrap_or_else(|| panic!("{task} is not in paper_table2.json"));
    let rows = entry["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            format!(
                "| {} | {} | {:?} | ",
                r["m"],
                r["k"],
                r["r"].as_f64().unwrap()
            )
        })
        .collect();
    let mut out = entry.clone();
    out["simulation"] = sim;
    (out, rows)
}

#[test]
fn both_variants_and_the_3d_section_are_assembled_from_finished_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let summaries: Vec<serde_json::Value> = FIXTURE_RUNS
        .iter()
        .map(|(name, _, variant)| finished_run(&dir.join("runs"), name, variant))
        .collect();
    // No run or report is made: every run is finished and reported.
    run_ok(&mut reproduce_tasks(dir, 0, &["--tasks", "a,3d"]));
    let md = std::fs::read_to_string(dir.join("REPRODUCTION.md")).unwrap();
    assert!(
        md.contains("Generated by `python3 scripts/reproduce.py --out DIR --seed 0 --threads 2 --quick --tasks a,3d`"),
        "{md}"
    );
    assert!(!md.contains("run failed"), "{md}");

    // The 3-D paper numbers (§4.2, Table 2's last rows) are in the table file.
    let (paper3d, rows3d) = paper_rows("rotate3d");
    let ss3d: Vec<f64> = paper3d["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["ss"].as_f64().unwrap())
        .collect();
    assert_eq!(ss3d, [0.203, 0.059, 0.089]);
    assert_eq!(
        rows3d,
        ["| 3 | 5 | 0.5 | ", "| 5 | 5 | 0.4 | ", "| 5 | 3 | 0.7 | "]
    );
    assert_eq!(paper3d["best"], serde_json::json!({"m": 5, "k": 5}));
    // Figure 3's model rows: 100 fresh samples in the 3-D column, 1,000 in the 2-D ones (§4.3).
    assert_eq!(paper3d["simulation"]["figure3_model_samples"], 100);
    assert_eq!(
        paper_rows("rotate2d-a").0["simulation"]["figure3_model_samples"],
        1000
    );

    // Sections in order: task A then 3-D, each with the paper variant before the default.
    let headings: Vec<&str> = md
        .lines()
        .filter(|l| l.starts_with("## ") || l.starts_with("### "))
        .collect();
    let position = |h: &str| {
        headings
            .iter()
            .position(|l| *l == h)
            .unwrap_or_else(|| panic!("no heading {h}: {headings:?}"))
    };
    let task_a = "## Task A: `rotate2d-a`, rotation by 18–54° (§4.1, Table 2)";
    let task_3d = "## The 3-D task: `rotate3d`, rotation by 18–36° (§4.2, Table 2)";
    let order = [
        position(task_a),
        position("### Task A, `paper` variant"),
        position("### Task A, default variant"),
        position(task_3d),
        position("### The 3-D task, `paper` variant"),
        position("### The 3-D task, default variant"),
        position("## Discussion"),
    ];
    assert!(order.windows(2).all(|w| w[0] < w[1]), "{headings:?}");

    let summary_table = section(&md, "## Summary");
    for ((name, label, variant), summary) in FIXTURE_RUNS.iter().zip(&summaries) {
        let task = summary["task"].as_str().unwrap();
        assert!(name.starts_with(task), "fixture {name} holds {task}");
        assert_eq!(summary["config"]["pipeline"]["variant"], *variant);
        let (paper, paper_prefixes) = paper_rows(task);
        let title = if *variant == "paper" {
            "`paper` variant"
        } else {
            "default variant"
        };
        let part = section(&md, &format!("### {label}, {title}"));

        // A summary row per task and variant.
        let row = format!("| {label} (`{task}`) | {title} |");
        let line = summary_table
            .lines()
            .find(|l| l.starts_with(&row))
            .unwrap_or_else(|| panic!("no summary row {row}:\n{summary_table}"));
        assert!(
            line.contains(&grouped(summary["evaluations"].as_u64().unwrap())),
            "{line}"
        );

        // The paper's rows beside ours, ours from this run alone.
        assert!(part.contains(&format!("Run `{name}`")), "{part}");
        for prefix in &paper_prefixes {
            assert!(
                part.lines().any(|l| l.starts_with(prefix)),
                "no paper row {prefix}:\n{part}"
            );
        }
        for c in summary["candidates"].as_array().unwrap() {
            let (r, ss) = (c["r"].as_f64().unwrap(), c["squared_distance"].as_f64());
            let row = format!("| {} | {} |", c["m"], c["k"]);
            let line = part
                .lines()
                .find(|l| l.starts_with(&row))
                .unwrap_or_else(|| panic!("no row {row} in {name}:\n{part}"));
            if let Some(ss) = ss {
                let (plain, bold) = (
                    format!("| {r:.3} | {ss:.1} |"),
                    format!("| {r:.3} | **{ss:.1}** |"),
                );
                assert!(
                    line.contains(&plain) || line.contains(&bold),
                    "{name}: {line} lacks {plain}"
                );
            }
            assert!(
                line.ends_with(&format!(
                    "| {} |",
                    grouped(c["evaluations"].as_u64().unwrap())
                )),
                "{line}"
            );
        }
        let best = summary["best"]
            .as_object()
            .expect("the fixture runs have winners");
        assert!(
            part.contains(&format!(
                "Winner, ours: m = {}, k = {}",
                best["m"], best["k"]
            )),
            "{part}"
        );
        let stages = summary["stages"].as_array().unwrap();
        let initial: u64 = stages
            .iter()
            .filter(|s| s["stage"] == "stratified" || s["stage"] == "relaxed")
            .map(|s| s["successes"].as_u64().unwrap())
            .sum();
        let initial_row = format!(
            "| initial (stratified + relaxed) | {} | {} |",
            grouped(paper["initial_successes"].as_u64().unwrap()),
            grouped(initial)
        );
        let final_row = format!(
            "| final (whole run) | {} | {} | {} |",
            grouped(paper["final_successes"].as_u64().unwrap()),
            grouped(summary["successes"].as_u64().unwrap()),
            grouped(summary["evaluations"].as_u64().unwrap())
        );
        assert!(
            part.contains(&initial_row) && part.contains(&final_row),
            "{part}"
        );
        let sim = &paper["simulation"];
        for hours in [&sim["hours_initial"], &sim["hours_per_model"]] {
            assert!(
                part.contains(&format!("about {hours} h")),
                "{name}: no paper time {hours}:\n{part}"
            );
        }
        // §5.1's fewer-than-13-dimensions check belongs to the 2-D tasks.
        assert_eq!(
            part.contains("Fewer than 13 dimensions"),
            task.starts_with("rotate2d"),
            "{part}"
        );

        // Figure 3 as the paper draws it for this simulation, and a filmstrip, from this run.
        let samples = sim["figure3_model_samples"].as_u64().unwrap();
        assert!(
            part.contains(&format!("--model-samples {samples}`")),
            "{part}"
        );
        let links = image_links(part);
        let mut expected: Vec<String> = (1..=5)
            .map(|i| format!("docs/reproduction/{name}-figure3-{i}.png"))
            .collect();
        expected.push(format!("docs/reproduction/{name}-filmstrip.png"));
        assert_eq!(links, expected, "{name}");
        for link in &links {
            assert_eq!(std::fs::read(dir.join(link)).unwrap(), TINY_PNG, "{link}");
        }
    }
    assert_eq!(
        section(
            &md,
            "## The 3-D task: `rotate3d`, rotation by 18–36° (§4.2, Table 2)"
        )
        .matches("| 5 | 5 | 0.4 | **0.059** | 1.00 |")
        .count(),
        2,
        "the paper's 3-D winner, bold, beside each variant:\n{md}"
    );
    for fact in [
        "- Task A, `paper` variant:",
        "- Task A, default variant:",
        "- The 3-D task, `paper` variant:",
        "- The 3-D task, default variant:",
    ] {
        assert!(
            section(&md, "### Differences found by the script").contains(fact),
            "no {fact}:\n{md}"
        );
    }
}

#[test]
fn a_full_run_is_not_reported_as_a_quick_one() {
    let tmp = tempfile::tempdir().unwrap();
    let run_dir = tmp.path().join("runs/rotate2d-a");
    std::fs::create_dir_all(&run_dir).unwrap();
    std::fs::write(
        run_dir.join("summary.json"),
        r#"{"task": "rotate2d-a", "seed": 3, "config": {"pipeline": {"variant": "manifam"}}}"#,
    )
    .unwrap();
    std::fs::write(
        run_dir.join("reproduce.json"),
        r#"{"seed": 3, "variant": "manifam", "quick": false}"#,
    )
    .unwrap();
    let out = reproduce(tmp.path(), 3).output().expect("python3 starts");
    assert!(!out.status.success(), "a full run reported as a quick one");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("made without --quick"), "{err}");
}
