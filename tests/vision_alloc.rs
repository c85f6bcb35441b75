//! The tracker allocates nothing per frame once its buffers have grown: counted
//! by a global allocator of this test binary's own.

mod support;

use mimic::vision::{ColorClass, ImageView, Layout, Tracker};

#[global_allocator]
static GLOBAL: support::alloc::Counting = support::alloc::Counting;

#[test]
fn tracking_allocates_nothing_once_warmed_up() {
    let (w, h) = (320, 240);
    let frames: Vec<Vec<u8>> = (0..8)
        .map(|k| {
            let mut px = vec![90u8; w * h * 3];
            for (cx, cy, color) in [(60 + 20 * k, 100, [220u8, 40, 40]), (250, 60 + 10 * k, [40, 200, 60])] {
                for y in cy - 6..cy + 6 {
                    for x in cx - 6..cx + 6 {
                        px[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&color);
                    }
                }
            }
            px
        })
        .collect();
    let classes = [
        ColorClass { name: "red".into(), min: [150, 0, 0], max: [255, 80, 80], min_area: 10 },
        ColorClass { name: "green".into(), min: [0, 140, 0], max: [80, 255, 110], min_area: 10 },
    ];
    let mut tracker = Tracker::new(&classes, Layout::Rgb8).expect("tracker");
    let views: Vec<ImageView> = frames.iter().map(|f| ImageView::new(f, w, h, w * 3, Layout::Rgb8).expect("view")).collect();
    // warm up: every frame once, whole frame and windows
    for v in &views {
        tracker.find(v).expect("find");
        tracker.track(v).expect("track");
    }
    let before = support::alloc::allocations();
    for _ in 0..5 {
        for v in &views {
            assert!(tracker.find(v).expect("find").iter().all(Option::is_some));
            assert!(tracker.track(v).expect("track").iter().all(Option::is_some));
        }
    }
    assert_eq!(support::alloc::allocations() - before, 0, "allocations in 80 warmed-up frames");
}
