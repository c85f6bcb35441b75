//! SIFT matching (feature `opencv`) of a rendered textured scene against the same
//! scene rotated and scaled.
#![cfg(feature = "opencv")]

use mimic::vision::sift::{keypoints, match_ratio};
use mimic::vision::{ImageView, Layout};
use nalgebra::{Matrix2, Point2, Vector2};

const W: usize = 480;
const H: usize = 360;

/// A texture of a few hundred soft blobs and edges of random size and grey level.
fn texture() -> Vec<f64> {
    let mut state = 0x0dd_b1a5_e5ba_d5eeu64;
    let mut rnd = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut img = vec![128.0; W * H];
    for _ in 0..300 {
        let (cx, cy, r, v) = (rnd() * W as f64, rnd() * H as f64, 3.0 + 12.0 * rnd(), (rnd() - 0.5) * 160.0);
        let (x0, x1) = ((cx - 3.0 * r).max(0.0) as usize, ((cx + 3.0 * r) as usize).min(W));
        let (y0, y1) = ((cy - 3.0 * r).max(0.0) as usize, ((cy + 3.0 * r) as usize).min(H));
        for y in y0..y1 {
            for x in x0..x1 {
                let d2 = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)) / (r * r);
                img[y * W + x] += v * (-d2).exp();
            }
        }
    }
    img
}

/// The scene mapped by `p -> a (p - c) + c + t`, sampled bilinearly.
fn view(b: &[u8]) -> ImageView<'_> {
    ImageView::new(b, W, H, W, Layout::Mono8).expect("view")
}

fn warped(src: &[f64], a: &Matrix2<f64>, t: Vector2<f64>) -> Vec<u8> {
    let c = Vector2::new(W as f64 / 2.0, H as f64 / 2.0);
    let inv = a.try_inverse().expect("invertible");
    let mut out = vec![0u8; W * H];
    for y in 0..H {
        for x in 0..W {
            let s = inv * (Vector2::new(x as f64, y as f64) - c - t) + c;
            let (fx, fy) = (s.x.floor(), s.y.floor());
            let v = if fx >= 0.0 && fy >= 0.0 && fx + 1.0 < W as f64 && fy + 1.0 < H as f64 {
                let (ix, iy, ax, ay) = (fx as usize, fy as usize, s.x - fx, s.y - fy);
                let at = |x: usize, y: usize| src[y * W + x];
                (1.0 - ay) * ((1.0 - ax) * at(ix, iy) + ax * at(ix + 1, iy)) + ay * ((1.0 - ax) * at(ix, iy + 1) + ax * at(ix + 1, iy + 1))
            } else {
                128.0
            };
            out[y * W + x] = v.round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

#[test]
fn sift_matches_a_rotated_and_scaled_scene_nine_times_in_ten() {
    let scene = texture();
    let identity = warped(&scene, &Matrix2::identity(), Vector2::zeros());
    let (angle, scale) = (0.5f64, 1.2);
    let a = Matrix2::new(angle.cos(), -angle.sin(), angle.sin(), angle.cos()) * scale;
    let t = Vector2::new(12.0, -7.0);
    let moved = warped(&scene, &a, t);
    let (ka, kb) = (keypoints(&view(&identity)).expect("sift"), keypoints(&view(&moved)).expect("sift"));
    let pairs = match_ratio(&ka, &kb, 0.75).expect("match");
    let c = Vector2::new(W as f64 / 2.0, H as f64 / 2.0);
    let map = |p: Point2<f64>| Point2::from(a * (p.coords - c) + c + t);
    let correct = pairs.iter().filter(|&&(i, j)| (map(ka.points[i]) - kb.points[j]).norm() < 3.0).count();
    let share = correct as f64 / pairs.len().max(1) as f64;
    eprintln!("{} and {} keypoints, {} matches, {correct} correct ({:.1}%)", ka.points.len(), kb.points.len(), pairs.len(), 100.0 * share);
    assert!(pairs.len() >= 50, "too few matches to judge: {}", pairs.len());
    assert!(share >= 0.9);
}

#[test]
fn an_empty_scene_has_no_keypoints_and_no_matches() {
    let flat = vec![128u8; W * H];
    let k = keypoints(&ImageView::new(&flat, W, H, W, Layout::Mono8).expect("view")).expect("sift");
    assert!(k.points.is_empty());
    assert!(match_ratio(&k, &k, 0.75).expect("match").is_empty());
}
