//! Plain SVG plots of a run (no plotting dependency): the track seen from above, and depth over
//! time.

use std::fmt::Write;

/// One line of a plot.
pub struct Series<'a> {
    pub label: &'a str,
    pub colour: &'a str,
    pub points: &'a [[f64; 2]],
    /// Draw markers instead of a line.
    pub markers: bool,
}

impl<'a> Series<'a> {
    /// `points` joined by a line.
    pub fn line(label: &'a str, colour: &'a str, points: &'a [[f64; 2]]) -> Self {
        Self {
            label,
            colour,
            points,
            markers: false,
        }
    }

    /// `points` each marked, not joined.
    pub fn markers(label: &'a str, colour: &'a str, points: &'a [[f64; 2]]) -> Self {
        Self {
            label,
            colour,
            points,
            markers: true,
        }
    }
}

/// An SVG of `series` with x and y axes labelled; `equal` keeps one metre the same both ways.
pub fn svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
    equal: bool,
) -> String {
    let (w, h, m) = (800.0, 600.0, 60.0);
    let all = series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p[0].is_finite() && p[1].is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in all {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |a: f64, b: f64| ((b - a) * 0.05).max(0.5);
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    (x0, x1, y0, y1) = (x0 - px, x1 + px, y0 - py, y1 + py);
    let (mut sx, mut sy) = ((w - 2.0 * m) / (x1 - x0), (h - 2.0 * m) / (y1 - y0));
    if equal {
        let s = sx.min(sy);
        (sx, sy) = (s, s);
    }
    let map = |p: [f64; 2]| (m + (p[0] - x0) * sx, h - m - (p[1] - y0) * sy);
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(out, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = writeln!(
        out,
        r#"<text x="{}" y="20" text-anchor="middle" font-size="16">{title}</text>"#,
        w / 2.0
    );
    let _ = writeln!(
        out,
        r#"<text x="{}" y="{}" text-anchor="middle">{x_label}</text>"#,
        w / 2.0,
        h - 15.0
    );
    let _ = writeln!(
        out,
        r#"<text x="15" y="{}" transform="rotate(-90 15 {})" text-anchor="middle">{y_label}</text>"#,
        h / 2.0,
        h / 2.0
    );
    let (ax0, ay0) = map([x0, y0]);
    let (ax1, ay1) = map([x1, y1]);
    let _ = writeln!(
        out,
        r#"<rect x="{ax0:.1}" y="{ay1:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="black"/>"#,
        ax1 - ax0,
        ay0 - ay1
    );
    for (i, (lo, hi)) in [(x0, x1), (y0, y1)].into_iter().enumerate() {
        for k in 0..=4 {
            let v = lo + (hi - lo) * k as f64 / 4.0;
            if i == 0 {
                let (x, y) = map([v, y0]);
                let _ = writeln!(
                    out,
                    r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{v:.1}</text>"#,
                    y + 15.0
                );
            } else {
                let (x, y) = map([x0, v]);
                let _ = writeln!(
                    out,
                    r#"<text x="{:.1}" y="{y:.1}" text-anchor="end">{v:.1}</text>"#,
                    x - 5.0
                );
            }
        }
    }
    for (index, s) in series.iter().enumerate() {
        if s.markers {
            for &p in s.points {
                let (x, y) = map(p);
                let _ = writeln!(
                    out,
                    r#"<circle cx="{x:.1}" cy="{y:.1}" r="4" fill="none" stroke="{}"/>"#,
                    s.colour
                );
            }
        } else {
            let mut path = String::new();
            for (i, &p) in s
                .points
                .iter()
                .enumerate()
                .filter(|(_, p)| p[0].is_finite() && p[1].is_finite())
            {
                let (x, y) = map(p);
                let _ = write!(path, "{}{x:.1},{y:.1} ", if i == 0 { "M" } else { "L" });
            }
            let _ = writeln!(
                out,
                r#"<path d="{path}" fill="none" stroke="{}" stroke-width="1.5"/>"#,
                s.colour
            );
        }
        let ly = 40.0 + 16.0 * index as f64;
        let _ = writeln!(
            out,
            r#"<text x="{}" y="{ly}" fill="{}">{}</text>"#,
            w - m - 150.0,
            s.colour,
            s.label
        );
    }
    out.push_str("</svg>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_path_per_line_and_a_circle_per_marker() {
        let track = [[0.0, 0.0], [1.0, 2.0], [f64::NAN, 1.0], [3.0, 1.0]];
        let waypoints = [[1.0, 1.0], [2.0, 2.0]];
        let text = svg(
            "t",
            "east",
            "north",
            &[
                Series::line("truth", "black", &track),
                Series::markers("waypoints", "red", &waypoints),
            ],
            true,
        );
        assert!(text.starts_with("<svg"));
        assert_eq!(text.matches("<path").count(), 1);
        assert_eq!(text.matches("<circle").count(), 2);
        assert!(!text.contains("NaN"));
    }
}
