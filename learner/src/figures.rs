//! The figures of `poke train`, written as plain SVG text (no dependencies).
//!
//! - [`fig7_svg`]: like the paper's Fig. 7: for each output (vx, vy, omega)
//!   the learned response over the point of contact `phi` (x axis, 0..360
//!   degrees) and the angle of contact `alpha` (y axis, -180..180 degrees) as
//!   a heat map (one `<rect class="cell">` per grid cell), next to the
//!   measured responses (one `<circle class="pt">` per poke) coloured on the
//!   same diverging colour scale, with a colour bar per output. Dashed lines
//!   mark `alpha = ±90°`, beyond which the pusher moves away from the object.
//! - [`learning_curve_svg`]: error against the number of pokes (log x axis)
//!   for random and active exploration, one panel per error measure.

use crate::curve::LearningCurve;
use crate::record::PokeRecord;
use crate::response::ResponseModel;
use core::f64::consts::{PI, TAU};
use std::fmt::Write as _;

/// Settings of [`fig7_svg`].
#[derive(Debug, Clone, PartialEq)]
pub struct Fig7Options {
    /// Heat-map cells along `phi` (1..=360).
    pub n_phi: usize,
    /// Heat-map cells along `alpha` (1..=360).
    pub n_alpha: usize,
    /// The figure's title.
    pub title: String,
    /// Label of the learned panels (`network, periodic encoding`).
    pub model_label: String,
}

impl Default for Fig7Options {
    fn default() -> Self {
        Fig7Options { n_phi: 60, n_alpha: 40, title: "Response to a poke".into(), model_label: "learned".into() }
    }
}

/// The diverging colour map (blue - white - red) at `t` in `[-1, 1]`
/// (clamped; NaN gives grey).
pub fn diverging_colour(t: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 5] = [
        [5.0, 48.0, 97.0],
        [67.0, 147.0, 195.0],
        [247.0, 247.0, 247.0],
        [214.0, 96.0, 77.0],
        [103.0, 0.0, 31.0],
    ];
    if t.is_nan() {
        return [160, 160, 160];
    }
    let u = (t.clamp(-1.0, 1.0) + 1.0) * 2.0; // 0..4
    let k = (u.floor() as usize).min(3);
    let f = u - k as f64;
    let mut c = [0u8; 3];
    for i in 0..3 {
        c[i] = (STOPS[k][i] + (STOPS[k + 1][i] - STOPS[k][i]) * f).round() as u8;
    }
    c
}

fn hex(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// Escapes text for XML.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// A tiny SVG writer.
struct Svg {
    s: String,
}

impl Svg {
    fn new(w: f64, h: f64) -> Self {
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" \
             font-family=\"DejaVu Sans, Arial, sans-serif\">\n"
        );
        let _ = writeln!(s, "<rect x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\" fill=\"white\"/>");
        Svg { s }
    }

    fn text(&mut self, x: f64, y: f64, size: f64, anchor: &str, text: &str) {
        let _ = writeln!(
            self.s,
            "<text x=\"{x:.1}\" y=\"{y:.1}\" font-size=\"{size}\" text-anchor=\"{anchor}\">{}</text>",
            esc(text)
        );
    }

    fn text_rotated(&mut self, x: f64, y: f64, size: f64, text: &str) {
        let _ = writeln!(
            self.s,
            "<text x=\"{x:.1}\" y=\"{y:.1}\" font-size=\"{size}\" text-anchor=\"middle\" \
             transform=\"rotate(-90 {x:.1} {y:.1})\">{}</text>",
            esc(text)
        );
    }

    fn line(&mut self, (x1, y1): (f64, f64), (x2, y2): (f64, f64), stroke: &str, width: f64, dash: bool) {
        let _ = writeln!(
            self.s,
            "<line x1=\"{x1:.2}\" y1=\"{y1:.2}\" x2=\"{x2:.2}\" y2=\"{y2:.2}\" stroke=\"{stroke}\" stroke-width=\"{width}\"{}/>",
            if dash { " stroke-dasharray=\"4 3\"" } else { "" }
        );
    }

    fn frame(&mut self, x: f64, y: f64, w: f64, h: f64) {
        let _ = writeln!(
            self.s,
            "<rect x=\"{x:.2}\" y=\"{y:.2}\" width=\"{w:.2}\" height=\"{h:.2}\" fill=\"none\" stroke=\"black\" stroke-width=\"1\"/>"
        );
    }

    fn finish(mut self) -> String {
        self.s.push_str("</svg>\n");
        self.s
    }
}

/// A tick label with a precision that suits the scale `l`.
fn tick(v: f64, l: f64) -> String {
    let prec = if l >= 10.0 {
        1
    } else if l >= 1.0 {
        2
    } else {
        3
    };
    let v = if v.abs() < 1e-12 * l.max(1e-300) { 0.0 } else { v };
    format!("{v:.prec$}")
}

/// The symmetric colour-scale limit of one output: the 99th percentile of the
/// measured magnitudes (the largest predicted magnitude without data), rounded
/// up to a readable number ([`readable_ceiling`]); 1 when everything is zero.
fn scale_limit(measured: &[f64], predicted: &[f64]) -> f64 {
    let mut m: Vec<f64> = measured.iter().filter(|v| v.is_finite()).map(|v| v.abs()).collect();
    let l = if m.is_empty() {
        predicted.iter().filter(|v| v.is_finite()).fold(0.0f64, |a, v| a.max(v.abs()))
    } else {
        m.sort_by(|a, b| a.total_cmp(b));
        m[((m.len() - 1) as f64 * 0.99).round() as usize]
    };
    readable_ceiling(l)
}

/// The smallest of 1, 1.2, 1.5, 2, 2.5, 3, 4, 5, 6, 8 times a power of ten
/// that is `>= v` (1 for `v <= 0` or non-finite `v`).
fn readable_ceiling(v: f64) -> f64 {
    ceiling_of(v, &[1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0])
}

fn ceiling_of(v: f64, steps: &[f64]) -> f64 {
    if !(v > 0.0 && v.is_finite()) {
        return 1.0;
    }
    let p = 10f64.powf(v.log10().floor());
    for m in steps {
        if m * p >= v * (1.0 - 1e-12) {
            return m * p;
        }
    }
    10.0 * p
}

const OUTPUT_LABELS: [&str; 3] = ["vx / speed", "vy / speed", "omega / speed (rad/m)"];

/// Fig. 7: learned response (heat maps) next to the measured pokes (scatter),
/// for vx, vy and omega. `pokes` with a non-finite response are not drawn.
/// Contains exactly `3 * n_phi * n_alpha` elements with `class="cell"` and
/// `3 * (drawn pokes)` with `class="pt"`. `n_phi`, `n_alpha` are clamped to 1..=360.
pub fn fig7_svg<M: ResponseModel>(model: &M, pokes: &[PokeRecord], opts: &Fig7Options) -> String {
    let n_phi = opts.n_phi.clamp(1, 360);
    let n_alpha = opts.n_alpha.clamp(1, 360);
    let pokes: Vec<&PokeRecord> =
        pokes.iter().filter(|p| p.response().iter().all(|v| v.is_finite()) && p.phi.is_finite() && p.alpha.is_finite()).collect();
    // The learned grid.
    let mut grid = vec![[0.0f64; 3]; n_phi * n_alpha];
    for i in 0..n_phi {
        for j in 0..n_alpha {
            let phi = (i as f64 + 0.5) * TAU / n_phi as f64;
            let alpha = -PI + (j as f64 + 0.5) * TAU / n_alpha as f64;
            grid[i * n_alpha + j] = model.predict(phi, alpha);
        }
    }
    let (pw, ph) = (360.0, 240.0);
    let (left_x, right_x, bar_x) = (80.0, 520.0, 905.0);
    let row_h = 320.0;
    let top = 60.0;
    let width = 1010.0;
    let height = top + 3.0 * row_h + 10.0;
    let mut svg = Svg::new(width, height);
    svg.text(width / 2.0, 28.0, 18.0, "middle", &opts.title);
    svg.text(
        width / 2.0,
        48.0,
        12.0,
        "middle",
        "x: point of contact phi (deg, from the object x axis); y: angle of contact alpha (deg, from the inward normal)",
    );
    let cw = pw / n_phi as f64;
    let ch = ph / n_alpha as f64;
    for (k, label) in OUTPUT_LABELS.iter().enumerate() {
        let y0 = top + k as f64 * row_h + 30.0;
        let measured: Vec<f64> = pokes.iter().map(|p| p.response()[k]).collect();
        let predicted: Vec<f64> = grid.iter().map(|g| g[k]).collect();
        let l = scale_limit(&measured, &predicted);
        svg.text(left_x + pw / 2.0, y0 - 10.0, 14.0, "middle", &format!("{label}: {}", opts.model_label));
        svg.text(right_x + pw / 2.0, y0 - 10.0, 14.0, "middle", &format!("{label}: measured ({} pokes)", pokes.len()));
        // Heat map.
        svg.s.push_str("<g shape-rendering=\"crispEdges\">\n");
        for i in 0..n_phi {
            for j in 0..n_alpha {
                let x = left_x + i as f64 * cw;
                let y = y0 + ph - (j as f64 + 1.0) * ch;
                let _ = writeln!(
                    svg.s,
                    "<rect class=\"cell\" x=\"{x:.2}\" y=\"{y:.2}\" width=\"{:.2}\" height=\"{:.2}\" fill=\"{}\"/>",
                    cw + 0.3,
                    ch + 0.3,
                    hex(diverging_colour(grid[i * n_alpha + j][k] / l))
                );
            }
        }
        svg.s.push_str("</g>\n");
        // Scatter of the measured pokes.
        for p in &pokes {
            let x = right_x + crate::angles::wrap_2pi(p.phi) / TAU * pw;
            let y = y0 + ph - (crate::angles::wrap_pi(p.alpha) + PI) / TAU * ph;
            let _ = writeln!(
                svg.s,
                "<circle class=\"pt\" cx=\"{x:.2}\" cy=\"{y:.2}\" r=\"3\" fill=\"{}\" stroke=\"#444\" stroke-width=\"0.5\"/>",
                hex(diverging_colour(p.response()[k] / l))
            );
        }
        // Axes of both panels.
        for &x0 in &[left_x, right_x] {
            for a in [-90.0, 90.0] {
                let y = y0 + ph - (a + 180.0) / 360.0 * ph;
                svg.line((x0, y), (x0 + pw, y), "#666", 0.8, true);
            }
            svg.frame(x0, y0, pw, ph);
            for d in [0.0, 90.0, 180.0, 270.0, 360.0] {
                let x = x0 + d / 360.0 * pw;
                svg.line((x, y0 + ph), (x, y0 + ph + 5.0), "black", 1.0, false);
                svg.text(x, y0 + ph + 18.0, 11.0, "middle", &format!("{d:.0}"));
            }
            for d in [-180.0, -90.0, 0.0, 90.0, 180.0] {
                let y = y0 + ph - (d + 180.0) / 360.0 * ph;
                svg.line((x0 - 5.0, y), (x0, y), "black", 1.0, false);
                svg.text(x0 - 8.0, y + 4.0, 11.0, "end", &format!("{d:.0}"));
            }
            svg.text(x0 + pw / 2.0, y0 + ph + 36.0, 12.0, "middle", "point of contact phi (deg)");
            svg.text_rotated(x0 - 45.0, y0 + ph / 2.0, 12.0, "angle of contact alpha (deg)");
        }
        // Colour bar.
        let nb = 50;
        for b in 0..nb {
            let t = -1.0 + 2.0 * (b as f64 + 0.5) / nb as f64;
            let y = y0 + ph - (b as f64 + 1.0) * ph / nb as f64;
            let _ = writeln!(
                svg.s,
                "<rect x=\"{bar_x}\" y=\"{y:.2}\" width=\"16\" height=\"{:.2}\" fill=\"{}\" shape-rendering=\"crispEdges\"/>",
                ph / nb as f64 + 0.3,
                hex(diverging_colour(t))
            );
        }
        svg.frame(bar_x, y0, 16.0, ph);
        for f in [-1.0, -0.5, 0.0, 0.5, 1.0] {
            let y = y0 + ph - (f + 1.0) / 2.0 * ph;
            svg.line((bar_x + 16.0, y), (bar_x + 20.0, y), "black", 1.0, false);
            svg.text(bar_x + 23.0, y + 4.0, 11.0, "start", &tick(f * l, l));
        }
        svg.text_rotated(bar_x + 82.0, y0 + ph / 2.0, 12.0, label);
    }
    svg.finish()
}

/// A panel of the learning curve: its title and the error it shows.
type Measure = (&'static str, fn(&crate::evaluation::ResponseErrors) -> f64);

/// The learning curve: direction error median, speed error median and omega
/// RMSE against the number of pokes (log x axis), random vs active.
/// Draws one `<polyline class="series">` per series and panel.
pub fn learning_curve_svg(curve: &LearningCurve) -> String {
    let (pw, ph) = (270.0, 220.0);
    let xs = [75.0, 425.0, 775.0];
    let y0 = 90.0;
    let width = 1090.0;
    let height = 400.0;
    let mut svg = Svg::new(width, height);
    svg.text(
        width / 2.0,
        26.0,
        17.0,
        "middle",
        &format!("Learning curve: object {} (random vs active exploration)", curve.object),
    );
    svg.text(width / 2.0, 46.0, 11.0, "middle", &format!("evaluated on {}", curve.evaluation_description()));
    let colours = ["#1f77b4", "#e66101"];
    let measures: [Measure; 3] = [
        ("direction error, median (deg)", |e| e.direction_median_deg),
        ("speed error, median (relative)", |e| e.speed_rel_median),
        ("omega RMSE, all pokes (rad/m)", |e| e.omega_rmse),
    ];
    let n_all: Vec<usize> = curve.series.iter().flat_map(|s| s.points.iter().map(|p| p.n)).collect();
    let n_lo = n_all.iter().copied().min().unwrap_or(10).max(1) as f64;
    let n_hi = (n_all.iter().copied().max().unwrap_or(400) as f64).max(n_lo * 2.0);
    let (lx0, lx1) = ((n_lo / 1.25).log10(), (n_hi * 1.25).log10());
    for (m, (label, get)) in measures.iter().enumerate() {
        let x0 = xs[m];
        let ymax_data = curve
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| get(&p.errors)))
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max);
        let ymax = nice_ceiling(ymax_data * 1.05);
        let px = |n: f64| x0 + (n.log10() - lx0) / (lx1 - lx0) * pw;
        let py = |v: f64| y0 + ph - v / ymax * ph;
        svg.frame(x0, y0, pw, ph);
        for n in [10.0, 20.0, 50.0, 100.0, 200.0, 400.0, 1000.0] {
            if n < n_lo / 1.25 || n > n_hi * 1.25 {
                continue;
            }
            let x = px(n);
            svg.line((x, y0), (x, y0 + ph), "#ddd", 0.8, false);
            svg.line((x, y0 + ph), (x, y0 + ph + 5.0), "black", 1.0, false);
            svg.text(x, y0 + ph + 18.0, 11.0, "middle", &format!("{n:.0}"));
        }
        // 2 x 10^k in 4 steps of 0.5 x 10^k, the others in 5 steps.
        let mantissa = ymax / 10f64.powf(ymax.log10().floor());
        let steps = if (mantissa - 2.0).abs() < 1e-9 { 4 } else { 5 };
        for f in 0..=steps {
            let v = ymax * f as f64 / steps as f64;
            let y = py(v);
            svg.line((x0 - 5.0, y), (x0, y), "black", 1.0, false);
            svg.text(x0 - 8.0, y + 4.0, 11.0, "end", &tick(v, ymax));
        }
        svg.text(x0 + pw / 2.0, y0 - 8.0, 13.0, "middle", label);
        svg.text(x0 + pw / 2.0, y0 + ph + 36.0, 12.0, "middle", "pokes learned from (log scale)");
        for (k, s) in curve.series.iter().enumerate() {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| get(&p.errors).is_finite())
                .map(|p| (px(p.n as f64), py(get(&p.errors))))
                .collect();
            let list: Vec<String> = pts.iter().map(|(x, y)| format!("{x:.2},{y:.2}")).collect();
            let _ = writeln!(
                svg.s,
                "<polyline class=\"series\" points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"2\"/>",
                list.join(" "),
                colours[k]
            );
            for (x, y) in pts {
                if k == 0 {
                    let _ = writeln!(svg.s, "<circle cx=\"{x:.2}\" cy=\"{y:.2}\" r=\"4\" fill=\"{}\"/>", colours[k]);
                } else {
                    let _ = writeln!(
                        svg.s,
                        "<rect x=\"{:.2}\" y=\"{:.2}\" width=\"8\" height=\"8\" fill=\"{}\"/>",
                        x - 4.0,
                        y - 4.0,
                        colours[k]
                    );
                }
            }
        }
    }
    // Legend.
    for (k, s) in curve.series.iter().enumerate() {
        let y = height - 22.0;
        let x = width / 2.0 - 260.0 + k as f64 * 300.0;
        svg.line((x, y), (x + 30.0, y), colours[k], 2.0, false);
        svg.text(x + 36.0, y + 4.0, 12.0, "start", &format!("{} ({} pokes available)", s.name, s.available));
    }
    svg.finish()
}

/// The smallest of 1, 2, 2.5, 5 times a power of ten that is `>= v` (1 for `v <= 0`).
fn nice_ceiling(v: f64) -> f64 {
    ceiling_of(v, &[1.0, 2.0, 2.5, 5.0, 10.0])
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::record::{quality, Source};

    /// Checks that every tag is closed in order and `&` only starts entities.
    pub(crate) fn assert_well_formed(svg: &str) {
        assert!(svg.starts_with("<svg "), "starts with <svg");
        let mut stack: Vec<String> = Vec::new();
        let mut rest = svg;
        while let Some(i) = rest.find('<') {
            let text = &rest[..i];
            for (k, _) in text.match_indices('&') {
                let t = &text[k..];
                assert!(
                    ["&amp;", "&lt;", "&gt;", "&quot;"].iter().any(|e| t.starts_with(e)),
                    "bare & in {text:?}"
                );
            }
            let end = rest[i..].find('>').expect("unterminated tag") + i;
            let tag = &rest[i + 1..end];
            assert!(!tag.contains('<'), "'<' inside a tag: {tag:?}");
            if let Some(name) = tag.strip_prefix('/') {
                assert_eq!(stack.pop().as_deref(), Some(name.trim()), "closing tag {name}");
            } else if !tag.ends_with('/') {
                let name = tag.split_whitespace().next().unwrap_or("").to_string();
                stack.push(name);
            }
            rest = &rest[end + 1..];
        }
        assert!(stack.is_empty(), "unclosed: {stack:?}");
        assert!(rest.trim().is_empty());
    }

    struct Linear;
    impl ResponseModel for Linear {
        fn predict(&self, phi: f64, alpha: f64) -> [f64; 3] {
            [phi / TAU, alpha / PI, 10.0 * alpha]
        }
    }

    #[test]
    fn colour_map_is_white_at_zero_and_saturates() {
        assert_eq!(diverging_colour(0.0), [247, 247, 247]);
        assert_eq!(diverging_colour(-1.0), [5, 48, 97]);
        assert_eq!(diverging_colour(1.0), [103, 0, 31]);
        assert_eq!(diverging_colour(7.0), diverging_colour(1.0));
        assert_eq!(diverging_colour(0.5), [214, 96, 77]);
        assert_eq!(diverging_colour(f64::NAN), [160, 160, 160]);
        // Midway between the first two stops.
        assert_eq!(diverging_colour(-0.75), [36, 98, 146]);
    }

    #[test]
    fn fig7_has_one_cell_per_grid_point_and_one_point_per_poke() {
        let pokes: Vec<PokeRecord> = (0..25)
            .map(|i| PokeRecord {
                object: "o<&>".into(),
                phi: 0.25 * i as f64,
                alpha: -3.0 + 0.24 * i as f64,
                speed: 0.02,
                push_length: 0.02,
                vx: 0.1 * i as f64,
                vy: if i == 3 { f64::NAN } else { 0.0 },
                omega: 1.0,
                flags: if i == 3 { quality::MARKER_LOST } else { quality::VALID },
                t_start_ns: 0,
                t_end_ns: 0,
                source: Source::Commanded,
            })
            .collect();
        let opts = Fig7Options { n_phi: 12, n_alpha: 7, title: "Fig. 7 <o&>".into(), ..Fig7Options::default() };
        let svg = fig7_svg(&Linear, &pokes, &opts);
        assert_well_formed(&svg);
        assert_eq!(svg.matches("class=\"cell\"").count(), 3 * 12 * 7);
        assert_eq!(svg.matches("class=\"pt\"").count(), 3 * 24, "the NaN poke is not drawn");
        assert!(svg.contains("Fig. 7 &lt;o&amp;&gt;"));
        assert!(svg.contains("point of contact phi (deg)") && svg.contains("angle of contact alpha (deg)"));
        // The colour scale of vx: 99th percentile of 0.0..2.4 (24 values) -> 2.4, shown as 2.5.
        assert!(svg.contains(">2.50</text>") && svg.contains(">-1.25</text>"), "colour-bar ticks");
        // The first cell of vx (phi 15 deg, vx = 15/360) on that scale.
        let c = hex(diverging_colour((15.0 / 360.0) / 2.5));
        let first = svg.find("class=\"cell\"").unwrap();
        assert!(svg[first..first + 120].contains(&c), "{}", &svg[first..first + 120]);
    }

    #[test]
    fn learning_curve_has_one_line_per_series_and_measure() {
        use crate::curve::{CurvePoint, CurveSeries, EvaluationSet};
        use crate::evaluation::ResponseErrors;
        let errors = |d: f64| ResponseErrors {
            n: 100,
            n_moving: 60,
            direction_median_deg: d,
            direction_p90_deg: 2.0 * d,
            speed_rel_median: d / 100.0,
            speed_rel_p90: d / 50.0,
            omega_rmse: d / 3.0,
            omega_rms: 5.0,
            omega_median_abs: 0.1,
            still_speed_mean: f64::NAN,
        };
        let series = |name: &str, k: f64| CurveSeries {
            name: name.into(),
            available: 400,
            points: [10, 20, 50, 100, 200, 400]
                .iter()
                .map(|&n| CurvePoint { n, errors: errors(k * 300.0 / n as f64), seconds: 0.1 })
                .collect(),
        };
        let c = LearningCurve {
            object: "square".into(),
            evaluation_set: EvaluationSet::RandomTail { after: 400 },
            n_evaluation: 100,
            n_evaluation_moving: 60,
            hidden1: [1, 8],
            hidden2: [1, 4],
            seed: 1,
            moving_threshold: 0.05,
            series: [series("random", 1.0), series("active", 0.7)],
        };
        let svg = learning_curve_svg(&c);
        assert_well_formed(&svg);
        assert_eq!(svg.matches("class=\"series\"").count(), 6);
        // y axis of the direction panel: max 30 deg * 1.05 -> 50.
        assert!(svg.contains(">50.0</text>"), "direction axis top");
        // Log x axis: 10 and 400 are 270 * log10(40) / log10(40 * 1.25^2) apart.
        let span = 270.0 * 40f64.log10() / (40.0f64 * 1.5625).log10();
        let x10 = 75.0 + 270.0 * 1.25f64.log10() / (40.0f64 * 1.5625).log10();
        let pat = "<polyline class=\"series\" points=\"";
        let first = svg.find(pat).unwrap() + pat.len();
        let xy: Vec<f64> = svg[first..].split(['"', ' ']).take(6).map(|p| p.split(',').next().unwrap().parse().unwrap()).collect();
        assert!((xy[0] - x10).abs() < 0.01 && (xy[5] - (x10 + span)).abs() < 0.01, "{xy:?}");
    }

    #[test]
    fn nice_ceiling_rounds_up_to_a_readable_number() {
        assert_eq!(nice_ceiling(0.0), 1.0);
        assert_eq!(nice_ceiling(3.2), 5.0);
        assert_eq!(nice_ceiling(0.21), 0.25);
        assert_eq!(nice_ceiling(10.0), 10.0);
        assert!((nice_ceiling(17.0) - 20.0).abs() < 1e-12);
        assert_eq!(readable_ceiling(0.961), 1.0);
        assert!((readable_ceiling(12.3) - 15.0).abs() < 1e-12);
        assert!((readable_ceiling(0.0041) - 0.005).abs() < 1e-15);
    }
}
