//! The chain's samples as a picture (SVG): each track's latency over the run,
//! on a log scale, and the histogram of each camera's latencies.

use std::fmt::Write as _;

/// One track: seconds into the run, the camera (0 left, 1 right), microseconds.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    pub t: f64,
    pub camera: u8,
    pub us: f64,
    /// The stages of `us`, when the daemon says when it had and tracked the frame:
    /// delivery, tracking, out to the reader.
    pub stages: Option<[f32; 3]>,
}

const COLOURS: [&str; 2] = ["#2563eb", "#dc2626"];
const W: f64 = 520.0;
const H: f64 = 300.0;
/// Dots drawn at most; beyond, every k-th sample, so that a long run stays a small file.
const MOST_DOTS: usize = 20_000;

pub fn svg(samples: &[Sample], title: &str) -> String {
    let mut out = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{:.0}\" height=\"{:.0}\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
        2.0 * W + 60.0,
        H + 90.0
    );
    let _ = writeln!(out, "<text x=\"10\" y=\"18\" font-weight=\"bold\">{}</text>", title.replace('&', "&amp;").replace('<', "&lt;"));
    let finite = samples.iter().filter(|s| s.us > 0.0 && s.us.is_finite());
    let (lo, hi, end) = finite.clone().fold((f64::INFINITY, 0.0f64, 0.0f64), |(lo, hi, end), s| (lo.min(s.us), hi.max(s.us), end.max(s.t)));
    if hi <= 0.0 {
        out.push_str("<text x=\"10\" y=\"50\">no tracks</text>\n</svg>\n");
        return out;
    }
    let (llo, lhi) = (lo.log10().floor(), hi.log10().ceil().max(lo.log10().floor() + 1.0));
    let y = |us: f64| 40.0 + H - (us.log10() - llo) / (lhi - llo) * H;
    // over time
    let x = |t: f64| 50.0 + t / end.max(1e-9) * (W - 60.0);
    let every = samples.len().div_ceil(MOST_DOTS).max(1);
    for s in finite.clone().step_by(every) {
        let _ = writeln!(
            out,
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"1\" fill=\"{}\" fill-opacity=\"0.5\"/>",
            x(s.t),
            y(s.us),
            COLOURS[usize::from(s.camera.min(1))]
        );
    }
    let mut decade = llo;
    while decade <= lhi {
        let v = 10f64.powf(decade);
        let _ = writeln!(
            out,
            "<path d=\"M50 {:.1}h{:.0}\" stroke=\"#ddd\"/><text x=\"46\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
            y(v),
            2.0 * W - 30.0,
            y(v) + 4.0,
            if v >= 1000.0 { format!("{} ms", v / 1000.0) } else { format!("{v} us") }
        );
        decade += 1.0;
    }
    let _ =
        writeln!(out, "<text x=\"50\" y=\"{:.0}\">0 s</text><text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"end\">{end:.1} s</text>", H + 56.0, W - 10.0, H + 56.0);
    // histograms: 40 log bins, a line a camera, counts scaled to the tallest bin
    const BINS: usize = 40;
    let mut counts = [[0usize; BINS]; 2];
    for s in finite {
        let b = (((s.us.log10() - llo) / (lhi - llo)) * BINS as f64).clamp(0.0, BINS as f64 - 1.0) as usize;
        counts[usize::from(s.camera.min(1))][b] += 1;
    }
    let tallest = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64;
    let x0 = W + 40.0;
    for (cam, c) in counts.iter().enumerate() {
        let mut d = String::new();
        for (b, &n) in c.iter().enumerate() {
            let yy = 40.0 + H - (b as f64 + 0.5) / BINS as f64 * H;
            let xx = x0 + n as f64 / tallest * (W - 60.0);
            let _ = write!(d, "{}{xx:.1} {yy:.1}", if b == 0 { "M" } else { "L" });
        }
        let _ = writeln!(out, "<path d=\"{d}\" fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\"/>", COLOURS[cam]);
    }
    let _ = writeln!(out, "<text x=\"{x0:.0}\" y=\"{:.0}\">how many tracks took that long (the longest bar: {tallest:.0})</text>", H + 56.0);
    for (cam, name) in ["left", "right"].iter().enumerate() {
        let _ = writeln!(
            out,
            "<rect x=\"{:.0}\" y=\"{:.0}\" width=\"20\" height=\"4\" fill=\"{}\"/><text x=\"{:.0}\" y=\"{:.0}\">{name} camera</text>",
            50.0 + 120.0 * cam as f64,
            H + 72.0,
            COLOURS[cam],
            76.0 + 120.0 * cam as f64,
            H + 77.0
        );
    }
    out.push_str("</svg>\n");
    out
}
