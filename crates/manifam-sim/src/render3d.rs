//! Pictures of 3-D hand rollouts: filmstrips (frames side by side, each with a top view above
//! an oblique view) and animated GIFs (the two views side by side) of the fingers, their
//! tendons, the cuboid, the platform and the palm. Written to a temporary name next to the
//! target and renamed, so a reader never sees half a picture.

use crate::error::{Result, SimError};
use crate::hand3d::scene::{Frame, Hand3d};
use nalgebra::{Vector2, Vector3};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Pixels per metre.
const SCALE: f64 = 1400.0;
/// Panel size (pixels) of one view.
const PANEL: (u32, u32) = (260, 230);
const CAPTION: u32 = 22;
const FONT: &str = "manifam-dejavu-3d";

const FINGER_COLOURS: [RGBColor; 3] = [
    RGBColor(66, 114, 196),
    RGBColor(86, 160, 90),
    RGBColor(214, 120, 52),
];

#[derive(Clone, Copy)]
enum View {
    Top,
    Oblique,
}

impl View {
    /// Screen coordinates (m, y up) and depth (larger is nearer) of a world point.
    fn project(self, p: Vector3<f64>) -> (Vector2<f64>, f64) {
        match self {
            View::Top => (Vector2::new(p.x, p.y), p.z),
            View::Oblique => {
                // Turned 30° about z, then looked at from 30° above the horizon, from −y.
                let (s, c) = (30f64.to_radians()).sin_cos();
                let (x, y) = (c * p.x + s * p.y, -s * p.x + c * p.y);
                let (se, ce) = (30f64.to_radians()).sin_cos();
                (Vector2::new(x, ce * p.z + se * y), -y * ce + p.z * se)
            }
        }
    }

    /// Screen pixel of a world point; the view's centre sits at (0, 0, centre_z).
    fn px(self, p: Vector3<f64>) -> (i32, i32) {
        let centre = match self {
            View::Top => Vector2::new(0.0, 0.0),
            View::Oblique => Vector2::new(0.0, 0.045),
        };
        let (q, _) = self.project(p);
        (
            (PANEL.0 as f64 / 2.0 + (q.x - centre.x) * SCALE).round() as i32,
            (PANEL.1 as f64 / 2.0 - (q.y - centre.y) * SCALE).round() as i32,
        )
    }
}

fn err(path: &Path, e: impl std::fmt::Display) -> SimError {
    SimError::Render {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

fn capsule<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    view: View,
    a: Vector3<f64>,
    b: Vector3<f64>,
    r: f64,
    style: ShapeStyle,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (pa, pb) = (view.px(a), view.px(b));
    let (dx, dy) = ((pb.0 - pa.0) as f64, (pb.1 - pa.1) as f64);
    let len = (dx * dx + dy * dy).sqrt().max(1e-9);
    let rp = r * SCALE;
    let (nx, ny) = ((-dy / len * rp) as i32, (dx / len * rp) as i32);
    area.draw(&Polygon::new(
        vec![
            (pa.0 + nx, pa.1 + ny),
            (pb.0 + nx, pb.1 + ny),
            (pb.0 - nx, pb.1 - ny),
            (pa.0 - nx, pa.1 - ny),
        ],
        style,
    ))?;
    area.draw(&Circle::new(pa, rp.round() as i32, style))?;
    area.draw(&Circle::new(pb, rp.round() as i32, style))?;
    Ok(())
}

fn draw_view<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    view: View,
    hand: &Hand3d,
    frame: &Frame,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let p = hand.params();
    // Platform: a 160 × 100 mm patch of the plane z = 0.
    let quad = |pts: [Vector3<f64>; 4]| pts.iter().map(|q| view.px(*q)).collect::<Vec<_>>();
    let (w, d) = (0.08, 0.05);
    area.draw(&Polygon::new(
        quad([
            Vector3::new(-w, -d, 0.0),
            Vector3::new(w, -d, 0.0),
            Vector3::new(w, d, 0.0),
            Vector3::new(-w, d, 0.0),
        ]),
        RGBColor(200, 190, 170).mix(0.6).filled(),
    ))?;
    // Cuboid: its faces, far ones first.
    let c = frame.cuboid;
    let corner = |sx: f64, sy: f64, sz: f64| {
        c.pos
            + c.rot
                .transform_vector(&c.half.component_mul(&Vector3::new(sx, sy, sz)))
    };
    let mut faces: Vec<(f64, [Vector3<f64>; 4])> = Vec::new();
    for a in 0..3 {
        for s in [-1.0, 1.0] {
            let mut pts = [Vector3::zeros(); 4];
            for (k, (u, v)) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                .into_iter()
                .enumerate()
            {
                let mut e = [0.0; 3];
                e[a] = s;
                e[(a + 1) % 3] = u;
                e[(a + 2) % 3] = v;
                pts[k] = corner(e[0], e[1], e[2]);
            }
            let mid = pts.iter().sum::<Vector3<f64>>() / 4.0;
            faces.push((view.project(mid).1, pts));
        }
    }
    faces.sort_by(|x, y| x.0.total_cmp(&y.0));
    for (_, pts) in &faces {
        let poly = quad(*pts);
        area.draw(&Polygon::new(
            poly.clone(),
            RGBColor(150, 100, 60).mix(0.9).filled(),
        ))?;
        let mut edge = poly;
        edge.push(edge[0]);
        area.draw(&PathElement::new(edge, RGBColor(60, 40, 20)))?;
    }
    // Palm: the roof's ridge and the two faces' lower edges through the finger roots.
    let roots: Vec<Vector3<f64>> = frame.fingers.iter().map(|l| l[0]).collect();
    if roots.len() == 3 {
        let (y0, y2, z) = (roots[0].y, roots[2].y, roots[0].z);
        let ridge_z = z + roots[0].y * p.roof_slope.tan();
        let x = 0.06;
        for (ya, za, yb, zb) in [(y0, z, 0.0, ridge_z), (y2, z, 0.0, ridge_z)] {
            area.draw(&Polygon::new(
                quad([
                    Vector3::new(-x, ya, za),
                    Vector3::new(x, ya, za),
                    Vector3::new(x, yb, zb),
                    Vector3::new(-x, yb, zb),
                ]),
                RGBColor(90, 80, 70).mix(0.35).filled(),
            ))?;
        }
    }
    // Fingers (far ones first) with their tendons.
    let mut order: Vec<usize> = (0..frame.fingers.len()).collect();
    let depth = |f: usize| view.project(frame.fingers[f][frame.fingers[f].len() / 2]).1;
    order.sort_by(|&a, &b| depth(a).total_cmp(&depth(b)));
    for f in order {
        let line = &frame.fingers[f];
        let style = FINGER_COLOURS[f % 3].mix(0.55).filled();
        for s in line.windows(2) {
            capsule(area, view, s[0], s[1], p.finger_radius, style)?;
        }
        for t in &frame.tendons[3 * f..3 * f + 3] {
            area.draw(&PathElement::new(
                t.iter().map(|q| view.px(*q)).collect::<Vec<_>>(),
                BLACK.mix(0.7),
            ))?;
        }
    }
    Ok(())
}

fn caption<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        text.to_string(),
        (w as i32 / 2, h as i32 - 3),
        TextStyle::from((FONT, 14).into_font())
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Bottom)),
    ))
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

/// Frames of a filmstrip drawn by [`render`].
pub const FILMSTRIP_FRAMES: usize = 5;

/// Writes an animated GIF of a recorded rollout: the top view left of the oblique one, every
/// recorded frame at 40 ms, the last held for a second; every caption shows the time, the last
/// frames' add `summary`.
pub fn animation_gif(hand: &Hand3d, frames: &[Frame], summary: &str, path: &Path) -> Result<()> {
    if frames.is_empty() {
        return Err(err(path, "the rollout holds no frames: record it"));
    }
    register_font();
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("gif");
    let tmp = path.with_file_name(format!(".render3d.{}.tmp.{ext}", std::process::id()));
    {
        let size = (2 * PANEL.0, PANEL.1 + CAPTION);
        let root = BitMapBackend::gif(&tmp, size, 40)
            .map_err(|e| err(path, e))?
            .into_drawing_area();
        let last = frames.len() - 1;
        for i in (0..frames.len()).chain(std::iter::repeat_n(last, 25)) {
            let frame = &frames[i];
            root.fill(&WHITE).map_err(|e| err(path, e))?;
            let (left, right) = root.split_horizontally(PANEL.0);
            let (top, _) = left.split_vertically(PANEL.1);
            let (oblique, _) = right.split_vertically(PANEL.1);
            draw_view(&top, View::Top, hand, frame).map_err(|e| err(path, e))?;
            draw_view(&oblique, View::Oblique, hand, frame).map_err(|e| err(path, e))?;
            let text = if i == last {
                format!("t = {:.2} s, {summary}", frame.time)
            } else {
                format!("t = {:.2} s", frame.time)
            };
            caption(&root, &text).map_err(|e| err(path, e))?;
            root.present().map_err(|e| err(path, e))?;
        }
    }
    std::fs::rename(&tmp, path).map_err(|e| err(path, e))
}

/// Steps between recorded frames for [`render`]'s pictures: 20 ms of the rollout at the
/// scene's step.
pub fn record_every(hand: &Hand3d) -> usize {
    ((0.02 / hand.params().dt).round() as usize).max(1)
}

/// Draws a recorded rollout of `hand` by the extension of `path`: `.png` a filmstrip of
/// [`FILMSTRIP_FRAMES`] frames, `.gif` an animation. `summary` goes into the last caption.
pub fn render(hand: &Hand3d, frames: &[Frame], summary: &str, path: &Path) -> Result<()> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
    {
        Some(e) if e == "png" => filmstrip_png(hand, frames, summary, path, FILMSTRIP_FRAMES),
        Some(e) if e == "gif" => animation_gif(hand, frames, summary, path),
        _ => Err(err(
            path,
            "unknown picture format: use a .png (filmstrip) or .gif (animation) file name",
        )),
    }
}

/// Writes `count` evenly spaced frames of a recorded rollout side by side, top view above the
/// oblique one; the last frame's caption adds `summary` (e.g. the final angle and axis error).
pub fn filmstrip_png(
    hand: &Hand3d,
    frames: &[Frame],
    summary: &str,
    path: &Path,
    count: usize,
) -> Result<()> {
    if frames.is_empty() {
        return Err(err(path, "the rollout holds no frames: record it"));
    }
    register_font();
    let n = frames.len();
    let count = count.clamp(1, n);
    let picked: Vec<&Frame> = (0..count)
        .map(|i| {
            &frames[if count == 1 {
                n - 1
            } else {
                i * (n - 1) / (count - 1)
            }]
        })
        .collect();
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("png");
    let tmp = path.with_file_name(format!(".render3d.{}.tmp.{ext}", std::process::id()));
    {
        let size = (PANEL.0 * count as u32, 2 * PANEL.1 + CAPTION);
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(path, e))?;
        let columns = root.split_evenly((1, count));
        for (i, (col, frame)) in columns.iter().zip(&picked).enumerate() {
            let (top, rest) = col.split_vertically(PANEL.1);
            let (oblique, _) = rest.split_vertically(PANEL.1);
            draw_view(&top, View::Top, hand, frame).map_err(|e| err(path, e))?;
            draw_view(&oblique, View::Oblique, hand, frame).map_err(|e| err(path, e))?;
            let mut text = format!("t = {:.2} s", frame.time);
            if i + 1 == count {
                text = format!("{text}, {summary}");
            }
            caption(col, &text).map_err(|e| err(path, e))?;
        }
        root.present().map_err(|e| err(path, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks3d::default_hand3d;

    #[test]
    fn a_filmstrip_has_one_column_of_two_views_per_frame() {
        let hand = default_hand3d();
        // A frame every 0.3 s: at 0, 0.3 and 0.6 s (the ramp's end) and the end at rest.
        let every = (0.3 / hand.params().dt).round() as usize;
        let r = hand.rollout(
            &[0.004, 0.0, 0.0, 0.0, 0.0, 0.0, 0.004, 0.0, 0.0],
            Some(every),
        );
        assert_eq!(r.frames.len(), 4, "frames at 0, 0.3, 0.6 s and the end");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("strip.png");
        filmstrip_png(&hand, &r.frames, "test", &path, 3).unwrap();
        let png = std::fs::read(&path).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        // The IHDR chunk: width and height, big-endian.
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        assert_eq!(be(&png[16..20]), 3 * PANEL.0);
        assert_eq!(be(&png[20..24]), 2 * PANEL.1 + CAPTION);
        assert!(png.len() > 20_000, "a drawn picture, not a blank one");
        assert!(filmstrip_png(&hand, &[], "x", &path, 3).is_err());
        // No temporary file is left behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn an_animation_is_a_gif_with_both_views() {
        let hand = default_hand3d();
        let r = hand.rollout(
            &[0.004, 0.0, 0.0, 0.0, 0.0, 0.0, 0.004, 0.0, 0.0],
            Some(200),
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("anim.gif");
        render(&hand, &r.frames, "test", &path).unwrap();
        let gif = std::fs::read(&path).unwrap();
        assert_eq!(&gif[..3], b"GIF");
        // Logical screen size, little-endian: two panels side by side.
        let le = |b: &[u8]| u16::from_le_bytes([b[0], b[1]]) as u32;
        assert_eq!(le(&gif[6..8]), 2 * PANEL.0);
        assert_eq!(le(&gif[8..10]), PANEL.1 + CAPTION);
        assert!(render(&hand, &r.frames, "x", &dir.path().join("a.bmp")).is_err());
        assert!(animation_gif(&hand, &[], "x", &path).is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
