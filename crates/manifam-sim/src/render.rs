//! Pictures of hand rollouts: a filmstrip PNG (frames side by side, like Figure 5 of the paper),
//! an animated GIF of one rollout, and a GIF of several rollouts overlaid.
//!
//! Drawn: the palm, the three fingers as capsule chains, the rod (a box), contact points (red), the tip
//! targets (crosses) and the two Bézier target paths (dotted). Files are written to a temporary
//! name next to the target and renamed, so a reader never sees half a picture.

use crate::error::{Result, SimError};
use crate::hand2d::{bezier, control_points, Frame, Trajectory};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

/// Pixels per metre.
const SCALE: f64 = 1500.0;
/// The drawn region of the hand frame (m): x ∈ [−0.11, 0.11], y ∈ [−0.01, 0.15].
const VIEW: [f64; 4] = [-0.11, 0.11, -0.012, 0.148];
const FONT: &str = "manifam-dejavu";

fn frame_size() -> (u32, u32) {
    (
        ((VIEW[1] - VIEW[0]) * SCALE) as u32,
        ((VIEW[3] - VIEW[2]) * SCALE) as u32 + 22,
    )
}

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The shipped font; registration only fails for a corrupt file, then text is skipped.
        let _ = plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            include_bytes!("../../../assets/fonts/DejaVuSans.ttf"),
        );
    });
}

fn err(path: &Path, e: impl std::fmt::Display) -> SimError {
    SimError::Render {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// A temporary sibling of `path` with the same extension (the backend picks the format by it).
fn temp_path(path: &Path) -> PathBuf {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("png");
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("render");
    path.with_file_name(format!(".{stem}.{}.tmp.{ext}", std::process::id()))
}

fn finish(tmp: &Path, path: &Path) -> Result<()> {
    std::fs::rename(tmp, path).map_err(|e| err(path, e))
}

fn px(p: [f64; 2]) -> (i32, i32) {
    (
        ((p[0] - VIEW[0]) * SCALE).round() as i32,
        ((VIEW[3] - p[1]) * SCALE).round() as i32,
    )
}

const FINGER_COLOURS: [RGBColor; 3] = [
    RGBColor(66, 114, 196),
    RGBColor(150, 150, 150),
    RGBColor(214, 120, 52),
];

fn draw_capsule<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    a: [f64; 2],
    b: [f64; 2],
    r: f64,
    style: ShapeStyle,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = (dx * dx + dy * dy).sqrt().max(1e-12);
    let (nx, ny) = (-dy / len * r, dx / len * r);
    let poly = vec![
        px([a[0] + nx, a[1] + ny]),
        px([b[0] + nx, b[1] + ny]),
        px([b[0] - nx, b[1] - ny]),
        px([a[0] - nx, a[1] - ny]),
    ];
    area.draw(&Polygon::new(poly, style))?;
    let rp = (r * SCALE).round() as i32;
    area.draw(&Circle::new(px(a), rp, style))?;
    area.draw(&Circle::new(px(b), rp, style))?;
    Ok(())
}

/// Draws one frame of `traj` (alpha < 1 for overlays); `paths` adds the Bézier paths.
fn draw_frame<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    traj: &Trajectory,
    frame: &Frame,
    alpha: f64,
    paths: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    // Palm.
    area.draw(&Rectangle::new(
        [px([VIEW[0], 0.0]), px([VIEW[1], VIEW[2]])],
        RGBColor(90, 80, 70).mix(0.35).filled(),
    ))?;
    if paths {
        let (cl, cr) = control_points(&traj.theta);
        for (cp, col) in [(cl, FINGER_COLOURS[0]), (cr, FINGER_COLOURS[2])] {
            for i in 0..=40 {
                let (p, _) = bezier(&cp, i as f64 / 40.0);
                area.draw(&Circle::new(px(p), 1, col.mix(0.7).filled()))?;
            }
        }
    }
    for (f, line) in frame.fingers.iter().enumerate() {
        let style = FINGER_COLOURS[f].mix(0.85 * alpha).filled();
        for w in line.windows(2) {
            draw_capsule(area, w[0], w[1], traj.finger_radius, style)?;
        }
    }
    // The rod: a box, its four corners from the pose.
    let [x, y, beta] = frame.rod;
    let (e, n) = ([beta.cos(), beta.sin()], [-beta.sin(), beta.cos()]);
    let (a, b) = (traj.rod_half_length, traj.rod_half_width);
    let box_corners = [(-a, -b), (a, -b), (a, b), (-a, b)]
        .map(|(u, v)| px([x + u * e[0] + v * n[0], y + u * e[1] + v * n[1]]));
    area.draw(&Polygon::new(
        box_corners.to_vec(),
        RGBColor(40, 40, 40).mix(0.9 * alpha).filled(),
    ))?;
    for c in &frame.contacts {
        area.draw(&Circle::new(px(*c), 3, RED.mix(alpha).filled()))?;
    }
    for (t, col) in frame
        .targets
        .iter()
        .zip([FINGER_COLOURS[0], FINGER_COLOURS[2]])
    {
        let (cx, cy) = px(*t);
        let style = col.mix(alpha).stroke_width(2);
        area.draw(&PathElement::new(
            vec![(cx - 5, cy - 5), (cx + 5, cy + 5)],
            style,
        ))?;
        area.draw(&PathElement::new(
            vec![(cx - 5, cy + 5), (cx + 5, cy - 5)],
            style,
        ))?;
    }
    Ok(())
}

fn caption<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, h) = area.dim_in_pixel();
    let style = TextStyle::from((FONT, 15).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Bottom));
    area.draw(&Text::new(
        text.to_string(),
        (w as i32 / 2, h as i32 - 3),
        style,
    ))
}

fn pick_frames(traj: &Trajectory, count: usize) -> Vec<&Frame> {
    let n = traj.frames.len();
    if n == 0 {
        return Vec::new();
    }
    let count = count.clamp(1, n);
    (0..count)
        .map(|i| {
            &traj.frames[if count == 1 {
                n - 1
            } else {
                i * (n - 1) / (count - 1)
            }]
        })
        .collect()
}

/// Writes `count` evenly spaced frames of `traj` side by side as a PNG.
pub fn filmstrip_png(traj: &Trajectory, path: &Path, count: usize) -> Result<()> {
    if traj.frames.is_empty() {
        return Err(err(
            path,
            "the trajectory holds no frames: record the rollout",
        ));
    }
    register_font();
    let frames = pick_frames(traj, count);
    let (fw, fh) = frame_size();
    let tmp = temp_path(path);
    {
        let root = BitMapBackend::new(&tmp, (fw * frames.len() as u32, fh)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(path, e))?;
        let panels = root.split_evenly((1, frames.len()));
        for (i, (panel, frame)) in panels.iter().zip(&frames).enumerate() {
            draw_frame(panel, traj, frame, 1.0, true).map_err(|e| err(path, e))?;
            let mut text = format!("t = {:.2} s", frame.time);
            if i + 1 == frames.len() {
                text.push_str(&format!(
                    ", β = {:.0}°, {}",
                    traj.states.last().map(|s| s[8].to_degrees()).unwrap_or(0.0),
                    traj.label
                ));
            }
            caption(panel, &text).map_err(|e| err(path, e))?;
            panel
                .draw(&PathElement::new(
                    vec![(fw as i32 - 1, 0), (fw as i32 - 1, fh as i32)],
                    BLACK.mix(0.3),
                ))
                .map_err(|e| err(path, e))?;
        }
        root.present().map_err(|e| err(path, e))?;
    }
    finish(&tmp, path)
}

/// Writes an animated GIF of one rollout (every second recorded frame).
pub fn animation_gif(traj: &Trajectory, path: &Path) -> Result<()> {
    overlay_gif(std::slice::from_ref(traj), path)
}

/// Writes an animated GIF of several rollouts drawn over each other (translucent when more than
/// one), e.g. several sampled rollouts of one strategy. Shorter rollouts hold their last frame.
pub fn overlay_gif(trajs: &[Trajectory], path: &Path) -> Result<()> {
    if trajs.is_empty() || trajs.iter().any(|t| t.frames.is_empty()) {
        return Err(err(
            path,
            "give at least one recorded trajectory with frames",
        ));
    }
    register_font();
    let n = trajs.iter().map(|t| t.frames.len()).max().unwrap_or(0);
    let alpha = if trajs.len() == 1 {
        1.0
    } else {
        (1.5 / trajs.len() as f64).clamp(0.15, 0.6)
    };
    let tmp = temp_path(path);
    {
        let root = BitMapBackend::gif(&tmp, frame_size(), 40)
            .map_err(|e| err(path, e))?
            .into_drawing_area();
        for i in (0..n).step_by(2).chain(std::iter::once(n - 1)) {
            root.fill(&WHITE).map_err(|e| err(path, e))?;
            for t in trajs {
                let f = &t.frames[i.min(t.frames.len() - 1)];
                draw_frame(&root, t, f, alpha, trajs.len() == 1).map_err(|e| err(path, e))?;
            }
            let t0 = &trajs[0].frames[i.min(trajs[0].frames.len() - 1)];
            let text = if trajs.len() == 1 {
                format!("t = {:.2} s  {}", t0.time, trajs[0].label)
            } else {
                format!("t = {:.2} s  {} rollouts", t0.time, trajs.len())
            };
            caption(&root, &text).map_err(|e| err(path, e))?;
            root.present().map_err(|e| err(path, e))?;
        }
    }
    finish(&tmp, path)
}

/// Renders by extension: `.png` a six-frame filmstrip, `.gif` an animation.
pub fn render(traj: &Trajectory, path: &Path) -> Result<()> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
    {
        Some(e) if e == "png" => filmstrip_png(traj, path, 6),
        Some(e) if e == "gif" => animation_gif(traj, path),
        _ => Err(err(
            path,
            "unknown picture format: use a .png (filmstrip) or .gif (animation) file name",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::default_hand;

    fn trajectory() -> Trajectory {
        let hand = default_hand();
        let [l, r] = hand.rest_tips();
        let up = [r[0], r[1] + 0.01];
        let theta: Vec<f64> = [l, l, l, l, r, r, up, up]
            .iter()
            .flatten()
            .copied()
            .collect();
        hand.rollout(&theta, true).trajectory.unwrap()
    }

    #[test]
    fn writes_a_filmstrip_png_and_gifs_atomically() {
        let dir = tempfile::tempdir().unwrap();
        let tr = trajectory();
        let png = dir.path().join("strip.png");
        filmstrip_png(&tr, &png, 4).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        // Width = 4 frames: read it from the IHDR chunk.
        let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        assert_eq!(width, 4 * frame_size().0);
        let gif = dir.path().join("anim.gif");
        render(&tr, &gif).unwrap();
        assert_eq!(&std::fs::read(&gif).unwrap()[..3], b"GIF");
        let over = dir.path().join("over.gif");
        overlay_gif(&[tr.clone(), tr.clone()], &over).unwrap();
        assert_eq!(&std::fs::read(&over).unwrap()[..3], b"GIF");
        // Only the three pictures remain: no temporary files.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 3);
    }

    #[test]
    fn rejects_unknown_extensions_and_empty_input() {
        let dir = tempfile::tempdir().unwrap();
        let tr = trajectory();
        assert!(render(&tr, &dir.path().join("x.bmp")).is_err());
        assert!(overlay_gif(&[], &dir.path().join("x.gif")).is_err());
    }
}
