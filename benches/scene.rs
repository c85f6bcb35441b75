//! The fake camera's cost per stereo pair: rendering a 640x480 scene (a board's
//! four corner markers, a loose marker and the hand) into both images, beside
//! the floor of filling both with the background and nothing else.

use criterion::{criterion_group, criterion_main, Criterion};
use mimic_tools::scene::{render, Ball, SceneFile, View, HAND};
use nalgebra::Point3;

fn bench(c: &mut Criterion) {
    let scene = SceneFile::parse(
        r#"{"version": 1, "boards": [{"name": "A", "center": [-0.32, -0.08, 0.0], "rotation_deg": [0, 0, 20], "size": 0.15}],
            "markers": [{"name": "cup", "pos": [-0.3, 0.05, 0.02], "color": [40, 200, 200], "radius": 0.02}]}"#,
    )
    .expect("scene");
    let rig = scene.rig();
    let mut view = View { balls: scene.still(), ink: vec![] };
    view.balls.push(Ball { center: Point3::new(-0.3, -0.1, 0.05), radius: 0.008, color: HAND });
    let n = (rig.width * rig.height * 3) as usize;
    let (mut left, mut right) = (vec![0u8; n], vec![0u8; n]);
    let mut g = c.benchmark_group("fake camera 640x480 stereo pair");
    g.bench_function("render the scene", |b| {
        b.iter(|| {
            render(&rig.left, rig.width, rig.height, &view, scene.background, &mut left);
            render(&rig.right, rig.width, rig.height, &view, scene.background, &mut right);
        })
    });
    let empty = View::default();
    g.bench_function("floor: background only", |b| {
        b.iter(|| {
            render(&rig.left, rig.width, rig.height, &empty, scene.background, &mut left);
            render(&rig.right, rig.width, rig.height, &empty, scene.background, &mut right);
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
