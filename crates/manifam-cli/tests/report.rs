//! `write_report` on a synthetic finished run: content, escaping, geometry, options, determinism.

use approx::assert_abs_diff_eq;
use manifam_cli::report::geometry::Strategies;
#[path = "support/synthetic.rs"]
mod synthetic;

use manifam_cli::report::{write_report, ReportOptions, ASSETS_DIR};
use std::path::Path;

fn synthetic_report(seed: u64, opts: &ReportOptions) -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().unwrap();
    synthetic::write_run(dir.path(), seed).unwrap();
    let out = write_report(dir.path(), opts).unwrap();
    assert_eq!(out, dir.path().join("report.html"));
    let html = std::fs::read_to_string(&out).unwrap();
    (dir, html)
}

/// Values of `attr="…"` in the page.
fn attribute_values<'a>(html: &'a str, attr: &str) -> Vec<&'a str> {
    let needle = format!("{attr}=\"");
    html.match_indices(&needle)
        .map(|(i, _)| {
            let rest = &html[i + needle.len()..];
            &rest[..rest.find('"').unwrap()]
        })
        .collect()
}

fn non_white_fraction(path: &Path) -> f64 {
    let img = image::open(path).unwrap().to_rgb8();
    let non_white = img
        .pixels()
        .filter(|p| p.0.iter().any(|&c| c < 240))
        .count();
    non_white as f64 / (img.width() * img.height()) as f64
}

#[test]
fn report_holds_table2_figure3_strategies_stages_and_config() {
    let (dir, html) = synthetic_report(11, &ReportOptions::default());
    // Table 2: three candidates, one winner, one discarded with its reason.
    assert_eq!(html.matches("<tr class=\"winner\">").count(), 1);
    assert_eq!(html.matches("<tr class=\"discarded\">").count(), 1);
    assert!(html.contains("r fell below 0.05 before reaching 90% success"));
    assert!(
        html.contains("<td>17.2</td>") || html.contains("<td>17.3</td>"),
        "squared distance of (2, 3) missing"
    );
    // Figure 3: five panels, each a drawn PNG beside the page.
    for i in 1..=5 {
        let src = format!("{ASSETS_DIR}/figure3-{i}.png");
        assert!(
            html.contains(&format!("src=\"{src}\"")),
            "{src} not referenced"
        );
        let frac = non_white_fraction(&dir.path().join(&src));
        assert!(frac > 0.03, "{src} is nearly blank ({frac})");
    }
    // One card per Gaussian of the winner, with its scatter and the reason there is no animation.
    assert_eq!(html.matches("<div class=\"card\">").count(), 2);
    assert_eq!(
        html.matches("No animation:").count(),
        1,
        "the reason is the same for every strategy: said once"
    );
    for i in 1..=2 {
        assert!(dir
            .path()
            .join(ASSETS_DIR)
            .join(format!("strategy-{i}-scatter.png"))
            .is_file());
    }
    // Stages, seed and configuration.
    for stage in [
        "stratified",
        "relaxed",
        "refine",
        "variance_search",
        "validate",
        "showcase",
    ] {
        assert!(
            html.contains(&format!(">{stage}</span>")),
            "stage {stage} missing"
        );
    }
    assert!(html.contains("Seed <b>11</b>"));
    assert!(html.contains("target_success_rate"));
}

#[test]
fn strategy_success_rates_count_the_fresh_samples_of_each_gaussian() {
    let (dir, html) = synthetic_report(5, &ReportOptions::default());
    // Recount from samples.csv with the generator's knowledge: the modes are far apart, so each
    // validate sample of the winner belongs to the Gaussian whose mode its (θ₀, θ₁) is nearer.
    // Only the last validation batch is at the winner's r (the first one, at 3r, missed).
    let samples =
        manifam_cli::report::input::Samples::load(&dir.path().join("samples.csv")).unwrap();
    let winner =
        |s: &&manifam_cli::report::input::Sample| s.stage == "validate" && (s.m, s.k) == (2, 2);
    assert_eq!(
        samples
            .rows
            .iter()
            .filter(winner)
            .filter(|s| s.iteration == 0)
            .count(),
        200
    );
    let mut counts = [(0usize, 0usize); 2];
    for s in samples
        .rows
        .iter()
        .filter(winner)
        .filter(|s| s.iteration == 1)
    {
        let near_b = (s.theta[0] - 0.5).hypot(s.theta[1] - 0.45)
            < (s.theta[0] + 0.4).hypot(s.theta[1] + 0.35);
        let c = &mut counts[usize::from(near_b)];
        c.0 += usize::from(s.success);
        c.1 += 1;
    }
    assert_eq!(counts[0].1 + counts[1].1, 500);
    for (ok, n) in counts {
        let cell = format!("{:.1}% ({ok}/{n})", 100.0 * ok as f64 / n as f64);
        assert!(html.contains(&cell), "missing strategy cell {cell}");
    }
}

#[test]
fn hostile_names_and_labels_appear_only_escaped() {
    let (_dir, html) = synthetic_report(3, &ReportOptions::default());
    for hostile in [
        synthetic::HOSTILE_LABEL,
        synthetic::HOSTILE_NAME,
        synthetic::TASK,
    ] {
        assert!(!html.contains(hostile), "raw {hostile:?} in the page");
    }
    assert!(html.contains("&lt;script&gt;alert(1)&lt;/script&gt;"));
    assert!(html.contains("reach&amp;&quot;&#39;&lt;&gt;"));
    assert!(html.contains("two-modes &lt;b&gt;&amp;&lt;/b&gt; &quot;co&quot;"));
    assert!(
        html.contains("missed, &quot;far&quot;"),
        "the CSV-quoted label lost its quoting"
    );
    assert!(!html.to_ascii_lowercase().contains("<script"));
    // Every tag in the page is one the report writes itself.
    let allowed = [
        "!DOCTYPE",
        "html",
        "head",
        "meta",
        "title",
        "style",
        "body",
        "main",
        "h1",
        "h2",
        "h3",
        "p",
        "div",
        "span",
        "b",
        "table",
        "thead",
        "tbody",
        "tr",
        "th",
        "td",
        "figure",
        "figcaption",
        "img",
        "pre",
        "code",
        "footer",
    ];
    for (i, _) in html.match_indices('<') {
        let tag: String = html[i + 1..]
            .trim_start_matches('/')
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '!')
            .collect();
        assert!(
            allowed.contains(&tag.as_str()),
            "unexpected tag <{tag}> at byte {i}"
        );
    }
}

#[test]
fn every_referenced_file_exists_and_nothing_points_off_the_machine() {
    let (dir, html) = synthetic_report(2, &ReportOptions::default());
    let refs: Vec<&str> = attribute_values(&html, "src")
        .into_iter()
        .chain(attribute_values(&html, "href"))
        .collect();
    assert!(refs.len() >= 7, "only {} references", refs.len());
    for r in refs {
        assert!(
            !r.contains("://") && !r.starts_with('/'),
            "non-local reference {r}"
        );
        assert!(dir.path().join(r).is_file(), "{r} does not exist");
    }
}

#[test]
fn the_slice_option_picks_the_plotted_dimensions_and_is_checked() {
    let (_dir, html) = synthetic_report(
        4,
        &ReportOptions {
            slice: Some((2, 3)),
            ..Default::default()
        },
    );
    assert!(html.contains("“lift” (dimension 2) against “twist” (dimension 3)"));
    let dir = tempfile::tempdir().unwrap();
    synthetic::write_run(dir.path(), 4).unwrap();
    let err = write_report(
        dir.path(),
        &ReportOptions {
            slice: Some((1, 4)),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(format!("{err:#}").contains("out of range"), "{err:#}");
}

#[test]
fn the_same_run_gives_byte_identical_reports() {
    let (dir, first) = synthetic_report(8, &ReportOptions::default());
    let png = |name: &str| std::fs::read(dir.path().join(ASSETS_DIR).join(name)).unwrap();
    let (fig, card) = (png("figure3-4.png"), png("strategy-2-scatter.png"));
    write_report(dir.path(), &ReportOptions::default()).unwrap();
    assert_eq!(
        first,
        std::fs::read_to_string(dir.path().join("report.html")).unwrap()
    );
    assert_eq!(fig, png("figure3-4.png"));
    assert_eq!(card, png("strategy-2-scatter.png"));
}

#[test]
fn a_run_without_a_winner_still_renders() {
    let dir = tempfile::tempdir().unwrap();
    synthetic::write_run(dir.path(), 6).unwrap();
    let path = dir.path().join("summary.json");
    let mut summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    summary["best"] = serde_json::Value::Null;
    std::fs::write(&path, summary.to_string()).unwrap();
    std::fs::remove_file(dir.path().join("model.json")).unwrap();
    let html =
        std::fs::read_to_string(write_report(dir.path(), &ReportOptions::default()).unwrap())
            .unwrap();
    assert!(html.contains("No candidate model reached the target success rate"));
    assert!(html.contains("There is no winning family"));
    assert_eq!(html.matches("<tr class=\"winner\">").count(), 0);
    assert!(dir.path().join(ASSETS_DIR).join("figure3-1.png").is_file());
}

#[test]
fn gaussians_map_to_the_slice_through_the_pca_basis() {
    let mut family = synthetic::family(1).unwrap();
    // Rotate the PCA basis in the (θ₀, θ₂) plane so the lift mixes dimensions.
    let (c, s) = (0.6f64, 0.8f64);
    family.pca_components =
        nalgebra::DMatrix::from_row_slice(2, 4, &[c, 0.0, s, 0.0, 0.0, 1.0, 0.0, 0.0]);
    let st = Strategies::new(&family);
    let sigma = family.gmm.components()[0].cov().clone();
    let mu = family.gmm.components()[0].mean().clone();
    let scale = 0.5;
    let g = st.slice(0, (0, 2), scale);
    // θ₀ = 0 + c z₀, θ₂ = 0.1 + s z₀: mean and covariance by hand.
    assert_abs_diff_eq!(g.mean[0], c * mu[0], epsilon = 1e-12);
    assert_abs_diff_eq!(g.mean[1], 0.1 + s * mu[0], epsilon = 1e-12);
    assert_abs_diff_eq!(g.cov[0][0], scale * c * c * sigma[(0, 0)], epsilon = 1e-12);
    assert_abs_diff_eq!(g.cov[0][1], scale * c * s * sigma[(0, 0)], epsilon = 1e-12);
    assert_abs_diff_eq!(g.cov[1][1], scale * s * s * sigma[(0, 0)], epsilon = 1e-12);
    let g = st.slice(1, (0, 1), 1.0);
    let sigma1 = family.gmm.components()[1].cov();
    assert_abs_diff_eq!(g.cov[0][1], c * sigma1[(0, 1)], epsilon = 1e-12);
    assert_abs_diff_eq!(g.cov[1][1], sigma1[(1, 1)], epsilon = 1e-12);
}

#[test]
fn samples_are_assigned_to_the_gaussian_that_produced_them() {
    let family = synthetic::family(1).unwrap();
    let st = Strategies::new(&family);
    // The modes' means, and points a little off them, belong to their own Gaussians.
    for (i, (centre, _)) in [([-0.4, -0.35], 0.3), ([0.5, 0.45], 0.22)]
        .into_iter()
        .enumerate()
    {
        for (dx, dy) in [(0.0, 0.0), (0.05, -0.04), (-0.06, 0.05)] {
            assert_eq!(st.assign(&[centre[0] + dx, centre[1] + dy, 0.1, -0.2]), i);
        }
    }
    // Halfway between, the heavier and wider Gaussian 0 wins.
    assert_eq!(st.assign(&[0.05, 0.05, 0.1, -0.2]), 0);
}

#[test]
fn tasks_without_a_simulator_say_why_there_is_no_animation() {
    use manifam_cli::report::rollouts::{rollout_media, RolloutMedia};
    let dir = tempfile::tempdir().unwrap();
    let theta = vec![0.0; 6];
    match rollout_media(
        Some("ring6"),
        None,
        Some(&theta),
        std::slice::from_ref(&theta),
        dir.path(),
        "s",
    )
    .unwrap()
    {
        RolloutMedia::Unavailable(why) => {
            assert!(why.contains("“ring6” is not a simulated hand"), "{why}")
        }
        other => panic!("{other:?}"),
    }
    match rollout_media(
        None,
        None,
        Some(&theta),
        std::slice::from_ref(&theta),
        dir.path(),
        "s",
    )
    .unwrap()
    {
        RolloutMedia::Unavailable(why) => assert!(why.contains("external evaluator"), "{why}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "nothing is drawn for them"
    );
}

#[test]
fn the_simulated_hand_gets_a_filmstrip_and_an_animation() {
    use image::AnimationDecoder as _;
    use manifam_cli::report::rollouts::{rollout_media, RolloutMedia};
    let tasks = manifam_sim::tasks::builtin_tasks();
    let rest = manifam_sim::tasks::Rotate2d::rest_theta(tasks[0].space());
    let mut nudged = rest.clone();
    nudged[6] += 0.004;
    let dir = tempfile::tempdir().unwrap();
    let media = rollout_media(
        Some("rotate2d-a"),
        None,
        Some(&rest),
        &[rest.clone(), nudged],
        dir.path(),
        "strategy-1",
    )
    .unwrap();
    let RolloutMedia::Pictures {
        filmstrip,
        overlay,
        overlay_caption,
    } = media
    else {
        panic!("{media:?}")
    };
    assert_eq!(overlay_caption, None, "the 2-D hand overlays its samples");
    assert_eq!(filmstrip, dir.path().join("strategy-1-filmstrip.png"));
    let strip = image::open(&filmstrip).unwrap();
    assert!(
        strip.width() > 4 * strip.height(),
        "a filmstrip is a row of frames: {}×{}",
        strip.width(),
        strip.height()
    );
    let gif = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(&overlay).unwrap(),
    ))
    .unwrap();
    assert!(
        gif.into_frames().count() > 10,
        "the overlay is an animation"
    );
}

#[test]
fn the_3d_hand_gets_a_filmstrip_and_an_animation_of_its_success() {
    use image::AnimationDecoder as _;
    use manifam_cli::report::rollouts::{rollout_media, RolloutMedia};
    let theta = [0.004, 0.0, 0.0, 0.0, 0.0, 0.0, 0.004, 0.0, 0.0];
    let dir = tempfile::tempdir().unwrap();
    let media = rollout_media(
        Some("rotate3d"),
        None,
        Some(&theta),
        &[theta.to_vec()],
        dir.path(),
        "strategy-2",
    )
    .unwrap();
    let RolloutMedia::Pictures {
        filmstrip,
        overlay,
        overlay_caption,
    } = media
    else {
        panic!("{media:?}")
    };
    assert!(overlay_caption.is_some());
    let strip = image::open(&filmstrip).unwrap();
    assert!(
        strip.width() > 2 * strip.height(),
        "a filmstrip is a row of frames: {}×{}",
        strip.width(),
        strip.height()
    );
    let gif = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(&overlay).unwrap(),
    ))
    .unwrap();
    assert!(gif.into_frames().count() > 10, "an animation");
    // A θ of the wrong length is explained, not drawn.
    match rollout_media(
        Some("rotate3d"),
        None,
        Some(&[0.0; 4]),
        &[],
        dir.path(),
        "x",
    )
    .unwrap()
    {
        RolloutMedia::Unavailable(why) => assert!(why.contains("9 values"), "{why}"),
        other => panic!("{other:?}"),
    }
}
