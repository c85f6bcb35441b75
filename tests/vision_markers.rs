//! The marker tracker on rendered frames: anti-aliased discs, noise, blur,
//! occlusion, two classes, no marker at all, strides and layouts.

use mimic::vision::boxes::Kind;
use mimic::vision::{ColorClass, ImageView, Layout, Marker, TrackError, Tracker, MIN_MARGIN};

const W: usize = 640;
const H: usize = 480;
const BG: [f64; 3] = [90.0, 90.0, 90.0];
const RED: [f64; 3] = [220.0, 40.0, 40.0];
const GREEN: [f64; 3] = [40.0, 200.0, 60.0];

fn classes() -> Vec<ColorClass> {
    vec![
        ColorClass { name: "red".into(), min: [150, 0, 0], max: [255, 80, 80], min_area: 20 },
        ColorClass { name: "green".into(), min: [0, 140, 0], max: [80, 255, 110], min_area: 20 },
    ]
}

/// An RGB frame as f64 so that discs, blur and noise compose before rounding.
struct Canvas(Vec<[f64; 3]>);

impl Canvas {
    fn new() -> Self {
        Canvas(vec![BG; W * H])
    }

    /// A disc with its edge anti-aliased by 8x8 supersampling.
    fn disc(&mut self, cx: f64, cy: f64, r: f64, color: [f64; 3]) {
        let (x0, x1) = ((cx - r - 1.0).floor().max(0.0) as usize, ((cx + r + 2.0) as usize).min(W));
        let (y0, y1) = ((cy - r - 1.0).floor().max(0.0) as usize, ((cy + r + 2.0) as usize).min(H));
        for y in y0..y1 {
            for x in x0..x1 {
                let mut inside = 0;
                for sy in 0..8 {
                    for sx in 0..8 {
                        let (px, py) = (x as f64 - 0.5 + (sx as f64 + 0.5) / 8.0, y as f64 - 0.5 + (sy as f64 + 0.5) / 8.0);
                        inside += ((px - cx).powi(2) + (py - cy).powi(2) <= r * r) as u32;
                    }
                }
                let a = f64::from(inside) / 64.0;
                let p = &mut self.0[y * W + x];
                for c in 0..3 {
                    p[c] = p[c] * (1.0 - a) + color[c] * a;
                }
            }
        }
    }

    fn rect(&mut self, x0: usize, y0: usize, x1: usize, y1: usize, color: [f64; 3]) {
        for y in y0..y1 {
            for x in x0..x1 {
                self.0[y * W + x] = color;
            }
        }
    }

    fn blur(&mut self) {
        let src = self.0.clone();
        for y in 1..H - 1 {
            for x in 1..W - 1 {
                let mut s = [0.0; 3];
                for (dx, dy) in (0..9).map(|k| (k % 3, k / 3)) {
                    let p = src[(y + dy - 1) * W + x + dx - 1];
                    (0..3).for_each(|c| s[c] += p[c] / 9.0);
                }
                self.0[y * W + x] = s;
            }
        }
    }

    /// Uniform noise of ± `amp`, the same every run.
    fn noise(&mut self, amp: f64) {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        for p in &mut self.0 {
            for c in p.iter_mut() {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                *c += ((state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * amp;
            }
        }
    }

    /// The frame as bytes of `layout`, rows padded to `stride`.
    fn bytes(&self, layout: Layout, stride: usize) -> Vec<u8> {
        let mut out = vec![0u8; stride * H];
        for y in 0..H {
            for x in 0..W {
                let p = self.0[y * W + x].map(|v| v.round().clamp(0.0, 255.0) as u8);
                let at = y * stride + x * layout.bytes_per_pixel();
                match layout {
                    Layout::Rgb8 => out[at..at + 3].copy_from_slice(&p),
                    Layout::Bgr8 => out[at..at + 3].copy_from_slice(&[p[2], p[1], p[0]]),
                    Layout::Mono8 => out[at] = p[0],
                }
            }
        }
        out
    }
}

fn view(bytes: &[u8], layout: Layout, stride: usize) -> ImageView<'_> {
    ImageView::new(bytes, W, H, stride, layout).expect("a valid view")
}

fn assert_near(found: (f64, f64), truth: (f64, f64), tol: f64) {
    let e = ((found.0 - truth.0).powi(2) + (found.1 - truth.1).powi(2)).sqrt();
    assert!(e <= tol, "centroid {found:?} is {e:.3} px from {truth:?}");
}

#[test]
fn disc_centroids_are_within_a_quarter_pixel_under_noise_and_blur() {
    let mut tracker = Tracker::new(&classes(), Layout::Rgb8).expect("tracker");
    let mut worst: f64 = 0.0;
    for (i, r) in [4.0, 5.5, 8.0, 15.0].into_iter().enumerate() {
        for (j, &(blur, noise)) in [(false, 0.0), (true, 0.0), (false, 12.0), (true, 12.0)].iter().enumerate() {
            let (cx, cy) = (100.0 + 110.0 * i as f64 + 0.37 * j as f64, 120.0 + 61.3 * j as f64 + 0.21 * i as f64);
            let mut c = Canvas::new();
            c.disc(cx, cy, r, RED);
            if blur {
                c.blur();
            }
            c.noise(noise);
            let bytes = c.bytes(Layout::Rgb8, W * 3);
            let m = tracker.find(&view(&bytes, Layout::Rgb8, W * 3)).expect("find")[0].expect("the red disc is seen");
            let e = ((m.x - cx).powi(2) + (m.y - cy).powi(2)).sqrt();
            worst = worst.max(e);
            assert_near((m.x, m.y), (cx, cy), 0.25);
        }
    }
    eprintln!("worst centroid error: {worst:.3} px");
    assert!(worst > 0.0, "rendering must not land exactly on the grid");
}

#[test]
fn two_classes_in_every_layout_and_stride() {
    let mut c = Canvas::new();
    c.disc(200.3, 150.7, 9.0, RED);
    c.disc(420.6, 330.2, 7.0, GREEN);
    for layout in [Layout::Rgb8, Layout::Bgr8] {
        for stride in [W * 3, W * 3 + 13] {
            let bytes = c.bytes(layout, stride);
            let mut tracker = Tracker::new(&classes(), layout).expect("tracker");
            let found = tracker.find(&view(&bytes, layout, stride)).expect("find");
            let (red, green) = (found[0].expect("red"), found[1].expect("green"));
            assert_near((red.x, red.y), (200.3, 150.7), 0.25);
            assert_near((green.x, green.y), (420.6, 330.2), 0.25);
        }
    }
}

#[test]
fn mono_images_threshold_on_brightness() {
    let mut c = Canvas::new();
    c.disc(300.4, 200.6, 6.0, [250.0, 250.0, 250.0]);
    let bytes = c.bytes(Layout::Mono8, W);
    let bright = [ColorClass { name: "bright".into(), min: [170, 0, 0], max: [255, 0, 0], min_area: 10 }];
    let mut tracker = Tracker::new(&bright, Layout::Mono8).expect("tracker");
    let m = tracker.find(&view(&bytes, Layout::Mono8, W)).expect("find")[0].expect("seen");
    assert_near((m.x, m.y), (300.4, 200.6), 0.25);
}

#[test]
fn no_marker_means_not_seen_never_a_stray_point() {
    let mut c = Canvas::new();
    c.noise(20.0);
    // a few reddish specks, smaller than the minimum area
    c.disc(50.0, 50.0, 1.2, RED);
    c.disc(500.0, 400.0, 1.5, RED);
    let bytes = c.bytes(Layout::Rgb8, W * 3);
    let mut tracker = Tracker::new(&classes(), Layout::Rgb8).expect("tracker");
    assert_eq!(tracker.find(&view(&bytes, Layout::Rgb8, W * 3)).expect("find"), &[None, None]);
}

#[test]
fn a_partly_occluded_marker_is_still_found_on_its_visible_part() {
    let mut c = Canvas::new();
    c.disc(320.0, 240.0, 12.0, RED);
    c.rect(320, 200, 360, 280, BG); // the right half hidden
    let bytes = c.bytes(Layout::Rgb8, W * 3);
    let mut tracker = Tracker::new(&classes(), Layout::Rgb8).expect("tracker");
    let m = tracker.find(&view(&bytes, Layout::Rgb8, W * 3)).expect("find")[0].expect("seen");
    // the visible half-disc's centroid lies 4r/3π left of the centre
    assert_near((m.x, m.y), (320.0 - 4.0 * 12.0 / (3.0 * std::f64::consts::PI) - 0.5, 240.0), 0.5);
    assert!(m.max.0 < 320);
}

#[test]
fn roi_mode_follows_a_moving_marker_and_falls_back_when_it_jumps() {
    let mut tracker = Tracker::new(&classes(), Layout::Rgb8).expect("tracker");
    let frame = |x: f64, y: f64| {
        let mut c = Canvas::new();
        c.disc(x, y, 6.0, RED);
        c.disc(600.0, 440.0, 6.0, GREEN);
        c.bytes(Layout::Rgb8, W * 3)
    };
    let first = frame(100.0, 100.0);
    tracker.track(&view(&first, Layout::Rgb8, W * 3)).expect("track");
    assert_eq!(tracker.full_searches, 1, "nothing known yet: the whole frame");
    for k in 1..10 {
        let (x, y) = (100.0 + 5.0 * k as f64, 100.0 + 3.0 * k as f64);
        let bytes = frame(x, y);
        let m = tracker.track(&view(&bytes, Layout::Rgb8, W * 3)).expect("track")[0].expect("seen");
        assert_near((m.x, m.y), (x, y), 0.25);
    }
    assert_eq!(tracker.full_searches, 1, "small moves stay within the window");
    let jumped = frame(50.0, 400.0);
    let m = tracker.track(&view(&jumped, Layout::Rgb8, W * 3)).expect("track")[0].expect("found again");
    assert_near((m.x, m.y), (50.0, 400.0), 0.25);
    assert_eq!(tracker.full_searches, 2);
}

#[test]
fn roi_mode_never_reports_a_marker_clipped_by_its_window() {
    let mut tracker = Tracker::new(&classes(), Layout::Rgb8).expect("tracker");
    let frame = |x: f64| {
        let mut c = Canvas::new();
        c.disc(x, 200.0, 10.0, RED);
        c.disc(600.0, 440.0, 6.0, GREEN);
        c.bytes(Layout::Rgb8, W * 3)
    };
    let first = frame(100.0);
    tracker.track(&view(&first, Layout::Rgb8, W * 3)).expect("track");
    // moved by more than the margin, still overlapping the old window: the
    // window holds only part of it
    let x = 100.0 + tracker.margin as f64 + 12.0;
    let moved = frame(x);
    let m = tracker.track(&view(&moved, Layout::Rgb8, W * 3)).expect("track")[0].expect("seen");
    assert_near((m.x, m.y), (x, 200.0), 0.25);
    assert_eq!(tracker.full_searches, 2, "a marker at the window's edge sends the tracker to the whole frame");
}

/// Frames of a red disc at each of `xs` (y 200) beside a green one standing still.
fn red_at(xs: &[f64]) -> Vec<Vec<u8>> {
    xs.iter()
        .map(|&x| {
            let mut c = Canvas::new();
            c.disc(x, 200.0, 6.0, RED);
            c.disc(600.0, 440.0, 6.0, GREEN);
            c.bytes(Layout::Rgb8, W * 3)
        })
        .collect()
}

/// Tracks each frame, checking the red marker where it was drawn (unseen where
/// it is off the image; anywhere on it while the edge cuts it), and returns the
/// whole-frame searches.
fn follow(tracker: &mut Tracker, xs: &[f64]) -> u64 {
    for (&x, bytes) in xs.iter().zip(red_at(xs)) {
        let m = tracker.track(&view(&bytes, Layout::Rgb8, W * 3)).expect("track")[0];
        match m {
            Some(m) if x >= 7.0 => assert_near((m.x, m.y), (x, 200.0), 0.25),
            Some(m) => assert!(x > -6.0 && m.x < 7.0, "red at {x} found at {m:?}"),
            None => assert!(x < 7.0, "red at {x} not found"),
        }
    }
    tracker.full_searches
}

#[test]
fn a_still_marker_is_searched_in_a_window_of_the_least_margin() {
    let mut tracker = Tracker::new(&classes(), Layout::Rgb8).expect("tracker");
    follow(&mut tracker, &[300.0; 4]);
    assert_eq!(tracker.full_searches, 1);
    let window = |m: &Option<Marker>| {
        let m = m.expect("seen");
        ((m.max.0 - m.min.0) as usize + 1 + 2 * MIN_MARGIN) * ((m.max.1 - m.min.1) as usize + 1 + 2 * MIN_MARGIN)
    };
    let frame = &red_at(&[300.0])[0];
    let markers = tracker.track(&view(frame, Layout::Rgb8, W * 3)).expect("track").to_vec();
    assert_eq!(tracker.searched, markers.iter().map(window).sum::<usize>() as u64, "{markers:?}");
}

#[test]
fn a_marker_faster_than_the_margin_is_followed_by_its_last_move() {
    let mut tracker = Tracker::new(&classes(), Layout::Rgb8).expect("tracker");
    let step = tracker.margin as f64 + 6.0;
    let xs: Vec<f64> = (0..12).map(|k| 40.0 + step * k as f64).collect();
    // the first frame and the first move are whole-frame searches; then the move is known
    assert_eq!(follow(&mut tracker, &xs), 2);
}

#[test]
fn a_marker_that_stops_turns_or_leaves_the_image_is_never_misplaced() {
    let mut tracker = Tracker::new(&classes(), Layout::Rgb8).expect("tracker");
    // 20 px a frame, a dead stop, still, then back the other way and off the left edge
    let mut xs: Vec<f64> = (0..6).map(|k| 200.0 + 20.0 * k as f64).collect();
    xs.extend([300.0; 3]);
    xs.extend((1..20).map(|k| 300.0 - 20.0 * k as f64));
    // Whole-frame searches: the first frame and each of the four frames with the
    // marker off the image. The stop is within the window (margin 24 around a box
    // 20 px on); the setting off back the other way, past the still marker's least
    // margin, is within the whole margin around the same place.
    assert_eq!(follow(&mut tracker, &xs), 1 + 4);
}

#[test]
fn a_marker_that_sets_off_past_its_least_margin_is_found_within_the_whole_margin() {
    let mut tracker = Tracker::new(&classes(), Layout::Rgb8).expect("tracker");
    // still for three frames, then 16 px a frame: past MIN_MARGIN, within the margin
    let mut xs = vec![100.0; 3];
    xs.extend((1..10).map(|k| 100.0 + 16.0 * k as f64));
    assert_eq!(follow(&mut tracker, &xs), 1, "the first frame alone is a whole-frame search");
}

#[test]
fn a_marker_out_of_view_costs_a_whole_frame_search_of_its_class_alone() {
    let frame = |red: bool, green: bool| {
        let mut c = Canvas::new();
        if red {
            c.disc(300.0, 200.0, 6.0, RED);
        }
        if green {
            c.disc(600.0, 440.0, 6.0, GREEN);
        }
        c.bytes(Layout::Rgb8, W * 3)
    };
    let (both, red_gone, none) = (frame(true, true), frame(false, true), frame(false, false));
    for kind in Kind::ALL.into_iter().filter(|k| k.runs_here()) {
        let mut tracker = Tracker::with_kind(&classes(), Layout::Rgb8, kind).expect("tracker");
        for _ in 0..3 {
            tracker.track(&view(&both, Layout::Rgb8, W * 3)).expect("track");
        }
        let green = tracker.track(&view(&both, Layout::Rgb8, W * 3)).expect("track")[1].expect("green");
        // green's window with a margin (the disc is clear of the image's edges)
        let window = |g: usize| (((green.max.0 - green.min.0) as usize + 1 + 2 * g) * ((green.max.1 - green.min.1) as usize + 1 + 2 * g)) as u64;
        let frame = (W * H) as u64;
        for _ in 0..2 {
            let m = tracker.track(&view(&red_gone, Layout::Rgb8, W * 3)).expect("track").to_vec();
            assert!(m[0].is_none(), "{kind:?}: {m:?}");
            assert_near((m[1].expect("green").x, m[1].expect("green").y), (600.0, 440.0), 0.25);
        }
        assert_eq!(tracker.full_searches, 3, "{kind:?}");
        // Red gone for a frame already: green in its window, and the whole frame
        // for red alone where the box tests run; the table scan searches the
        // whole frame for every class (and so needs no window first).
        let alone = kind != Kind::Scalar;
        assert_eq!(tracker.searched, frame + if alone { window(MIN_MARGIN) } else { 0 }, "{kind:?}");
        // both gone: one search of the whole frame for both, not one for each
        let m = tracker.track(&view(&none, Layout::Rgb8, W * 3)).expect("track").to_vec();
        assert_eq!(m, [None, None], "{kind:?}");
        assert_eq!(tracker.searched, frame + if alone { window(MIN_MARGIN) + window(tracker.margin) } else { 0 }, "{kind:?}");
    }
}

#[test]
fn bad_images_and_classes_are_errors() {
    let bytes = vec![0u8; 100];
    assert!(ImageView::new(&bytes, 10, 10, 30, Layout::Rgb8).is_err(), "too short");
    assert!(ImageView::new(&bytes, 10, 3, 20, Layout::Rgb8).is_err(), "stride below a row");
    assert!(ImageView::new(&bytes, 0, 3, 30, Layout::Rgb8).is_err(), "empty");
    assert!(ImageView::new(&bytes, 10, 3, 30, Layout::Rgb8).is_ok(), "exactly enough (last row unpadded)");
    let inverted = [ColorClass { name: "x".into(), min: [200, 0, 0], max: [100, 255, 255], min_area: 1 }];
    assert!(Tracker::new(&inverted, Layout::Rgb8).is_err());
    assert!(Tracker::new(&[], Layout::Rgb8).is_err());
    let many: Vec<ColorClass> = (0..33).map(|i| ColorClass { name: format!("c{i}"), min: [0; 3], max: [255; 3], min_area: 1 }).collect();
    assert!(Tracker::new(&many, Layout::Rgb8).is_err());
    let mono = vec![0u8; W * H];
    let mut t = Tracker::new(&classes(), Layout::Rgb8).expect("tracker");
    assert!(matches!(t.find(&ImageView::new(&mono, W, H, W, Layout::Mono8).expect("view")), Err(TrackError::Layout { .. })));
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
    /// The SIMD box scan finds the very regions the table scan finds, whole frame
    /// and window by window, in both 3-byte layouts, on odd widths and strides.
    #[test]
    fn the_box_scan_finds_what_the_table_scan_finds(
        seed in proptest::prelude::any::<u64>(),
        width in 1usize..300,
        height in 1usize..40,
        pad in 0usize..7,
        bgr in proptest::prelude::any::<bool>(),
    ) {
        let layout = if bgr { Layout::Bgr8 } else { Layout::Rgb8 };
        let stride = width * 3 + pad;
        let mut s = seed | 1;
        let mut next = move || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s };
        // a third class that overlaps both: a pixel in two classes takes the first
        let mut classes = classes();
        classes.push(ColorClass { name: "wide".into(), min: [60, 30, 20], max: [230, 210, 100], min_area: 1 });
        // blobs of every class and of colours on the boxes' edges, over noise
        let mut bytes: Vec<u8> = (0..stride * height).map(|_| next() as u8).collect();
        for _ in 0..6 {
            let c = &classes[(next() % classes.len() as u64) as usize];
            let (x0, y0, r) = ((next() % width as u64) as usize, (next() % height as u64) as usize, 1 + (next() % 9) as usize);
            for y in y0.saturating_sub(r)..(y0 + r).min(height) {
                for x in x0.saturating_sub(r)..(x0 + r).min(width) {
                    let edge = next() % 4;
                    let px: [u8; 3] = std::array::from_fn(|k| match edge { 0 => c.min[k], 1 => c.max[k], _ => c.min[k] + ((next() as u16 % (u16::from(c.max[k] - c.min[k]) + 1)) as u8) });
                    let px = if bgr { [px[2], px[1], px[0]] } else { px };
                    bytes[y * stride + x * 3..y * stride + x * 3 + 3].copy_from_slice(&px);
                }
            }
        }
        let img = ImageView::new(&bytes, width, height, stride, layout).expect("view");
        let mut table = Tracker::with_kind(&classes, layout, Kind::Scalar).expect("tracker");
        for kind in Kind::ALL.into_iter().filter(|&k| k != Kind::Scalar && k.runs_here()) {
            let mut simd = Tracker::with_kind(&classes, layout, kind).expect("tracker");
            proptest::prop_assert_eq!(simd.kind(), kind);
            proptest::prop_assert_eq!(simd.find(&img).expect("find"), table.find(&img).expect("find"));
            proptest::prop_assert_eq!(simd.regions(), table.regions());
            proptest::prop_assert_eq!(simd.track(&img).expect("track"), table.track(&img).expect("track"));
        }
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// Tracking from frame to frame finds what a search of each frame afresh
    /// finds, by every kind of box test, while markers move, jump, leave the view
    /// and come back: the windows and the searches of one class alone are a way
    /// to the same markers, never other ones.
    #[test]
    fn tracking_finds_what_a_fresh_search_finds_as_markers_come_and_go(
        starts in proptest::collection::vec((0usize..200, 0usize..150, 3usize..8), 4),
        // a frame's moves: each marker steps a little, or is out of view, or jumps
        steps in proptest::collection::vec(proptest::collection::vec((-24i64..=24, -24i64..=24, 0u8..10), 4), 2..16),
    ) {
        let (fw, fh) = (200usize, 150usize);
        // the daemon's default colours, 35 either way
        let colours = [[220u8, 40, 220], [220, 40, 40], [40, 200, 60], [40, 70, 220]];
        let classes: Vec<ColorClass> = colours
            .iter()
            .enumerate()
            .map(|(k, c)| ColorClass { name: format!("c{k}"), min: c.map(|v| v.saturating_sub(35)), max: c.map(|v| v.saturating_add(35)), min_area: 4 })
            .collect();
        let mut trackers: Vec<Tracker> = Kind::ALL.into_iter().filter(|k| k.runs_here()).map(|k| Tracker::with_kind(&classes, Layout::Rgb8, k).expect("tracker")).collect();
        let mut at: Vec<(i64, i64, usize)> = starts.iter().map(|&(x, y, r)| (x as i64, y as i64, r)).collect();
        for step in &steps {
            let mut discs = [None; 4];
            for (k, &(dx, dy, what)) in step.iter().enumerate() {
                at[k] = match what {
                    // a jump across the frame
                    0 => ((at[k].0 + 97) % fw as i64, (at[k].1 + 61) % fh as i64, at[k].2),
                    _ => ((at[k].0 + dx).clamp(-5, fw as i64 + 5), (at[k].1 + dy).clamp(-5, fh as i64 + 5), at[k].2),
                };
                // out of view for a frame (or off the image's edge)
                if what != 1 && at[k].0 >= 0 && at[k].1 >= 0 {
                    discs[k] = Some((at[k].0 as usize, at[k].1 as usize, at[k].2));
                }
            }
            let mut bytes = vec![90u8; fw * fh * 3];
            // one blob a class: a disc that would touch one drawn before it is left out
            let mut drawn: Vec<(usize, usize, usize)> = Vec::new();
            for (k, disc) in discs.iter().enumerate() {
                let Some((cx, cy, r)) = *disc else { continue };
                if drawn.iter().any(|&(x, y, s)| x.abs_diff(cx).pow(2) + y.abs_diff(cy).pow(2) <= (r + s + 2).pow(2)) {
                    continue;
                }
                drawn.push((cx, cy, r));
                for y in cy.saturating_sub(r)..(cy + r + 1).min(fh) {
                    for x in cx.saturating_sub(r)..(cx + r + 1).min(fw) {
                        if (x.abs_diff(cx).pow(2) + y.abs_diff(cy).pow(2)) <= r * r {
                            bytes[(y * fw + x) * 3..(y * fw + x) * 3 + 3].copy_from_slice(&colours[k]);
                        }
                    }
                }
            }
            let img = ImageView::new(&bytes, fw, fh, fw * 3, Layout::Rgb8).expect("view");
            let fresh = Tracker::new(&classes, Layout::Rgb8).expect("tracker").find(&img).expect("find").to_vec();
            for t in &mut trackers {
                let kind = t.kind();
                proptest::prop_assert_eq!(t.track(&img).expect("track"), &fresh[..], "{:?}", kind);
            }
        }
    }
}
