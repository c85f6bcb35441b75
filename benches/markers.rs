//! The marker tracker on a 640x480 rgb8 frame with two markers and noise: the
//! whole frame, ROI tracking, and the floor (one pass that only reads every byte).
//! ROI tracking also on a frame in no cache (flushed before each track, untimed),
//! as a frame just written by another process is, beside its floor: one read of
//! every cache line of the windows, in the same state. And ROI tracking with
//! one of the two markers out of view (the frame drawn without the green one).

use criterion::{criterion_group, criterion_main, Criterion};
use mimic::vision::boxes::Kind;
use mimic::vision::{ColorClass, ImageView, Layout, Marker, Tracker, MIN_MARGIN};
use std::hint::black_box;
use std::time::{Duration, Instant};

const W: usize = 640;
const H: usize = 480;

fn frame(green: bool) -> Vec<u8> {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut bytes = Vec::with_capacity(W * H * 3);
    for y in 0..H {
        for x in 0..W {
            let d = |cx: f64, cy: f64| ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
            let base = if d(200.0, 150.0) < 10.0 {
                [220, 40, 40]
            } else if green && d(450.0, 330.0) < 8.0 {
                [40, 200, 60]
            } else {
                // a textured background: a gradient plus noise
                [(60 + x / 8) as u8, (70 + y / 8) as u8, 90]
            };
            for c in base {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                bytes.push((c as i32 + (state % 17) as i32 - 8).clamp(0, 255) as u8);
            }
        }
    }
    bytes
}

fn classes() -> Vec<ColorClass> {
    vec![
        ColorClass { name: "red".into(), min: [150, 0, 0], max: [255, 80, 80], min_area: 20 },
        ColorClass { name: "green".into(), min: [0, 140, 0], max: [80, 255, 110], min_area: 20 },
    ]
}

fn bench(c: &mut Criterion) {
    let bytes = frame(true);
    let img = ImageView::new(&bytes, W, H, W * 3, Layout::Rgb8).expect("view");
    let mut tracker = Tracker::new(&classes(), Layout::Rgb8).expect("tracker");
    assert!(tracker.find(&img).expect("find").iter().all(Option::is_some), "both markers in the frame");
    let mut g = c.benchmark_group("markers 640x480 rgb8");
    g.bench_function("read every byte (floor)", |b| {
        b.iter(|| {
            // eight bytes a load, the widest a plain loop reads: memory's own pace
            black_box(&bytes).chunks_exact(8).fold(0u64, |a, w| a.wrapping_add(u64::from_le_bytes(w.try_into().unwrap_or_default())))
        })
    });
    g.bench_function("full frame", |b| b.iter(|| tracker.find(black_box(&img)).map(|m| m[0])));
    // the test the CPUs with AVX-512 but no VBMI run, beside it in the same run
    if tracker.kind() == Kind::Avx512Vbmi {
        let mut plain = Tracker::with_kind(&classes(), Layout::Rgb8, Kind::Avx512).expect("tracker");
        g.bench_function("full frame, AVX-512 without VBMI", |b| b.iter(|| plain.find(black_box(&img)).map(|m| m[0])));
    }
    // and the AVX2 test, which every CPU with AVX-512 also runs
    if matches!(tracker.kind(), Kind::Avx512 | Kind::Avx512Vbmi) {
        let mut avx2 = Tracker::with_kind(&classes(), Layout::Rgb8, Kind::Avx2).expect("tracker");
        g.bench_function("full frame, AVX2", |b| b.iter(|| avx2.find(black_box(&img)).map(|m| m[0])));
    }
    g.bench_function("roi", |b| b.iter(|| tracker.track(black_box(&img)).map(|m| m[0])));
    #[cfg(target_arch = "x86_64")]
    {
        let markers: Vec<Marker> = tracker.track(&img).expect("track").iter().flatten().copied().collect();
        g.bench_function("roi, frame in no cache", |b| b.iter_custom(|n| cold(n, &bytes, || drop(black_box(tracker.track(&img).map(|m| m[0]))))));
        g.bench_function("roi, frame in no cache: read the windows' lines (floor)", |b| {
            b.iter_custom(|n| {
                cold(n, &bytes, || {
                    black_box(read_windows(&bytes, &markers));
                })
            })
        });
    }
    let red_only = frame(false);
    let img_red = ImageView::new(&red_only, W, H, W * 3, Layout::Rgb8).expect("view");
    assert!(tracker.track(&img_red).expect("track")[1].is_none(), "the green marker out of view");
    g.bench_function("roi, one marker out of view", |b| b.iter(|| tracker.track(black_box(&img_red)).map(|m| m[0])));
    #[cfg(feature = "opencv")]
    opencv_baseline(&mut g, &bytes, &classes());
    g.finish();
}

/// `n` runs of `work`, timed, each on `bytes` flushed from every cache first.
#[cfg(target_arch = "x86_64")]
fn cold(n: u64, bytes: &[u8], mut work: impl FnMut()) -> Duration {
    use std::arch::x86_64::{_mm_clflush, _mm_mfence};
    let mut took = Duration::ZERO;
    for _ in 0..n {
        for line in bytes.chunks(64) {
            // SAFETY: SSE2 is part of x86_64; the line is in `bytes`.
            unsafe { _mm_clflush(line.as_ptr()) };
        }
        // SAFETY: as above.
        unsafe { _mm_mfence() };
        let t = Instant::now();
        work();
        took += t.elapsed();
    }
    took
}

/// One byte of every cache line of each marker's box with [`MIN_MARGIN`] around
/// it (the windows of a marker standing still), read in turn.
#[cfg(target_arch = "x86_64")]
fn read_windows(bytes: &[u8], markers: &[Marker]) -> u64 {
    let mut sum = 0u64;
    for m in markers {
        let (x0, x1) = (usize::from(m.min.0).saturating_sub(MIN_MARGIN), (usize::from(m.max.0) + MIN_MARGIN + 1).min(W));
        for y in usize::from(m.min.1).saturating_sub(MIN_MARGIN)..(usize::from(m.max.1) + MIN_MARGIN + 1).min(H) {
            let row = &bytes[y * W * 3..(y + 1) * W * 3];
            let first = x0 * 3 / 64 * 64;
            sum += (first..x1 * 3).step_by(64).map(|at| u64::from(row[at])).sum::<u64>();
        }
    }
    sum
}

/// The same work in OpenCV: per class, `inRange` and `connectedComponentsWithStats`.
#[cfg(feature = "opencv")]
fn opencv_baseline(g: &mut criterion::BenchmarkGroup<criterion::measurement::WallTime>, bytes: &[u8], classes: &[ColorClass]) {
    use opencv::core::{in_range, Mat, Scalar, CV_32S};
    use opencv::imgproc::connected_components_with_stats;
    use opencv::prelude::*;
    let flat = Mat::new_rows_cols_with_data::<u8>(H as i32, (W * 3) as i32, bytes).expect("mat");
    let frame = flat.reshape(3, H as i32).expect("3 channels");
    let (mut mask, mut labels, mut stats, mut centroids) = (Mat::default(), Mat::default(), Mat::default(), Mat::default());
    g.bench_function("opencv inRange + connectedComponentsWithStats", |b| {
        b.iter(|| {
            for c in classes {
                let lo = Scalar::new(f64::from(c.min[0]), f64::from(c.min[1]), f64::from(c.min[2]), 0.0);
                let hi = Scalar::new(f64::from(c.max[0]), f64::from(c.max[1]), f64::from(c.max[2]), 0.0);
                in_range(&frame, &lo, &hi, &mut mask).expect("inRange");
                connected_components_with_stats(&mask, &mut labels, &mut stats, &mut centroids, 8, CV_32S).expect("components");
            }
            black_box(stats.rows())
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
