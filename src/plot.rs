//! Minimal SVG line charts (no dependencies): learning curves and step responses.

use std::fmt::Write as _;

/// One named series of (x, y) points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
}

const COLOURS: [&str; 6] = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"];

fn nice_range(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if (hi - lo).abs() < 1e-12 { (lo - 1.0, hi + 1.0) } else { (lo, hi) }
}

/// A line chart with one panel per series group: `panels` is a list of (title, series).
pub fn line_chart(title: &str, x_label: &str, y_label: &str, panels: &[(String, Vec<Series>)]) -> String {
    let (w, ph) = (720.0, 220.0);
    let (ml, mr, mt, mb) = (70.0, 20.0, 30.0, 40.0);
    let h = 40.0 + panels.len() as f64 * (ph + mt + mb);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(
        s,
        r#"<rect width="100%" height="100%" fill="white"/><text x="{}" y="22" font-size="15" text-anchor="middle">{}</text>"#,
        w / 2.0,
        esc(title)
    );
    for (k, (ptitle, series)) in panels.iter().enumerate() {
        let top = 40.0 + k as f64 * (ph + mt + mb) + mt;
        let pts = series.iter().flat_map(|s| s.points.iter()).filter(|p| p.0.is_finite() && p.1.is_finite());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for &(x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let (x0, x1) = nice_range(x0, x1);
        let (y0, y1) = nice_range(y0, y1);
        let pw = w - ml - mr;
        let sx = |x: f64| ml + (x - x0) / (x1 - x0) * pw;
        let sy = |y: f64| top + ph - (y - y0) / (y1 - y0) * ph;
        let _ = writeln!(s, r##"<text x="{ml}" y="{}" font-size="13">{}</text>"##, top - 8.0, esc(ptitle));
        let _ = writeln!(s, r##"<rect x="{ml}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="#888"/>"##);
        for i in 0..=4 {
            let fy = y0 + (y1 - y0) * f64::from(i) / 4.0;
            let fx = x0 + (x1 - x0) * f64::from(i) / 4.0;
            let _ =
                writeln!(s, r##"<text x="{}" y="{}" text-anchor="end">{}</text>"##, ml - 4.0, sy(fy) + 4.0, fmt(fy));
            let _ = writeln!(
                s,
                r##"<text x="{}" y="{}" text-anchor="middle">{}</text>"##,
                sx(fx),
                top + ph + 16.0,
                fmt(fx)
            );
        }
        let _ = writeln!(
            s,
            r##"<text x="{}" y="{}" text-anchor="middle">{}</text>"##,
            ml + pw / 2.0,
            top + ph + 32.0,
            esc(x_label)
        );
        let _ = writeln!(
            s,
            r##"<text x="14" y="{}" transform="rotate(-90 14 {})" text-anchor="middle">{}</text>"##,
            top + ph / 2.0,
            top + ph / 2.0,
            esc(y_label)
        );
        for (j, ser) in series.iter().enumerate() {
            let c = COLOURS[j % COLOURS.len()];
            let mut d = String::new();
            for &(x, y) in ser.points.iter().filter(|p| p.0.is_finite() && p.1.is_finite()) {
                let _ = write!(d, "{}{:.1},{:.1} ", if d.is_empty() { "M" } else { "L" }, sx(x), sy(y));
            }
            let _ = writeln!(s, r##"<path d="{d}" fill="none" stroke="{c}" stroke-width="1.5"/>"##);
            let _ = writeln!(
                s,
                r##"<text x="{}" y="{}" fill="{c}" text-anchor="end">{}</text>"##,
                ml + pw - 6.0,
                top + 16.0 + 14.0 * j as f64,
                esc(&ser.name)
            );
        }
    }
    s.push_str("</svg>\n");
    s
}

fn fmt(v: f64) -> String {
    if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

fn esc(t: &str) -> String {
    t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chart_is_well_formed_and_skips_non_finite_points() {
        let s = Series { name: "a<b".into(), points: vec![(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0)] };
        let svg = line_chart("t", "x", "y", &[("p".into(), vec![s])]);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("a&lt;b"));
        assert!(svg.contains("M70.0,") && !svg.contains("NaN"));
    }
}
