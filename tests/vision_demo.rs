//! Pixels to template: rendered frames of a hand marker reaching past a cup
//! marker are tracked, queued, segmented and written as a template file.

use mimic::files::TemplateFile;
use mimic::vision::demo::{marker_features, template_from_track, DemoParams};
use mimic::vision::track::{track_ring, Stamped};
use mimic::vision::{ColorClass, ImageView, Layout, Tracker};
use nalgebra::Point2;

const W: usize = 320;
const H: usize = 240;

/// A grey frame with anti-aliased discs (coverage from 4x4 samples a pixel).
fn render(discs: &[(f64, f64, f64, [u8; 3])]) -> Vec<u8> {
    let mut px = vec![90u8; W * H * 3];
    for &(cx, cy, r, color) in discs {
        for y in (cy - r - 1.0).max(0.0) as usize..((cy + r + 2.0) as usize).min(H) {
            for x in (cx - r - 1.0).max(0.0) as usize..((cx + r + 2.0) as usize).min(W) {
                let inside = (0..16).filter(|k| {
                    let (sx, sy) = (x as f64 - 0.375 + 0.25 * (k % 4) as f64, y as f64 - 0.375 + 0.25 * (k / 4) as f64);
                    (sx - cx).powi(2) + (sy - cy).powi(2) <= r * r
                });
                let a = inside.count() as f64 / 16.0;
                for (c, &v) in color.iter().enumerate() {
                    let at = (y * W + x) * 3 + c;
                    px[at] = (f64::from(px[at]) * (1.0 - a) + f64::from(v) * a).round() as u8;
                }
            }
        }
    }
    px
}

/// Where the hand is in frame `i`: still for 15 frames, a 40-frame arc, still again.
fn hand(i: usize) -> Point2<f64> {
    let t = ((i as f64 - 15.0) / 40.0).clamp(0.0, 1.0);
    let s = t * t * (3.0 - 2.0 * t); // smooth start and stop
    Point2::new(40.0 + 220.0 * s, 180.0 - 100.0 * (std::f64::consts::PI * s).sin())
}

#[test]
fn a_rendered_demonstration_becomes_a_template_file() {
    let classes = [
        ColorClass { name: "hand".into(), min: [150, 0, 0], max: [255, 80, 80], min_area: 15 },
        ColorClass { name: "cup".into(), min: [0, 140, 0], max: [80, 255, 110], min_area: 15 },
    ];
    let mut tracker = Tracker::new(&classes, Layout::Rgb8).expect("tracker");
    let (mut writer, mut reader) = track_ring(256);
    let mut scene = Vec::new();
    for i in 0..75 {
        let h = hand(i);
        let mut discs = vec![(h.x, h.y, 5.0, [220, 40, 40]), (262.3, 60.6, 6.0, [40, 200, 60])];
        if (30..33).contains(&i) {
            discs.remove(0); // the hand is hidden for three frames
        }
        let frame = render(&discs);
        let found = tracker.track(&ImageView::new(&frame, W, H, W * 3, Layout::Rgb8).expect("view")).expect("track");
        writer.push(Stamped { stamp_ns: i as u64 * 33_333_333, point: found[0].map(|m| Point2::new(m.x, m.y)) });
        scene.push(marker_features(&classes, found, 0));
    }
    let mut track = Vec::new();
    reader.drain_into(&mut track);
    assert_eq!(track.len(), 75);

    // As tracked (no smoothing): gap filling and sub-pixel tracking alone.
    let raw = DemoParams { smoothing: 0.0, ..DemoParams::default() };
    let (template, seg) = template_from_track("reach", &track, &scene, &raw).expect("a demonstration");
    assert!((13..=16).contains(&seg.onset), "onset {}", seg.onset);
    assert!((52..=58).contains(&seg.offset), "offset {}", seg.offset);
    let off = |t: &mimic::files::Template<2>| t.path.iter().enumerate().map(|(k, p)| (Point2::new(p.x, p.y) - hand(seg.onset + k)).norm()).fold(0.0, f64::max);
    eprintln!("demonstration frames {}..{}: as tracked within {:.3} px of the truth", seg.onset, seg.offset, off(&template));
    assert!(off(&template) < 0.25, "{}", off(&template));
    // With the paper's smoothing the fast arc (40 frames) is rounded off a little.
    let (smoothed, _) = template_from_track("reach", &track, &scene, &DemoParams::default()).expect("a demonstration");
    eprintln!("smoothed (0.5, {} frames): within {:.3} px", DemoParams::default().width_frames, off(&smoothed));
    assert!(off(&smoothed) < 3.0);
    let cup = &template.features[0];
    assert!((cup.pos.x - 262.3).abs() < 0.25 && (cup.pos.y - 60.6).abs() < 0.25);

    // the file reads back as the planner reads templates
    let text = template.to_json();
    let back = TemplateFile::parse("reach.json", &text).expect("parse").typed::<2>("reach.json").expect("typed");
    assert_eq!(back, template);
}
