//! Scene correspondence by appearance (cargo feature `opencv`): SIFT keypoints
//! and descriptors through OpenCV, matched by Lowe's ratio test.

use nalgebra::Point2;
use opencv::core::{self, DMatch, KeyPoint, Mat, Vector, NORM_L2};
use opencv::features2d::{BFMatcher, SIFT};
use opencv::prelude::*;

use super::image::{ImageView, Layout};

#[derive(Debug, thiserror::Error)]
#[error("OpenCV: {0}")]
pub struct SiftError(#[from] opencv::Error);

/// A frame's keypoints (pixel coordinates) and their descriptors, row by row.
pub struct Keypoints {
    pub points: Vec<Point2<f64>>,
    descriptors: Mat,
}

/// The frame in grey, rows packed, as SIFT takes it.
fn grey(img: &ImageView) -> Vec<u8> {
    let mut out = Vec::with_capacity(img.width() * img.height());
    for y in 0..img.height() {
        let row = img.row(y);
        match img.layout() {
            Layout::Mono8 => out.extend_from_slice(row),
            Layout::Rgb8 => out.extend(row.chunks_exact(3).map(|p| ((77 * u32::from(p[0]) + 150 * u32::from(p[1]) + 29 * u32::from(p[2])) >> 8) as u8)),
            Layout::Bgr8 => out.extend(row.chunks_exact(3).map(|p| ((29 * u32::from(p[0]) + 150 * u32::from(p[1]) + 77 * u32::from(p[2])) >> 8) as u8)),
        }
    }
    out
}

/// SIFT keypoints of a frame (OpenCV's defaults: 3 layers an octave, contrast
/// threshold 0.04, edge threshold 10, σ 1.6).
pub fn keypoints(img: &ImageView) -> Result<Keypoints, SiftError> {
    let pixels = grey(img);
    let mat = Mat::new_rows_cols_with_data::<u8>(img.height() as i32, img.width() as i32, &pixels)?;
    let mut sift = SIFT::create_def()?;
    let mut found = Vector::<KeyPoint>::new();
    let mut descriptors = Mat::default();
    sift.detect_and_compute(&mat, &core::no_array(), &mut found, &mut descriptors, false)?;
    let points = found.iter().map(|k| Point2::new(f64::from(k.pt().x), f64::from(k.pt().y))).collect();
    Ok(Keypoints { points, descriptors })
}

/// Pairs `(i, j)` of keypoints of `a` and `b` whose best match is clearly better
/// than the second best (distance ratio below `ratio`; Lowe's 0.75 is usual).
pub fn match_ratio(a: &Keypoints, b: &Keypoints, ratio: f32) -> Result<Vec<(usize, usize)>, SiftError> {
    if a.points.is_empty() || b.points.len() < 2 {
        return Ok(Vec::new());
    }
    let matcher = BFMatcher::create(NORM_L2, false)?;
    let mut knn = Vector::<Vector<DMatch>>::new();
    matcher.knn_train_match(&a.descriptors, &b.descriptors, &mut knn, 2, &core::no_array(), false)?;
    Ok(knn
        .iter()
        .filter(|m| m.len() == 2)
        .filter_map(|m| {
            let (best, second) = (m.get(0).ok()?, m.get(1).ok()?);
            (best.distance < ratio * second.distance).then_some((best.query_idx as usize, best.train_idx as usize))
        })
        .collect())
}
