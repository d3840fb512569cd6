//! Minimal SVG charts (no dependencies): line charts (learning curves, step responses),
//! grouped bar charts (the tables), heat grids (tables of rows × columns) and top views of trials (the paper's Figs. 7, 10, 11).

use crate::world::World;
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

/// A grid of values in 0..=1 (success rates): one panel per `(title, values[row][column])`, side
/// by side, each cell shaded from white (0) to blue (1) with its value written in it, for
/// tables whose cells are rows × columns × panels (the `world` table: family × estimate and
/// wind × controller). NaN cells are grey and blank.
pub fn heat_grid(title: &str, rows: &[String], columns: &[String], panels: &[(String, Vec<Vec<f64>>)]) -> String {
    let (cw, ch) = (52.0, 24.0);
    let label_w = 8.0 + 7.0 * rows.iter().map(|r| r.chars().count()).max().unwrap_or(0) as f64;
    let head_h = 12.0 + 6.5 * columns.iter().map(|c| c.chars().count()).max().unwrap_or(0) as f64;
    let panel_w = cw * columns.len() as f64;
    let gap = 24.0;
    let (mt, mb) = (44.0 + head_h, 16.0);
    let w = label_w + panels.len() as f64 * (panel_w + gap);
    let h = mt + ch * rows.len() as f64 + mb;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" font-family="sans-serif" font-size="11"><rect width="100%" height="100%" fill="white"/>"#
    );
    let _ = writeln!(s, r#"<text x="{:.1}" y="20" font-size="14" text-anchor="middle">{}</text>"#, w / 2.0, esc(title));
    for (r, label) in rows.iter().enumerate() {
        let y = mt + (r as f64 + 0.5) * ch + 4.0;
        let _ = writeln!(s, r#"<text x="{:.1}" y="{y:.1}" text-anchor="end">{}</text>"#, label_w - 6.0, esc(label));
    }
    for (p, (name, values)) in panels.iter().enumerate() {
        let x0 = label_w + p as f64 * (panel_w + gap);
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="38" font-size="13" text-anchor="middle">{}</text>"#,
            x0 + panel_w / 2.0,
            esc(name)
        );
        for (c, label) in columns.iter().enumerate() {
            let x = x0 + (c as f64 + 0.5) * cw;
            let y = mt - 6.0;
            let _ = writeln!(
                s,
                r#"<text x="{x:.1}" y="{y:.1}" transform="rotate(-60 {x:.1} {y:.1})">{}</text>"#,
                esc(label)
            );
        }
        for (r, row) in values.iter().enumerate() {
            for (c, &v) in row.iter().enumerate() {
                let (x, y) = (x0 + c as f64 * cw, mt + r as f64 * ch);
                let (fill, text) = if v.is_finite() {
                    let t = v.clamp(0.0, 1.0);
                    let mix = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
                    (
                        format!("#{:02x}{:02x}{:02x}", mix(255.0, 31.0), mix(255.0, 119.0), mix(255.0, 180.0)),
                        format!("{v:.2}"),
                    )
                } else {
                    ("#ddd".to_string(), String::new())
                };
                let ink = if v.is_finite() && v > 0.55 { "white" } else { "black" };
                let _ = writeln!(
                    s,
                    r#"<rect x="{x:.1}" y="{y:.1}" width="{cw}" height="{ch}" fill="{fill}" stroke="white"/><text x="{:.1}" y="{:.1}" text-anchor="middle" fill="{ink}">{text}</text>"#,
                    x + cw / 2.0,
                    y + ch / 2.0 + 4.0
                );
            }
        }
    }
    s.push_str("</svg>\n");
    s
}

/// A grouped bar chart: one group per label, one bar per series (NaN bars are skipped).
pub fn bar_chart(title: &str, y_label: &str, groups: &[String], series: &[(String, Vec<f64>)]) -> String {
    let (w, h) = (720.0, 340.0);
    let (ml, mr, mt, mb) = (70.0, 20.0, 40.0, 70.0);
    let ymax = series.iter().flat_map(|(_, v)| v.iter().copied()).filter(|v| v.is_finite()).fold(0.0, f64::max);
    let ymax = if ymax > 0.0 { ymax * 1.1 } else { 1.0 };
    let (pw, ph) = (w - ml - mr, h - mt - mb);
    let gw = pw / groups.len().max(1) as f64;
    let bw = gw * 0.8 / series.len().max(1) as f64;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/>"#
    );
    let _ = writeln!(s, r#"<text x="{}" y="22" font-size="15" text-anchor="middle">{}</text>"#, w / 2.0, esc(title));
    for k in 0..=4 {
        let v = ymax * f64::from(k) / 4.0;
        let y = mt + ph - ph * v / ymax;
        let _ = writeln!(
            s,
            r##"<line x1="{ml}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
            ml + pw,
            ml - 6.0,
            y + 4.0,
            fmt(v)
        );
    }
    for (g, label) in groups.iter().enumerate() {
        let x0 = ml + g as f64 * gw + gw * 0.1;
        for (k, (_, vals)) in series.iter().enumerate() {
            let Some(&v) = vals.get(g) else { continue };
            if !v.is_finite() {
                continue;
            }
            let bh = ph * v / ymax;
            let _ = writeln!(
                s,
                r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{bh:.1}" fill="{}"/>"#,
                x0 + k as f64 * bw,
                mt + ph - bh,
                bw * 0.95,
                COLOURS[k % COLOURS.len()]
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            ml + (g as f64 + 0.5) * gw,
            mt + ph + 16.0,
            esc(label)
        );
    }
    for (k, (name, _)) in series.iter().enumerate() {
        let x = ml + k as f64 * 150.0;
        let _ = writeln!(
            s,
            r#"<rect x="{x}" y="{:.1}" width="12" height="12" fill="{}"/><text x="{:.1}" y="{:.1}">{}</text>"#,
            h - 26.0,
            COLOURS[k % COLOURS.len()],
            x + 16.0,
            h - 16.0,
            esc(name)
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="16" y="{:.1}" transform="rotate(-90 16 {:.1})" text-anchor="middle">{}</text></svg>"#,
        mt + ph / 2.0,
        mt + ph / 2.0,
        esc(y_label)
    );
    s
}

/// One vehicle's track in a top view.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Legend text.
    pub name: String,
    /// Horizontal path (m, world ENU).
    pub points: Vec<(f64, f64)>,
    /// Its target (m).
    pub target: (f64, f64),
    /// Where it collided, if it did (m).
    pub collision: Option<(f64, f64)>,
}

/// A top view (x east right, y north up, 1:1) of a world's obstacles (cylinders as circles,
/// boxes and prisms as their footprints) and tracks: starts as rings, targets as stars,
/// collisions as red crosses; a 1 m scale bar under the map and the legend on lines of its
/// own below it.
pub fn top_view(title: &str, world: &World, tracks: &[Track]) -> String {
    let v = MapView::fitting(world, tracks);
    let (legend, height) = legend_layout(tracks, &v);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{height}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/>"#,
        v.size + 2.0 * v.mx,
    );
    let _ = writeln!(
        s,
        r#"<text x="{}" y="22" font-size="15" text-anchor="middle">{}</text>"#,
        v.mx + v.size / 2.0,
        esc(title)
    );
    draw_obstacles(&mut s, world, &v);
    for (i, t) in tracks.iter().enumerate() {
        draw_track(&mut s, t, COLOURS[i % COLOURS.len()], legend[i], &v);
    }
    // A 1 m scale bar, right-aligned under the map (ticks at its ends).
    let (bx1, by) = (v.mx + v.size, v.my + v.size + 22.0);
    let bx0 = bx1 - v.k;
    let _ = writeln!(
        s,
        r#"<path d="M{bx0:.1},{:.1}V{by:.1}H{bx1:.1}V{:.1}" fill="none" stroke="black" stroke-width="2"/><text x="{:.1}" y="{by:.1}" text-anchor="end">1 m</text></svg>"#,
        by - 5.0,
        by - 5.0,
        bx0 - 6.0,
    );
    s
}

/// The map's square: world metres to pixels (y up), fitted to the obstacles and tracks.
struct MapView {
    lo: (f64, f64),
    /// Pixels per metre.
    k: f64,
    mx: f64,
    my: f64,
    size: f64,
}

impl MapView {
    fn fitting(world: &World, tracks: &[Track]) -> Self {
        let mut lo = (f64::INFINITY, f64::INFINITY);
        let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut grow = |x: f64, y: f64, r: f64| {
            if x.is_finite() && y.is_finite() {
                lo = (lo.0.min(x - r), lo.1.min(y - r));
                hi = (hi.0.max(x + r), hi.1.max(y + r));
            }
        };
        for c in &world.cylinders {
            grow(c.x_m, c.y_m, c.radius_m);
        }
        for sh in world.shapes() {
            for v in sh.footprint() {
                grow(v[0], v[1], 0.0);
            }
        }
        for t in tracks {
            for &(x, y) in &t.points {
                grow(x, y, 0.3);
            }
            grow(t.target.0, t.target.1, 0.3);
        }
        if !lo.0.is_finite() {
            lo = (-1.0, -1.0);
            hi = (1.0, 1.0);
        }
        let size = 640.0;
        let span = (hi.0 - lo.0).max(hi.1 - lo.1).max(1e-3);
        Self { lo, k: size / span, mx: 20.0, my: 40.0, size }
    }

    fn px(&self, x: f64) -> f64 {
        self.mx + (x - self.lo.0) * self.k
    }

    fn py(&self, y: f64) -> f64 {
        self.my + self.size - (y - self.lo.1) * self.k
    }
}

/// The legend under the map: as many entries a line as fit in the map's width, 7 px a
/// character; each entry's position, and the picture's height.
fn legend_layout(tracks: &[Track], v: &MapView) -> (Vec<(f64, f64)>, f64) {
    let widths: Vec<f64> = tracks.iter().map(|t| 24.0 + 7.0 * t.name.chars().count() as f64).collect();
    let mut legend = Vec::with_capacity(tracks.len());
    let (mut x, mut line) = (0.0, 0usize);
    for w in &widths {
        if x > 0.0 && x + w > v.size {
            (x, line) = (0.0, line + 1);
        }
        legend.push((v.mx + x, v.my + v.size + 54.0 + 18.0 * line as f64));
        x += w;
    }
    (legend, v.my + v.size + 54.0 + 18.0 * (line + 1) as f64)
}

/// Cylinders as circles, boxes and prisms as their footprints.
fn draw_obstacles(s: &mut String, world: &World, v: &MapView) {
    for c in &world.cylinders {
        let _ = writeln!(
            s,
            r##"<circle cx="{:.1}" cy="{:.1}" r="{:.1}" fill="#ccc" stroke="#666"/>"##,
            v.px(c.x_m),
            v.py(c.y_m),
            c.radius_m * v.k
        );
    }
    for sh in world.shapes() {
        let pts: Vec<String> = sh.footprint().iter().map(|p| format!("{:.1},{:.1}", v.px(p[0]), v.py(p[1]))).collect();
        let _ = writeln!(s, r##"<polygon points="{}" fill="#ccc" stroke="#666"/>"##, pts.join(" "));
    }
}

/// One track: its line, a ring at its start, a star at its target, a red cross where it
/// collided, and its legend entry at `(lx, ly)`.
fn draw_track(s: &mut String, t: &Track, c: &str, (lx, ly): (f64, f64), v: &MapView) {
    let finite = |&&(x, y): &&(f64, f64)| x.is_finite() && y.is_finite();
    let pts: Vec<String> =
        t.points.iter().filter(finite).map(|&(x, y)| format!("{:.1},{:.1}", v.px(x), v.py(y))).collect();
    let _ = writeln!(s, r#"<polyline points="{}" fill="none" stroke="{c}" stroke-width="1.5"/>"#, pts.join(" "));
    if let Some(&(x, y)) = t.points.iter().find(finite) {
        let _ = writeln!(
            s,
            r#"<circle cx="{:.1}" cy="{:.1}" r="6" fill="white" stroke="{c}" stroke-width="2.5"/>"#,
            v.px(x),
            v.py(y)
        );
    }
    let (tx, ty) = (v.px(t.target.0), v.py(t.target.1));
    let star: Vec<String> = (0..10)
        .map(|j| {
            let a = std::f64::consts::PI * (0.5 + f64::from(j) / 5.0);
            let r = if j % 2 == 0 { 9.0 } else { 4.0 };
            format!("{:.1},{:.1}", tx + r * a.cos(), ty - r * a.sin())
        })
        .collect();
    let _ = writeln!(s, r#"<polygon points="{}" fill="{c}"/>"#, star.join(" "));
    if let Some((x, y)) = t.collision {
        let (cx, cy) = (v.px(x), v.py(y));
        let _ = writeln!(
            s,
            r#"<path d="M{:.1},{:.1}L{:.1},{:.1}M{:.1},{:.1}L{:.1},{:.1}" stroke="red" stroke-width="3"/>"#,
            cx - 7.0,
            cy - 7.0,
            cx + 7.0,
            cy + 7.0,
            cx - 7.0,
            cy + 7.0,
            cx + 7.0,
            cy - 7.0
        );
    }
    let _ = writeln!(
        s,
        r#"<line x1="{lx:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{c}" stroke-width="3"/><text x="{:.1}" y="{ly:.1}" fill="{c}">{}</text>"#,
        ly - 4.0,
        lx + 16.0,
        ly - 4.0,
        lx + 20.0,
        esc(&t.name)
    );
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

    #[test]
    fn heat_grid_is_well_formed_with_one_cell_per_value() {
        let g = heat_grid(
            "t",
            &["a".into(), "b<".into()],
            &["x".into(), "y".into(), "z".into()],
            &[
                ("c1".into(), vec![vec![0.0, 0.5, 1.0], vec![f64::NAN, 0.25, 0.75]]),
                ("fp".into(), vec![vec![1.0; 3]; 2]),
            ],
        );
        assert!(g.starts_with("<svg") && g.trim_end().ends_with("</svg>"));
        assert_eq!(g.matches("<rect x=").count(), 12, "2 panels x 2 rows x 3 columns");
        assert!(g.contains("b&lt;") && g.contains(">0.50<") && g.contains("fill=\"#ddd\""));
        assert!(g.contains("fill=\"#1f77b4\""), "1.0 is the full blue");
        assert!(!g.contains("NaN"));
    }

    #[test]
    fn bar_chart_and_top_view_are_well_formed() {
        let b = bar_chart("t", "SCR", &["a".into(), "b".into()], &[("c1".into(), vec![0.9, f64::NAN])]);
        assert!(b.starts_with("<svg") && b.trim_end().ends_with("</svg>"));
        assert_eq!(b.matches("<rect x=").count(), 2, "one bar (NaN skipped) and one legend swatch");
        let mut w =
            World::new("t", vec![], vec![crate::world::Cylinder { x_m: 0.0, y_m: 0.0, radius_m: 1.0, height_m: 5.0 }]);
        w.boxes.push(crate::world::ObstacleBox::new([2.0, 0.0, 1.0], [0.2, 2.0, 2.0], 0.0));
        let t = top_view(
            "t",
            &w,
            &[Track {
                name: "v".into(),
                points: vec![(0.0, 3.0), (1.5, 0.0)],
                target: (0.0, -3.0),
                collision: Some((1.5, 0.0)),
            }],
        );
        assert!(t.contains("<circle") && t.contains("<polyline") && t.contains("stroke=\"red\""));
        assert_eq!(t.matches("<polygon points").count(), 2, "the box and the target's star");
        assert!(t.contains(">1 m</text>"), "the scale bar");
        assert!(t.trim_end().ends_with("</svg>"));
    }
}
