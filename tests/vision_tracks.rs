//! Tracks: the ring between threads, gap filling, smoothing, and cutting
//! demonstrations out of scripted tracks.

use mimic::vision::segment::{segments, Segment, SegmentParams};
use mimic::vision::track::{fill_gaps, smooth, track_ring, Gap, Stamped, SMOOTHING, WIDTH_FRAMES};
use nalgebra::Point2;

const FRAME_NS: u64 = 33_333_333; // 30 Hz

fn stamped(points: &[Option<Point2<f64>>]) -> Vec<Stamped> {
    points.iter().enumerate().map(|(i, &point)| Stamped { stamp_ns: 1_000_000_000 + i as u64 * FRAME_NS, point }).collect()
}

#[test]
fn the_ring_hands_samples_between_threads_and_counts_what_did_not_fit() {
    let (mut w, mut r) = track_ring(64);
    let writer = std::thread::spawn(move || {
        for i in 0..100u64 {
            w.push(Stamped { stamp_ns: i, point: Some(Point2::new(i as f64, 0.0)) });
        }
        w
    });
    let w = writer.join().expect("writer");
    let mut got = Vec::new();
    r.drain_into(&mut got);
    assert_eq!(got.len(), 64);
    assert_eq!(w.dropped, 36);
    assert!(got.iter().enumerate().all(|(i, s)| s.stamp_ns == i as u64), "in order, oldest kept");
}

#[test]
fn short_gaps_are_filled_by_cubic_interpolation_and_long_ones_reported() {
    let truth = |i: usize| {
        let t = i as f64 / 10.0;
        Point2::new(100.0 + 30.0 * t + 4.0 * t * t - 0.5 * t * t * t, 50.0 + 10.0 * t * t)
    };
    let mut pts: Vec<Option<Point2<f64>>> = (0..60).map(|i| Some(truth(i))).collect();
    for i in [10, 11, 12, 30, 40, 41, 42, 43, 44, 45, 46, 47, 0, 59] {
        pts[i] = None;
    }
    let (filled, gaps) = fill_gaps(&stamped(&pts), 4);
    assert_eq!(gaps, vec![Gap { from: 0, to: 1 }, Gap { from: 40, to: 48 }, Gap { from: 59, to: 60 }]);
    for i in [10, 11, 12, 30] {
        let e = (filled[i].expect("filled") - truth(i)).norm();
        assert!(e < 0.05, "frame {i} filled {e} px off");
    }
    assert!(filled[40..48].iter().all(Option::is_none), "a long gap is not made up");
}

#[test]
fn smoothing_keeps_uniform_motion_and_damps_jitter() {
    let line: Vec<Point2<f64>> = (0..200).map(|i| Point2::new(10.0 + 2.0 * i as f64, 300.0 - 0.5 * i as f64)).collect();
    let s = smooth(&line, 0.5, 3.0).expect("smooth");
    assert!(line.iter().zip(&s).all(|(a, b)| (a - b).norm() < 1e-6), "uniform motion passes unchanged");

    let truth: Vec<Point2<f64>> = (0..300)
        .map(|i| {
            let t = i as f64 / 300.0;
            Point2::new(50.0 + 400.0 * t, 200.0 - 120.0 * (std::f64::consts::PI * t).sin())
        })
        .collect();
    let mut state = 0x51_7cc1_b727_220au64;
    let mut jitter = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let noisy: Vec<Point2<f64>> = truth.iter().map(|p| p + nalgebra::Vector2::new(jitter(), jitter()) * 2.0).collect();
    let rms = |a: &[Point2<f64>]| (a.iter().zip(&truth).map(|(p, q)| (p - q).norm_squared()).sum::<f64>() / a.len() as f64).sqrt();
    let smoothed = smooth(&noisy, SMOOTHING, WIDTH_FRAMES).expect("smooth");
    eprintln!("jitter RMS {:.3} px before smoothing, {:.3} px after", rms(&noisy), rms(&smoothed));
    assert!(rms(&smoothed) < 0.7 * rms(&noisy));
    // the clean arc itself moves by less than half a pixel
    let clean = smooth(&truth, SMOOTHING, WIDTH_FRAMES).expect("smooth");
    let worst = truth.iter().zip(&clean).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
    eprintln!("a clean arc moves by at most {worst:.3} px");
    assert!(worst < 0.5);
    assert!(smooth(&truth, f64::NAN, 3.0).is_none());
    assert!(smooth(&truth[..3], 0.5, 3.0).is_none());
}

/// A scripted hand: still, moving at `speed` px/s for some frames, and so on.
fn script(parts: &[(usize, f64)]) -> Vec<Option<Point2<f64>>> {
    let mut x = 100.0;
    let mut out = vec![Some(Point2::new(x, 200.0))];
    for &(frames, speed) in parts {
        for _ in 0..frames {
            x += speed / 30.0;
            out.push(Some(Point2::new(x, 200.0)));
        }
    }
    out
}

#[test]
fn demonstrations_are_cut_at_the_right_frames_through_pauses_and_drop_outs() {
    let p = SegmentParams::default(); // start 40 px/s for 3 frames, stop 15 px/s for 5, drop-outs up to 5
                                      // 20 still, 30 moving (300 px/s), 15 still, a 2-frame twitch, 10 still, 25 moving, 10 still
    let mut pts = script(&[(20, 0.0), (30, 300.0), (15, 0.0), (2, 300.0), (10, 0.0), (25, 200.0), (10, 0.0)]);
    // the hand vanishes for 4 frames mid-movement: not an end
    pts[30..34].iter_mut().for_each(|p| *p = None);
    let found = segments(&stamped(&pts), &p);
    assert_eq!(found, vec![Segment { onset: 20, offset: 51 }, Segment { onset: 77, offset: 103 }], "the twitch is no demonstration");

    // vanishing for longer than the allowed drop-out ends it at the last frame seen
    let mut lost = script(&[(10, 0.0), (40, 300.0)]);
    for slot in lost.iter_mut().skip(25) {
        *slot = None;
    }
    assert_eq!(segments(&stamped(&lost), &p), vec![Segment { onset: 10, offset: 25 }]);

    // still noise below the start speed starts nothing
    let shaky: Vec<Option<Point2<f64>>> = (0..100).map(|i| Some(Point2::new(100.0 + 0.5 * (i % 2) as f64, 200.0))).collect();
    assert!(segments(&stamped(&shaky), &p).is_empty());
}

#[test]
fn repeated_or_reordered_stamps_never_fill_a_gap_with_nan() {
    let mut samples = stamped(&(0..12).map(|i| Some(Point2::new(10.0 * i as f64, 5.0))).collect::<Vec<_>>());
    samples[5].point = None;
    samples[6].point = None;
    // a camera that sent the same stamp twice, then one that went back in time
    for broken in [[4, 4], [4, 3]] {
        let mut s = samples.clone();
        s[7].stamp_ns = s[broken[0]].stamp_ns;
        s[8].stamp_ns = s[broken[1]].stamp_ns;
        let (filled, gaps) = fill_gaps(&s, 4);
        assert!(gaps.is_empty());
        for (i, p) in filled.iter().enumerate() {
            let p = p.expect("filled");
            assert!(p.x.is_finite() && p.y.is_finite(), "frame {i}: {p:?} for stamps {broken:?}");
        }
        // by frame index the hand moves 10 px a frame, so the gap is filled on the line
        assert!((filled[5].expect("filled").x - 50.0).abs() < 1e-6, "{:?}", filled[5]);
    }
    // all stamps equal: no speed, no demonstration, no panic
    let flat: Vec<Stamped> = samples.iter().map(|s| Stamped { stamp_ns: 7, point: s.point }).collect();
    assert!(segments(&flat, &SegmentParams::default()).is_empty());
}

#[test]
fn an_onset_after_a_drop_out_lies_on_a_frame_where_the_hand_was_seen() {
    // still, unseen on the frame just before it starts moving fast
    let mut pts = script(&[(11, 0.0), (30, 300.0)]);
    pts[11] = None;
    let found = segments(&stamped(&pts), &SegmentParams::default());
    assert_eq!(found.len(), 1);
    assert!(pts[found[0].onset].is_some(), "onset {} is a frame where the hand was not seen", found[0].onset);
    assert_eq!(found[0].onset, 10);
}

#[test]
fn a_live_segmenter_ends_each_demonstration_on_the_frame_that_decides_it() {
    use mimic::vision::segment::Segmenter;
    let p = SegmentParams::default();
    let pts = script(&[(20, 0.0), (30, 300.0), (15, 0.0), (25, 200.0), (10, 0.0)]);
    let track = stamped(&pts);
    let mut live = Segmenter::new(p);
    let mut ended = Vec::new();
    for (i, s) in track.iter().enumerate() {
        if let Some(seg) = live.push(s) {
            ended.push((i, seg));
        }
        if i == 30 {
            assert_eq!(live.moving_since(), Some(20), "mid-movement the onset is known");
        }
    }
    assert_eq!(ended.iter().map(|e| e.1).collect::<Vec<_>>(), segments(&track, &p));
    // each is decided once the hand has been still for stop_frames frames
    for (i, seg) in &ended {
        assert_eq!(*i, seg.offset + p.stop_frames - 1, "{seg:?} decided at frame {i}");
    }
    assert_eq!(live.finish(), None);
}
