//! The demo's picture (SVG), like the paper's Fig. 4 and 5: the board the mark
//! was taught on with the demonstration, and the board it was played on with
//! each plan, each pen trace and each ideal mark, seen from above each board.

use std::fmt::Write as _;

use crate::cli::xml_escape as escape;
use mimic_tools::scene::Board;
use nalgebra::Point3;

/// What one panel shows, each a path in the root frame.
#[derive(Default)]
pub struct Panel {
    pub title: String,
    pub board: Option<Board>,
    /// (path, colour, dashed, width)
    pub paths: Vec<(Vec<Point3<f64>>, &'static str, bool, f64)>,
    /// Opponent crosses: cells.
    pub crosses: Vec<usize>,
}

const SIDE: f64 = 420.0;
/// The panel spans this many board sides, centred on the board.
const SPAN: f64 = 2.6;

pub fn svg(panels: &[Panel], legend: &[(&str, &str, bool)]) -> String {
    let width = SIDE * panels.len() as f64 + 20.0;
    let height = SIDE + 90.0;
    let mut out = format!("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" viewBox=\"0 0 {width:.0} {height:.0}\" font-family=\"sans-serif\" font-size=\"13\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n");
    for (i, p) in panels.iter().enumerate() {
        let Some(b) = p.board else { continue };
        let x0 = 10.0 + SIDE * i as f64;
        let scale = (SIDE - 20.0) / (SPAN * b.size);
        // board (u, v) in sides to the panel's pixels; v grows downwards on paper too
        let at = |u: f64, v: f64| (x0 + SIDE / 2.0 + u * b.size * scale, 40.0 + (SIDE - 20.0) / 2.0 + v * b.size * scale);
        let _ = writeln!(out, "<text x=\"{:.1}\" y=\"24\" font-weight=\"bold\">{}</text>", x0, escape(&p.title));
        let (a, c) = (at(-0.5, -0.5), at(0.5, 0.5));
        let _ =
            writeln!(out, "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"#f4f1e8\" stroke=\"#555\"/>", a.0, a.1, c.0 - a.0, c.1 - a.1);
        for k in 1..3 {
            let t = k as f64 / 3.0 - 0.5;
            let (p0, p1, q0, q1) = (at(t, -0.5), at(t, 0.5), at(-0.5, t), at(0.5, t));
            let _ =
                writeln!(out, "<path d=\"M{:.1} {:.1}L{:.1} {:.1}M{:.1} {:.1}L{:.1} {:.1}\" stroke=\"#999\"/>", p0.0, p0.1, p1.0, p1.1, q0.0, q0.1, q1.0, q1.1);
        }
        for k in 0..9 {
            let (cu, cv) = ((k % 3) as f64 / 3.0 - 1.0 / 3.0, (k / 3) as f64 / 3.0 - 1.0 / 3.0);
            let l = at(cu - 0.5 / 3.0 + 0.02, cv - 0.5 / 3.0 + 0.05);
            let _ = writeln!(out, "<text x=\"{:.1}\" y=\"{:.1}\" fill=\"#aaa\" font-size=\"10\">{k}</text>", l.0, l.1);
        }
        for &k in &p.crosses {
            let (cu, cv) = ((k % 3) as f64 / 3.0 - 1.0 / 3.0, (k / 3) as f64 / 3.0 - 1.0 / 3.0);
            let h = 0.1;
            let (p0, p1, q0, q1) = (at(cu - h, cv - h), at(cu + h, cv + h), at(cu - h, cv + h), at(cu + h, cv - h));
            let _ = writeln!(
                out,
                "<path d=\"M{:.1} {:.1}L{:.1} {:.1}M{:.1} {:.1}L{:.1} {:.1}\" stroke=\"#222\" stroke-width=\"3\"/>",
                p0.0, p0.1, p1.0, p1.1, q0.0, q0.1, q1.0, q1.1
            );
        }
        for (path, colour, dashed, w) in &p.paths {
            let mut d = String::new();
            for (n, q) in path.iter().enumerate() {
                let (u, v, _) = b.local(q);
                let (x, y) = at(u, v);
                let _ = write!(d, "{}{x:.1} {y:.1}", if n == 0 { "M" } else { "L" });
            }
            let dash = if *dashed { " stroke-dasharray=\"4 3\"" } else { "" };
            let _ = writeln!(out, "<path d=\"{d}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"{w}\"{dash}/>");
        }
    }
    for (i, (label, colour, dashed)) in legend.iter().enumerate() {
        let (x, y) = (20.0 + 200.0 * (i % 4) as f64, SIDE + 45.0 + 20.0 * (i / 4) as f64);
        let dash = if *dashed { " stroke-dasharray=\"4 3\"" } else { "" };
        let _ = writeln!(
            out,
            "<path d=\"M{x:.0} {y:.0}h30\" stroke=\"{colour}\" stroke-width=\"2\"{dash}/><text x=\"{:.0}\" y=\"{:.0}\">{}</text>",
            x + 36.0,
            y + 4.0,
            escape(label)
        );
    }
    out.push_str("</svg>\n");
    out
}
