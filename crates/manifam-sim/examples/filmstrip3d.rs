//! A filmstrip of one `rotate3d` rollout (top and oblique views).
//!
//! `cargo run --release -p manifam-sim --example filmstrip3d -- OUT.png [θ in mm, 9 values]`
use manifam_sim::tasks3d::{axis_error, default_hand3d, Rotate3d};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let out = args
        .get(1)
        .map(String::as_str)
        .unwrap_or("rotate3d-filmstrip.png");
    let theta: Vec<f64> = if args.len() >= 11 {
        args[2..11]
            .iter()
            .map(|s| s.parse::<f64>().unwrap() * 1e-3)
            .collect()
    } else {
        // A success of the uniform sample in docs/hand3d.md.
        [10.0, 0.9, 0.5, 2.0, 9.0, 11.8, 14.2, 2.5, 10.9]
            .iter()
            .map(|x| x * 1e-3)
            .collect()
    };
    let hand = default_hand3d();
    let task = Rotate3d::paper_tasks(hand.clone()).remove(0);
    let (o, r) = task.record(&theta, Some(50));
    let summary = format!(
        "{:.1}°, ‖â − ẑ‖ = {:.2}, {}",
        r.angle_deg,
        axis_error(&r),
        o.display_label()
    );
    manifam_sim::render3d::filmstrip_png(&hand, &r.frames, &summary, out.as_ref(), 5).unwrap();
    println!("{out}: {summary}");
}
