//! Plain SVG plots of a scenario (no plotting dependency): one or more panels stacked
//! vertically, each with its own axes, lines, markers and outlined shapes (obstacles). The idea
//! is `launcher/src/plots.rs`'s; this one draws several panels per figure so a run's heading,
//! rudder and mass curves can share one time axis, as the dissertation's figures do.

use std::fmt::Write;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Line,
    Dashed,
    Markers,
}

/// One line of a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub colour: &'static str,
    pub points: Vec<[f64; 2]>,
    pub style: Style,
}

impl Series {
    pub fn line(label: &str, colour: &'static str, points: Vec<[f64; 2]>) -> Self {
        Self {
            label: label.to_owned(),
            colour,
            points,
            style: Style::Line,
        }
    }

    pub fn dashed(label: &str, colour: &'static str, points: Vec<[f64; 2]>) -> Self {
        Self {
            style: Style::Dashed,
            ..Self::line(label, colour, points)
        }
    }

    pub fn markers(label: &str, colour: &'static str, points: Vec<[f64; 2]>) -> Self {
        Self {
            style: Style::Markers,
            ..Self::line(label, colour, points)
        }
    }
}

/// One panel: axes, series, and closed outlines (polygons in data coordinates).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub outlines: Vec<Vec<[f64; 2]>>,
    /// Same scale on both axes (tracks seen from above).
    pub equal: bool,
    /// y grows downwards (depth).
    pub y_down: bool,
    /// This panel's height (px), instead of the figure's default.
    pub height: Option<f64>,
}

impl Panel {
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.to_owned(),
            x_label: x_label.to_owned(),
            y_label: y_label.to_owned(),
            ..Self::default()
        }
    }

    pub fn with(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    pub fn outline(mut self, polygon: Vec<[f64; 2]>) -> Self {
        self.outlines.push(polygon);
        self
    }

    pub fn equal(mut self) -> Self {
        self.equal = true;
        self
    }

    pub fn y_down(mut self) -> Self {
        self.y_down = true;
        self
    }

    pub fn height(mut self, px: f64) -> Self {
        self.height = Some(px);
        self
    }
}

/// Most points drawn per series (longer ones are thinned evenly; markers are kept).
const MAX_POINTS: usize = 1500;

fn finite(p: &[f64; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

/// An SVG of `panels` stacked top to bottom (800 px wide, `panel_height` px each unless a
/// panel says otherwise).
pub fn svg(panels: &[Panel], panel_height: f64) -> String {
    let (w, m) = (800.0, 60.0);
    let heights: Vec<f64> = panels
        .iter()
        .map(|p| p.height.unwrap_or(panel_height))
        .collect();
    let h = heights.iter().sum::<f64>().max(panel_height);
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(out, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let mut top = 0.0;
    for (panel, ph) in panels.iter().zip(&heights) {
        draw_panel(&mut out, panel, top, w, *ph, m);
        top += ph;
    }
    out.push_str("</svg>\n");
    out
}

fn draw_panel(out: &mut String, p: &Panel, top: f64, w: f64, h: f64, m: f64) {
    let all = p
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .chain(p.outlines.iter().flatten())
        .filter(|q| finite(q));
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for q in all {
        x0 = x0.min(q[0]);
        x1 = x1.max(q[0]);
        y0 = y0.min(q[1]);
        y1 = y1.max(q[1]);
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |a: f64, b: f64| ((b - a) * 0.05).max(1e-3 + 0.02 * a.abs().max(b.abs()));
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    (x0, x1, y0, y1) = (x0 - px, x1 + px, y0 - py, y1 + py);
    let (top_m, bottom_m) = (top + 30.0, top + h - 35.0);
    let (mut sx, mut sy) = ((w - 2.0 * m) / (x1 - x0), (bottom_m - top_m) / (y1 - y0));
    if p.equal {
        let s = sx.min(sy);
        (sx, sy) = (s, s);
    }
    let y_down = p.y_down;
    let map = |q: [f64; 2]| {
        let y = if y_down {
            top_m + (q[1] - y0) * sy
        } else {
            bottom_m - (q[1] - y0) * sy
        };
        (m + (q[0] - x0) * sx, y)
    };
    let _ = writeln!(
        out,
        r#"<text x="{}" y="{}" text-anchor="middle" font-size="14">{}</text>"#,
        w / 2.0,
        top + 18.0,
        escape(&p.title)
    );
    let _ = writeln!(
        out,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        w / 2.0,
        top + h - 6.0,
        escape(&p.x_label)
    );
    let mid = (top_m + bottom_m) / 2.0;
    let _ = writeln!(
        out,
        r#"<text x="14" y="{mid}" transform="rotate(-90 14 {mid})" text-anchor="middle">{}</text>"#,
        escape(&p.y_label)
    );
    let (ax0, ay0) = map([x0, y0]);
    let (ax1, ay1) = map([x1, y1]);
    let _ = writeln!(
        out,
        r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="black"/>"#,
        ax0.min(ax1),
        ay0.min(ay1),
        (ax1 - ax0).abs(),
        (ay0 - ay1).abs()
    );
    for k in 0..=4 {
        let v = x0 + (x1 - x0) * f64::from(k) / 4.0;
        let (x, _) = map([v, y0]);
        let _ = writeln!(
            out,
            r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            ay0.max(ay1) + 13.0,
            tick(v)
        );
        let v = y0 + (y1 - y0) * f64::from(k) / 4.0;
        let (_, y) = map([x0, v]);
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{y:.1}" text-anchor="end">{}</text>"#,
            ax0 - 4.0,
            tick(v)
        );
    }
    for poly in &p.outlines {
        let mut d = String::new();
        for (i, q) in poly.iter().filter(|q| finite(q)).enumerate() {
            let (x, y) = map(*q);
            let _ = write!(d, "{}{x:.1},{y:.1} ", if i == 0 { "M" } else { "L" });
        }
        if !d.is_empty() {
            let _ = writeln!(out, r##"<path d="{d}Z" fill="#bbbbbb" stroke="#555555"/>"##);
        }
    }
    for (index, s) in p.series.iter().enumerate() {
        let pts: Vec<[f64; 2]> = s.points.iter().copied().filter(finite).collect();
        if s.style == Style::Markers {
            for q in &pts {
                let (x, y) = map(*q);
                let _ = writeln!(
                    out,
                    r#"<circle cx="{x:.1}" cy="{y:.1}" r="4" fill="none" stroke="{}"/>"#,
                    s.colour
                );
            }
        } else if !pts.is_empty() {
            let every = pts.len().div_ceil(MAX_POINTS).max(1);
            let mut d = String::new();
            for (i, q) in pts.iter().enumerate() {
                if i % every != 0 && i + 1 != pts.len() {
                    continue;
                }
                let (x, y) = map(*q);
                let _ = write!(d, "{}{x:.1},{y:.1} ", if i == 0 { "M" } else { "L" });
            }
            let dash = if s.style == Style::Dashed {
                r#" stroke-dasharray="6,4""#
            } else {
                ""
            };
            let _ = writeln!(
                out,
                r#"<path d="{d}" fill="none" stroke="{}" stroke-width="1.3"{dash}/>"#,
                s.colour
            );
        }
        let ly = top + 42.0 + 13.0 * index as f64;
        let _ = writeln!(
            out,
            r#"<text x="{}" y="{ly}" fill="{}">{}</text>"#,
            w - m - 170.0,
            s.colour,
            escape(&s.label)
        );
    }
}

fn tick(v: f64) -> String {
    let a = v.abs();
    if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panels_lines_markers_and_outlines() {
        let a = Panel::new("track", "east (m)", "north (m)")
            .with(Series::line(
                "truth",
                "black",
                vec![[0.0, 0.0], [1.0, f64::NAN], [2.0, 1.0]],
            ))
            .with(Series::markers("waypoints", "red", vec![[1.0, 1.0]]))
            .outline(vec![[0.5, 0.5], [0.6, 0.5], [0.6, 0.6]])
            .equal();
        let b = Panel::new("depth", "t (s)", "depth (m)")
            .with(Series::dashed("ref", "blue", vec![[0.0, 2.0], [10.0, 2.0]]))
            .y_down();
        let text = svg(&[a, b], 300.0);
        assert!(text.starts_with("<svg") && text.ends_with("</svg>\n"));
        assert_eq!(text.matches("<path").count(), 3);
        assert_eq!(text.matches("<circle").count(), 1);
        assert!(text.contains("stroke-dasharray"));
        assert!(!text.contains("NaN"));
    }
}
