//! Plots with plotters and the shipped font.
//!
//! Rendering never touches system fonts: DejaVu Sans (shipped in `assets/fonts`, licence beside it)
//! is compiled in and registered with plotters' `ab_glyph` text backend under the family
//! [`FONT`] the first time anything is drawn.
//!
//! Colours follow one [`LabelColours`] map per report, so a failure label has the same colour in
//! every figure. Gaussians are drawn as their 1σ and 2σ ellipses: for a 2 × 2 covariance Σ with
//! eigenpairs (λₖ, uₖ), the n-σ ellipse is μ + n(√λ₁ cos t · u₁ + √λ₂ sin t · u₂), t ∈ [0, 2π),
//! the set of points at Mahalanobis distance n from μ.

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::path::Path;
use std::sync::OnceLock;

/// The font family name every plot uses.
pub const FONT: &str = "sans-serif";

static FONT_BYTES: &[u8] = include_bytes!("../../../../assets/fonts/DejaVuSans.ttf");

/// Registers the shipped font with plotters (once per process; later calls are free).
pub fn ensure_font() -> Result<()> {
    static REGISTERED: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            // One face serves every style so that no style request falls through to a missing font.
            for style in [
                FontStyle::Normal,
                FontStyle::Bold,
                FontStyle::Italic,
                FontStyle::Oblique,
            ] {
                register_font(FONT, style, FONT_BYTES).map_err(|_| {
                    "the shipped DejaVu Sans font is not a valid TrueType file".to_string()
                })?;
            }
            Ok(())
        })
        .clone()
        .map_err(|e| anyhow!(e))
}

/// Colour of successful samples without a label of their own.
pub const SUCCESS: RGBColor = RGBColor(0x2e, 0x9e, 0x44);
/// Colour of earlier-stage data drawn under new data.
pub const CARRIED: RGBColor = RGBColor(0xb8, 0xbc, 0xc4);
/// Colour of failure labels beyond the palette.
pub const OTHER: RGBColor = RGBColor(0x7f, 0x7f, 0x7f);
/// Colour of Gaussian ellipses and their numbers.
pub const ELLIPSE: RGBColor = RGBColor(0x1a, 0x1a, 0x2e);

/// Failure colours (Tableau 10 without its green and grey, which mean success and "other").
const FAILURE_PALETTE: [RGBColor; 8] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
    RGBColor(0xe3, 0x77, 0xc2),
    RGBColor(0xbc, 0xbd, 0x22),
    RGBColor(0x17, 0xbe, 0xcf),
];

/// Additional success-label colours (greens), for evaluators that label their successes.
const SUCCESS_PALETTE: [RGBColor; 3] = [
    SUCCESS,
    RGBColor(0x00, 0x6d, 0x2c),
    RGBColor(0x74, 0xc4, 0x76),
];

/// One entry of a [`LabelColours`] legend.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelEntry {
    /// The label as shown (user text; escape it before putting it in markup).
    pub label: String,
    /// Whether the label belongs to successful samples.
    pub success: bool,
    /// Samples with this label over the whole run.
    pub count: u64,
    /// Its colour.
    pub colour: RGBColor,
}

/// A fixed label → colour map for one report: successes in greens, failure labels in the palette
/// by decreasing frequency (ties by name), labels beyond the palette in grey.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LabelColours {
    entries: Vec<LabelEntry>,
}

impl LabelColours {
    /// Builds the map from (label, success, count) triples; repeated labels are merged.
    pub fn new<'a>(counts: impl IntoIterator<Item = (&'a str, bool, u64)>) -> LabelColours {
        let mut merged: Vec<(String, bool, u64)> = Vec::new();
        for (label, success, count) in counts {
            match merged
                .iter_mut()
                .find(|(l, s, _)| l == label && *s == success)
            {
                Some(entry) => entry.2 += count,
                None => merged.push((label.to_string(), success, count)),
            }
        }
        // Successes first, then by decreasing count, then by name: independent of input order.
        merged.sort_by(|a, b| b.1.cmp(&a.1).then(b.2.cmp(&a.2)).then(a.0.cmp(&b.0)));
        let (mut n_success, mut n_failure) = (0, 0);
        let entries = merged
            .into_iter()
            .map(|(label, success, count)| {
                let colour = if success {
                    n_success += 1;
                    SUCCESS_PALETTE
                        .get(n_success - 1)
                        .copied()
                        .unwrap_or(SUCCESS)
                } else {
                    n_failure += 1;
                    FAILURE_PALETTE.get(n_failure - 1).copied().unwrap_or(OTHER)
                };
                LabelEntry {
                    label,
                    success,
                    count,
                    colour,
                }
            })
            .collect();
        LabelColours { entries }
    }

    /// The legend, in display order.
    pub fn entries(&self) -> &[LabelEntry] {
        &self.entries
    }

    /// The colour of a label (grey for labels the map has never seen).
    pub fn colour(&self, label: &str, success: bool) -> RGBColor {
        self.entries
            .iter()
            .find(|e| e.label == label && e.success == success)
            .map(|e| e.colour)
            .unwrap_or(if success { SUCCESS } else { OTHER })
    }
}

/// `#rrggbb` of a colour, for legends in HTML.
pub fn hex(c: RGBColor) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

/// Points on the n-σ ellipse of a 2-D Gaussian (`n_points` samples of the closed curve, the
/// first repeated at the end). Degenerate (non-positive) variances are clamped to zero width.
pub fn ellipse_outline(
    mean: [f64; 2],
    cov: [[f64; 2]; 2],
    n_sigma: f64,
    n_points: usize,
) -> Vec<(f64, f64)> {
    let (a, b, c) = (cov[0][0], 0.5 * (cov[0][1] + cov[1][0]), cov[1][1]);
    let half_trace = 0.5 * (a + c);
    let radius = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let (l1, l2) = (
        (half_trace + radius).max(0.0),
        (half_trace - radius).max(0.0),
    );
    let phi = 0.5 * (2.0 * b).atan2(a - c);
    let (u1, u2) = ([phi.cos(), phi.sin()], [-phi.sin(), phi.cos()]);
    let (s1, s2) = (n_sigma * l1.sqrt(), n_sigma * l2.sqrt());
    (0..=n_points)
        .map(|i| {
            let t = std::f64::consts::TAU * (i % n_points.max(1)) as f64 / n_points.max(1) as f64;
            let (ct, st) = (s1 * t.cos(), s2 * t.sin());
            (
                mean[0] + ct * u1[0] + st * u2[0],
                mean[1] + ct * u1[1] + st * u2[1],
            )
        })
        .collect()
}

/// A Gaussian's marginal on the plotted slice.
#[derive(Debug, Clone, PartialEq)]
pub struct SliceGaussian {
    /// Mean on the slice.
    pub mean: [f64; 2],
    /// 2 × 2 covariance on the slice.
    pub cov: [[f64; 2]; 2],
    /// Text drawn at the mean (the strategy number).
    pub tag: String,
    /// Drawn bold (the strategy a panel is about).
    pub highlight: bool,
}

/// One point of a scatter plot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScatterPoint {
    /// Horizontal coordinate.
    pub x: f64,
    /// Vertical coordinate.
    pub y: f64,
    /// Fill colour.
    pub colour: RGBColor,
}

/// A scatter plot of θ on a 2-D slice, with Gaussians as ellipses.
#[derive(Debug, Clone, PartialEq)]
pub struct SlicePlot {
    /// Title above the plot.
    pub title: String,
    /// Horizontal axis label (a parameter name).
    pub x_label: String,
    /// Vertical axis label (a parameter name).
    pub y_label: String,
    /// Horizontal range.
    pub x_range: (f64, f64),
    /// Vertical range.
    pub y_range: (f64, f64),
    /// Points, drawn in order (later ones on top).
    pub points: Vec<ScatterPoint>,
    /// Gaussians, drawn over the points.
    pub gaussians: Vec<SliceGaussian>,
    /// Image size in pixels.
    pub size: (u32, u32),
}

/// Widens a degenerate or reversed range so plotters can draw it.
fn usable_range((lo, hi): (f64, f64)) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi - lo > 1e-12 * (lo.abs() + hi.abs()).max(1e-300) {
        (lo, hi)
    } else {
        let pad = 0.5 * lo.abs().max(1.0);
        (lo - pad, hi + pad)
    }
}

/// Draws a [`SlicePlot`] into a PNG file.
pub fn slice_png(plot: &SlicePlot, path: &Path) -> Result<()> {
    ensure_font()?;
    let root = BitMapBackend::new(path, plot.size).into_drawing_area();
    draw_slice(plot, &root).with_context(|| format!("drawing {}", path.display()))?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn draw_slice<DB: DrawingBackend>(
    plot: &SlicePlot,
    root: &DrawingArea<DB, plotters::coord::Shift>,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    // Sizes are designed for a 400-pixel-wide plot and scale with the image (2× for sharp HiDPI).
    let s = plot.size.0 as f64 / 400.0;
    let px = |v: f64| (v * s).round() as u32;
    let (x0, x1) = usable_range(plot.x_range);
    let (y0, y1) = usable_range(plot.y_range);
    let mut chart = ChartBuilder::on(root)
        .caption(&plot.title, (FONT, px(17.0)))
        .margin(px(10.0))
        .x_label_area_size(px(44.0))
        .y_label_area_size(px(58.0))
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc(&plot.x_label)
        .y_desc(&plot.y_label)
        .axis_desc_style((FONT, px(15.0)))
        .label_style((FONT, px(13.0)))
        .x_labels(6)
        .y_labels(6)
        .light_line_style(RGBColor(0xee, 0xee, 0xee))
        .bold_line_style(RGBColor(0xdd, 0xdd, 0xdd))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    let inside = |x: f64, y: f64| x >= x0 && x <= x1 && y >= y0 && y <= y1;
    chart
        .draw_series(
            plot.points
                .iter()
                .filter(|p| inside(p.x, p.y))
                .map(|p| Circle::new((p.x, p.y), px(2.2), p.colour.mix(0.75).filled())),
        )
        .map_err(|e| anyhow!("{e}"))?;
    for g in &plot.gaussians {
        let width = if g.highlight { px(3.0) } else { px(1.8) };
        let colour = if g.highlight {
            RGBColor(0xc0, 0x10, 0x10)
        } else {
            ELLIPSE
        };
        for (n_sigma, alpha) in [(1.0, 0.95), (2.0, 0.5)] {
            let outline = ellipse_outline(g.mean, g.cov, n_sigma, 96);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    outline,
                    colour.mix(alpha).stroke_width(width),
                )))
                .map_err(|e| anyhow!("{e}"))?;
        }
        if inside(g.mean[0], g.mean[1]) {
            chart
                .draw_series(std::iter::once(Text::new(
                    g.tag.clone(),
                    (g.mean[0], g.mean[1]),
                    (FONT, px(15.0)).into_font().color(&colour),
                )))
                .map_err(|e| anyhow!("{e}"))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn ellipse_points_sit_at_the_requested_mahalanobis_distance() {
        let cov = [[2.0, 0.7], [0.7, 0.5]];
        let det = cov[0][0] * cov[1][1] - cov[0][1] * cov[1][0];
        let inv = [
            [cov[1][1] / det, -cov[0][1] / det],
            [-cov[1][0] / det, cov[0][0] / det],
        ];
        for n_sigma in [1.0, 2.0] {
            let pts = ellipse_outline([1.0, -3.0], cov, n_sigma, 64);
            assert_eq!(pts.len(), 65);
            for (x, y) in pts {
                let (dx, dy) = (x - 1.0, y + 3.0);
                let d2 =
                    dx * (inv[0][0] * dx + inv[0][1] * dy) + dy * (inv[1][0] * dx + inv[1][1] * dy);
                assert_abs_diff_eq!(d2, n_sigma * n_sigma, epsilon = 1e-9);
            }
        }
    }

    #[test]
    fn axis_aligned_ellipse_reaches_its_standard_deviations() {
        let pts = ellipse_outline([0.0, 0.0], [[4.0, 0.0], [0.0, 0.25]], 1.0, 4);
        let max_x = pts.iter().map(|p| p.0.abs()).fold(0.0, f64::max);
        let max_y = pts.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
        assert_abs_diff_eq!(max_x, 2.0, epsilon = 1e-12);
        assert_abs_diff_eq!(max_y, 0.5, epsilon = 1e-12);
    }

    #[test]
    fn label_colours_are_stable_and_distinct() {
        let a = LabelColours::new([
            ("dropped", false, 5),
            ("success", true, 9),
            ("collision", false, 7),
        ]);
        let b = LabelColours::new([
            ("collision", false, 7),
            ("dropped", false, 5),
            ("success", true, 9),
        ]);
        assert_eq!(a, b);
        let order: Vec<&str> = a.entries().iter().map(|e| e.label.as_str()).collect();
        assert_eq!(order, ["success", "collision", "dropped"]);
        assert_eq!(a.colour("success", true), SUCCESS);
        assert_ne!(a.colour("collision", false), a.colour("dropped", false));
        assert_eq!(a.colour("never-seen", false), OTHER);
    }

    #[test]
    fn labels_beyond_the_palette_are_grey() {
        let names: Vec<String> = (0..12).map(|i| format!("f{i:02}")).collect();
        let colours = LabelColours::new(names.iter().map(|n| (n.as_str(), false, 1)));
        assert_eq!(colours.colour("f00", false), FAILURE_PALETTE[0]);
        assert_eq!(colours.colour("f11", false), OTHER);
    }

    #[test]
    fn renders_a_png_with_the_shipped_font() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        let plot = SlicePlot {
            title: "θ₇ vs θ₈ <&>".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            x_range: (0.0, 1.0),
            y_range: (0.0, 1.0),
            points: vec![ScatterPoint {
                x: 0.5,
                y: 0.5,
                colour: SUCCESS,
            }],
            gaussians: vec![SliceGaussian {
                mean: [0.5, 0.5],
                cov: [[0.01, 0.0], [0.0, 0.02]],
                tag: "1".into(),
                highlight: false,
            }],
            size: (300, 300),
        };
        slice_png(&plot, &path).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (300, 300));
        // Some pixels are the point's green, some are dark text or ellipse: the plot is not blank.
        let non_white = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        assert!(non_white > 1000, "only {non_white} non-white pixels");
    }
}
