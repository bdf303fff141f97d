//! The task figures of `poke demo`, as plain SVG (paper Figs. 8, 10 and 11).
//!
//! - [`fig8_path_svg`]: the object's true path on the table with the waypoints
//!   and the planned polyline (x right, y up, equal scale);
//! - [`fig10_rotation_svg`]: the object's true heading over time;
//! - [`fig11_contacts_svg`]: the point `phi` and angle `alpha` of contact of
//!   each poke of the task.

use poke_executive::TruthSample;
use std::fmt::Write as _;

/// One panel's data-to-pixel mapping.
struct Axes {
    x0: f64,
    y0: f64,
    w: f64,
    h: f64,
    xr: [f64; 2],
    yr: [f64; 2],
}

impl Axes {
    fn px(&self, x: f64) -> f64 {
        self.x0 + (x - self.xr[0]) / (self.xr[1] - self.xr[0]) * self.w
    }
    fn py(&self, y: f64) -> f64 {
        self.y0 + self.h - (y - self.yr[0]) / (self.yr[1] - self.yr[0]) * self.h
    }
    /// Frame, ticks and labels.
    fn draw(&self, s: &mut String, title: &str, xlabel: &str, ylabel: &str, xticks: &[f64], yticks: &[f64]) {
        let _ = writeln!(
            s,
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"none\" stroke=\"#333\"/>",
            self.x0, self.y0, self.w, self.h
        );
        let _ = writeln!(s, "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"14\" text-anchor=\"middle\">{title}</text>", self.x0 + self.w / 2.0, self.y0 - 10.0);
        let _ = writeln!(
            s,
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"12\" text-anchor=\"middle\">{xlabel}</text>",
            self.x0 + self.w / 2.0,
            self.y0 + self.h + 34.0
        );
        let _ = writeln!(
            s,
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"12\" text-anchor=\"middle\" transform=\"rotate(-90 {:.1} {:.1})\">{ylabel}</text>",
            self.x0 - 42.0,
            self.y0 + self.h / 2.0,
            self.x0 - 42.0,
            self.y0 + self.h / 2.0
        );
        for &t in xticks {
            let x = self.px(t);
            let _ = writeln!(s, "<line x1=\"{x:.1}\" y1=\"{:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/>", self.y0, self.y0 + self.h);
            let _ = writeln!(s, "<text x=\"{x:.1}\" y=\"{:.1}\" font-size=\"10\" text-anchor=\"middle\">{}</text>", self.y0 + self.h + 14.0, fmt_tick(t));
        }
        for &t in yticks {
            let y = self.py(t);
            let _ = writeln!(s, "<line x1=\"{:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#ddd\"/>", self.x0, self.x0 + self.w);
            let _ = writeln!(s, "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"10\" text-anchor=\"end\">{}</text>", self.x0 - 5.0, y + 3.0, fmt_tick(t));
        }
    }
    fn polyline(&self, s: &mut String, pts: impl Iterator<Item = [f64; 2]>, style: &str) {
        let p: Vec<String> = pts.map(|q| format!("{:.1},{:.1}", self.px(q[0]), self.py(q[1]))).collect();
        if p.len() >= 2 {
            let _ = writeln!(s, "<polyline points=\"{}\" fill=\"none\" {style}/>", p.join(" "));
        }
    }
}

fn fmt_tick(t: f64) -> String {
    if (t - t.round()).abs() < 1e-9 { format!("{}", t.round() as i64) } else { format!("{t:.2}") }
}

fn ticks(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let mut v = Vec::new();
    let mut t = (lo / step).ceil() * step;
    while t <= hi + 1e-9 {
        v.push(t);
        t += step;
    }
    v
}

fn svg_open(w: f64, h: f64) -> String {
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"DejaVu Sans, Arial, sans-serif\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n"
    )
}

/// Fig. 8: the true path of the object's centre (cm), the waypoints and the
/// desired polyline, with the perceived pose at each poke as dots.
pub fn fig8_path_svg(title: &str, polyline: &[[f64; 2]], truth: &[TruthSample], poke_poses: &[[f64; 3]]) -> String {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in polyline.iter().copied().chain(truth.iter().map(|s| [s.pose[0], s.pose[1]])) {
        for k in 0..2 {
            if p[k].is_finite() {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    if !lo[0].is_finite() {
        lo = [-0.1, -0.1];
        hi = [0.1, 0.1];
    }
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]) * 100.0 + 6.0;
    let c = [(lo[0] + hi[0]) * 50.0, (lo[1] + hi[1]) * 50.0];
    let a = Axes { x0: 70.0, y0: 40.0, w: 460.0, h: 460.0, xr: [c[0] - span / 2.0, c[0] + span / 2.0], yr: [c[1] - span / 2.0, c[1] + span / 2.0] };
    let mut s = svg_open(600.0, 560.0);
    let step = if span > 30.0 { 10.0 } else { 5.0 };
    a.draw(&mut s, title, "x (cm)", "y (cm)", &ticks(a.xr[0], a.xr[1], step), &ticks(a.yr[0], a.yr[1], step));
    a.polyline(&mut s, polyline.iter().map(|p| [p[0] * 100.0, p[1] * 100.0]), "stroke=\"#888\" stroke-dasharray=\"6 4\" stroke-width=\"1.5\"");
    a.polyline(&mut s, truth.iter().map(|t| [t.pose[0] * 100.0, t.pose[1] * 100.0]), "stroke=\"#c0392b\" stroke-width=\"1.5\"");
    for q in poke_poses {
        let _ = writeln!(s, "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"2\" fill=\"#2c3e50\"/>", a.px(q[0] * 100.0), a.py(q[1] * 100.0));
    }
    for (i, p) in polyline.iter().enumerate() {
        let (x, y) = (a.px(p[0] * 100.0), a.py(p[1] * 100.0));
        let label = if i == 0 { "start".to_string() } else { format!("P{i}") };
        let _ = writeln!(s, "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"8\" height=\"8\" fill=\"none\" stroke=\"#27ae60\" stroke-width=\"2\"/>", x - 4.0, y - 4.0);
        let _ = writeln!(s, "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"11\" fill=\"#27ae60\">{label}</text>", x + 7.0, y - 6.0);
    }
    let _ = writeln!(s, "<text x=\"70\" y=\"545\" font-size=\"11\">red: true path of the object's centre (simulator); dots: perceived pose at each poke; dashed: desired path</text>");
    s.push_str("</svg>\n");
    s
}

/// Fig. 10: the object's true heading (degrees) over simulated time.
pub fn fig10_rotation_svg(title: &str, truth: &[TruthSample]) -> String {
    let t0 = truth.first().map(|s| s.t_s).unwrap_or(0.0);
    let pts: Vec<[f64; 2]> = truth.iter().map(|s| [s.t_s - t0, s.pose[2].to_degrees()]).collect();
    let tmax = pts.last().map(|p| p[0]).unwrap_or(1.0).max(1.0);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in &pts {
        lo = lo.min(p[1]);
        hi = hi.max(p[1]);
    }
    if !lo.is_finite() {
        lo = -10.0;
        hi = 10.0;
    }
    let pad = ((hi - lo) * 0.1).max(5.0);
    let a = Axes { x0: 70.0, y0: 40.0, w: 620.0, h: 300.0, xr: [0.0, tmax], yr: [lo - pad, hi + pad] };
    let mut s = svg_open(720.0, 400.0);
    let tstep = if tmax > 200.0 { 50.0 } else if tmax > 50.0 { 20.0 } else { 5.0 };
    let ystep = if hi - lo > 200.0 { 90.0 } else if hi - lo > 60.0 { 30.0 } else { 10.0 };
    a.draw(&mut s, title, "simulated time (s)", "heading (deg)", &ticks(0.0, tmax, tstep), &ticks(a.yr[0], a.yr[1], ystep));
    // Colour segments by target waypoint.
    let colours = ["#c0392b", "#2980b9", "#27ae60", "#8e44ad", "#d35400", "#16a085"];
    let mut k = 0;
    while k < truth.len() {
        let tg = truth[k].target;
        let mut e = k;
        while e < truth.len() && truth[e].target == tg {
            e += 1;
        }
        let end = (e + 1).min(truth.len());
        a.polyline(&mut s, pts[k..end].iter().copied(), &format!("stroke=\"{}\" stroke-width=\"1.5\"", colours[tg % colours.len()]));
        k = e;
    }
    let _ = writeln!(s, "<text x=\"70\" y=\"385\" font-size=\"11\">true heading of the object (simulator); colour changes at each waypoint reached</text>");
    s.push_str("</svg>\n");
    s
}

/// Fig. 11: point (`phi`, 0..360°) and angle (`alpha`, -180..180°) of contact of every poke.
pub fn fig11_contacts_svg(title: &str, pokes: &[(f64, f64)]) -> String {
    let n = pokes.len().max(1) as f64;
    let mut s = svg_open(720.0, 560.0);
    let a1 = Axes { x0: 70.0, y0: 40.0, w: 620.0, h: 200.0, xr: [0.5, n + 0.5], yr: [0.0, 360.0] };
    let a2 = Axes { x0: 70.0, y0: 310.0, w: 620.0, h: 200.0, xr: [0.5, n + 0.5], yr: [-180.0, 180.0] };
    let step = if n > 100.0 { 20.0 } else if n > 30.0 { 10.0 } else { 2.0 };
    let xt = ticks(1.0, n, step);
    a1.draw(&mut s, title, "poke", "point of contact phi (deg)", &xt, &[0.0, 90.0, 180.0, 270.0, 360.0]);
    a2.draw(&mut s, "", "poke", "angle of contact alpha (deg)", &xt, &[-180.0, -90.0, 0.0, 90.0, 180.0]);
    for (i, &(phi, alpha)) in pokes.iter().enumerate() {
        let x = i as f64 + 1.0;
        let _ = writeln!(s, "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3\" fill=\"#2980b9\"/>", a1.px(x), a1.py(phi.to_degrees()));
        let _ = writeln!(s, "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3\" fill=\"#c0392b\"/>", a2.px(x), a2.py(alpha.to_degrees()));
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, x: f64, y: f64, h: f64, target: usize) -> TruthSample {
        TruthSample { t_s: t, pose: [x, y, h], target, path_error: 0.0, z: 0.02, in_contact: false, pusher: [0.0; 3] }
    }

    #[test]
    fn fig8_draws_the_waypoints_and_the_path() {
        let poly = [[0.0, 0.0], [0.1, 0.0], [0.1, 0.1]];
        let truth = [sample(0.0, 0.0, 0.0, 0.0, 0), sample(1.0, 0.05, 0.002, 0.1, 0), sample(2.0, 0.1, 0.05, 0.2, 1)];
        let s = fig8_path_svg("square", &poly, &truth, &[[0.0, 0.0, 0.0]]);
        assert_eq!(s.matches("<polyline").count(), 2, "desired and true path");
        assert!(s.contains(">start<") && s.contains(">P2<"));
        assert_eq!(s.matches("<circle").count(), 1);
    }

    #[test]
    fn fig10_splits_the_heading_at_each_waypoint() {
        let truth = [sample(0.0, 0.0, 0.0, 0.0, 0), sample(1.0, 0.0, 0.0, 0.5, 0), sample(2.0, 0.0, 0.0, 1.0, 1), sample(3.0, 0.0, 0.0, 1.5, 1)];
        let s = fig10_rotation_svg("rotation", &truth);
        assert_eq!(s.matches("<polyline").count(), 2);
    }

    #[test]
    fn fig11_has_one_dot_per_poke_and_angle() {
        let s = fig11_contacts_svg("contacts", &[(0.1, 0.2), (3.0, -1.0), (6.0, 3.0)]);
        assert_eq!(s.matches("<circle").count(), 6);
    }
}
