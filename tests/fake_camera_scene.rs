//! The fake camera's scene rendering against mimic's own vision: a marker at a
//! known point, rendered through the rig's distorted lenses, tracked, undistorted
//! and triangulated with the calibration the camera writes, lands where it is; a
//! scripted demonstration tracked frame by frame is the scripted path.

mod support;

use mimic::vision::calib::{RootFromCamera, Stereo};
use mimic::vision::{ColorClass, ImageView, Layout, Tracker};
use mimic_tools::scene::{circle_demo, render, Ball, Board, Rig, View, HAND};
use nalgebra::{Point2, Point3, Vector3};
use support::{beside_mimic, Kill};

fn hand_class() -> Vec<ColorClass> {
    vec![ColorClass { name: "hand".into(), min: [180, 0, 180], max: [255, 90, 255], min_area: 4 }]
}

fn rig() -> Rig {
    Rig::looking_at(640, 480, Point3::new(-0.07, -0.034, 0.32), Point3::new(-0.4, -0.05, 0.0), 0.068)
}

fn centroid(tracker: &mut Tracker, px: &[u8], w: u32, h: u32) -> Option<Point2<f64>> {
    let img = ImageView::new(px, w as usize, h as usize, w as usize * 3, Layout::Rgb8).expect("image");
    tracker.find(&img).expect("track")[0].map(|m| Point2::new(m.x, m.y))
}

#[test]
fn a_rendered_marker_triangulates_within_a_millimetre_at_half_a_metre() {
    let rig = rig();
    let stereo = Stereo::from_ini(&rig.icub_eyes_ini()).expect("the written icubEyes.ini reads back");
    let root = RootFromCamera::from_ini(&rig.camera_to_root_ini()).expect("the written transform reads back");
    let (w, h) = (rig.width, rig.height);
    let mut tracker = Tracker::new(&hand_class(), Layout::Rgb8).expect("tracker");
    let (mut left, mut right) = (vec![0u8; (w * h * 3) as usize], vec![0u8; (w * h * 3) as usize]);
    let mut worst: f64 = 0.0;
    // points 0.5 m in front of the left eye, across the view
    for (dx, dy) in [(0.0, 0.0), (0.08, 0.05), (-0.1, -0.06), (0.12, -0.08), (-0.05, 0.1)] {
        let in_left = Vector3::new(dx, dy, 0.5);
        let truth = Point3::from(rig.left.r * in_left + rig.left.t);
        let view = View { balls: vec![Ball { center: truth, radius: 0.008, color: HAND }], ink: vec![] };
        render(&rig.left, w, h, &view, [90, 90, 90], &mut left);
        render(&rig.right, w, h, &view, [90, 90, 90], &mut right);
        let (l, r) = (centroid(&mut tracker, &left, w, h).expect("seen left"), centroid(&mut tracker, &right, w, h).expect("seen right"));
        let t = stereo.triangulate(l, r).expect("triangulated");
        let err = (root.apply(&t.point) - truth).norm();
        worst = worst.max(err);
        assert!(err < 0.001, "{truth:?} triangulated {:.2} mm off (reprojection {:.3} px)", err * 1000.0, t.reprojection_px);
    }
    eprintln!("worst triangulation error of a rendered marker at 0.5 m: {:.3} mm", worst * 1000.0);
}

#[test]
fn a_scripted_demonstration_tracked_frame_by_frame_is_the_scripted_path() {
    let rig = rig();
    let board = Board { center: [-0.32, -0.08, 0.0], rotation_deg: [0.0, 0.0, 20.0], size: 0.15 };
    let demo = circle_demo(&board, 4, 20.0, 0.001);
    let (w, h) = (rig.width, rig.height);
    let mut tracker = Tracker::new(&hand_class(), Layout::Rgb8).expect("tracker");
    let mut px = vec![0u8; (w * h * 3) as usize];
    let mut worst: f64 = 0.0;
    for (p, _) in &demo {
        let view = View { balls: vec![Ball { center: *p, radius: 0.008, color: HAND }], ink: vec![] };
        render(&rig.left, w, h, &view, [90, 90, 90], &mut px);
        let seen = centroid(&mut tracker, &px, w, h).expect("the hand is seen");
        let (u, v) = rig.left.lens.project(&rig.left.to_camera(p)).expect("in front");
        worst = worst.max((seen - Point2::new(u, v)).norm());
    }
    assert!(worst < 1.0, "a tracked frame is {worst:.3} px from the scripted path");
    eprintln!("{} frames of a scripted circle: tracked within {worst:.3} px", demo.len());
}

#[test]
fn the_fake_camera_publishes_a_scene_as_a_stereo_pair_with_one_stamp() {
    use mimic_ipc::frames::FrameSubscriber;
    let exe = std::path::Path::new(env!("CARGO_BIN_EXE_mimic")).with_file_name("mimic-fake-camera");
    assert!(exe.exists(), "{} is missing: build the workspace (cargo test --workspace)", exe.display());
    let dir = tempfile::tempdir().expect("temp dir");
    let scene = dir.path().join("scene.json");
    std::fs::write(
        &scene,
        r#"{"version": 1, "width": 320, "height": 240,
        "boards": [{"name": "A", "center": [-0.32, -0.08, 0.0], "rotation_deg": [0, 0, 20], "size": 0.15}],
        "demo": {"mark": "circle", "cell": 4}}"#,
    )
    .expect("scene");
    let (l, r) = (format!("scene-l-{}", std::process::id()), format!("scene-r-{}", std::process::id()));
    let (mut left, mut right) = (FrameSubscriber::open(&l).expect("subscribe"), FrameSubscriber::open(&r).expect("subscribe"));
    let mut camera = std::process::Command::new(&exe)
        .arg("--scene")
        .arg(&scene)
        .args(["--pair", &format!("{l},{r}"), "--rate", "40", "--demo-at", "0", "--count", "400"])
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start mimic-fake-camera");
    let mut classes = hand_class();
    classes.push(ColorClass { name: "red".into(), min: [180, 0, 0], max: [255, 90, 90], min_area: 4 });
    let mut tracker = Tracker::new(&classes, Layout::Rgb8).expect("tracker");
    let (mut pairs, mut hands, mut corners) = (0, 0, 0);
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    while pairs < 60 && std::time::Instant::now() < deadline {
        let (Some(a), Some(b)) =
            (left.latest(std::time::Duration::from_secs(2)).expect("left"), right.latest(std::time::Duration::from_secs(2)).expect("right"))
        else {
            continue;
        };
        if a.header().sequence != b.header().sequence {
            continue;
        }
        assert_eq!(a.header().capture_ns, b.header().capture_ns, "one capture stamp a pair");
        assert_eq!((a.header().width, a.header().height), (320, 240));
        pairs += 1;
        let img = ImageView::new(a.pixels(), 320, 240, 320 * 3, Layout::Rgb8).expect("image");
        let seen = tracker.find(&img).expect("track");
        // the hand passes in front of the corner on its way
        corners += usize::from(seen[1].is_some());
        hands += usize::from(seen[0].is_some());
    }
    let _ = camera.kill();
    let _ = camera.wait();
    assert!(pairs >= 60, "{pairs} pairs");
    assert!(hands > 30, "the demonstrating hand is in view in {hands} of {pairs} pairs");
    assert!(corners > pairs * 3 / 4, "the board's red corner is in view in {corners} of {pairs} pairs");
}

#[test]
fn the_loop_closes_through_the_cameras_with_the_fake_robot() {
    use mimic_ipc::frames::FrameSubscriber;
    use std::time::{Duration, Instant};
    let y = support::Yarp::start_mimic();
    let ns = y.ns.addr.to_string();
    let _robot = Kill(beside_mimic("mimic-fake-robot").args(["--name-server", &ns]).spawn().expect("fake robot"));
    let state = "/icub/cartesianController/left_arm/state:o";
    y.wait_for(state);
    let dir = tempfile::tempdir().expect("temp dir");
    let scene_file = dir.path().join("scene.json");
    let scene_text = r#"{"version": 1, "boards": [{"name": "A", "center": [-0.32, -0.08, 0.0], "rotation_deg": [0, 0, 20], "size": 0.15}]}"#;
    std::fs::write(&scene_file, scene_text).expect("scene");
    let (l, r) = (format!("loop-l-{}", std::process::id()), format!("loop-r-{}", std::process::id()));
    let mut left = FrameSubscriber::open(&l).expect("subscribe");
    let mut camera = Kill(
        beside_mimic("mimic-fake-camera")
            .arg("--scene")
            .arg(&scene_file)
            .args(["--pair", &format!("{l},{r}"), "--follow", state, "--transport", "both", "--yarp-pair", "/test/cam/left,/test/cam/right"])
            .args(["--name", "/test/fakecam", "--name-server", &ns])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("fake camera"),
    );
    y.wait_for("/test/fakecam/rpc");
    y.wait_for("/test/cam/left");
    // the robot moves its hand above the board, all the way (a tolerance of 0, not its
    // 1 cm); the camera renders it there
    let target = Point3::new(-0.30, -0.07, 0.06);
    assert!(y.run("yarp", &["rpc", "/icub/cartesianController/left_arm/rpc:i"], "set tol 0\n").contains("[ack]"));
    y.run(
        "yarp",
        &["write", "/test/go", "/icub/cartesianController/left_arm/command:i"],
        &format!("[go] [xyz] 0.3 ({} {} {})\n", target.x, target.y, target.z),
    );
    let rig = mimic_tools::scene::SceneFile::parse(scene_text).expect("scene").rig();
    let (u, v) = rig.left.lens.project(&rig.left.to_camera(&target)).expect("in view");
    let mut tracker = Tracker::new(&hand_class(), Layout::Rgb8).expect("tracker");
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut off = f64::INFINITY;
    while off > 0.5 && Instant::now() < deadline {
        if let Some(f) = left.latest(Duration::from_secs(1)).expect("frames") {
            let img = ImageView::new(f.pixels(), 640, 480, 640 * 3, Layout::Rgb8).expect("image");
            if let Some(m) = tracker.find(&img).expect("track")[0] {
                off = (Point2::new(m.x, m.y) - Point2::new(u, v)).norm();
            }
        }
    }
    assert!(off <= 0.5, "the rendered hand is {off:.2} px from where the robot's hand is");
    // the scene changes while everything runs, through the camera's RPC port
    // each answered once it is carried out: what the scene cannot do is a failure that says why
    let asked = [
        ("board A -0.32 -0.08 0.1 0 0 30 0.12", "[ok]"),
        ("fly away", "[fail] \"not understood; say board NAME"),
        ("demo 4 Z", "[fail] \"no board Z; the scene has A\""),
        ("show Q", "[fail] \"no board Q; the scene has A\""),
        ("mark 3 Q", "[fail] \"no board Q; the scene has A\""),
        ("board B 1e308 0 0 0 0 0 0.1", "[fail] \"board B: its centre is at most 10 m"),
        ("reach 1", "[fail] \"reach 1: the scene has no reach to script\""),
        ("mark 3 A", "[ok]"),
        ("help", "[ok] \"board NAME x y z roll pitch yaw size | demo CELL [BOARD]"),
    ];
    let lines: String = asked.iter().map(|(line, _)| format!("{line}\n")).collect();
    let rpc = y.run("yarp", &["rpc", "/test/fakecam/rpc"], &lines);
    let answers: Vec<&str> = rpc.lines().filter_map(|l| l.strip_prefix("Response: ")).collect();
    assert_eq!(answers.len(), asked.len(), "{rpc}");
    for ((line, want), got) in asked.iter().zip(&answers) {
        assert!(got.starts_with(want), "{line}: {got}");
    }
    // and the same pairs go out as YARP images, to a real yarp read
    let out = y.run_for("yarp", &["read", "/test/r", "/test/cam/left"], Duration::from_secs(5));
    assert!(out.lines().any(|l| l.starts_with("[mat] [rgb] (3 921600 8 640 480) {")), "{}", &out[..out.len().min(200)]);
    // SIGTERM: the camera says so, unregisters its ports and exits cleanly
    let _ = std::process::Command::new("kill").args(["-TERM", &camera.0.id().to_string()]).status();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut camera.0.stderr.take().expect("stderr"), &mut err).expect("camera's stderr");
    let status = camera.0.wait().expect("camera exit");
    assert!(status.success() && err.contains("mimic-fake-camera: stopping (SIGTERM)"), "{status}: {err}");
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
    for name in ["/test/fakecam/rpc", "/test/cam/left", "/test/cam/right"] {
        assert!(rt.block_on(y.ns.query(name)).is_err(), "{name} still registered");
    }
}

#[test]
fn a_board_seen_by_its_corners_gives_its_cells_corners_within_a_fraction_of_a_pixel() {
    use mimic::vision::board::BoardView;
    use mimic_tools::scene::{SceneFile, CORNERS};
    let text = r#"{"version": 1, "boards": [{"name": "B", "center": [-0.30, -0.06, 0.05], "rotation_deg": [12, -8, 35], "size": 0.12}]}"#;
    let scene = SceneFile::parse(text).expect("scene");
    let rig = scene.rig();
    let lens = Stereo::from_ini(&rig.icub_eyes_ini()).expect("calibration").left;
    let (w, h) = (rig.width, rig.height);
    let mut px = vec![0u8; (w * h * 3) as usize];
    render(&rig.left, w, h, &View { balls: scene.still(), ink: vec![] }, scene.background, &mut px);
    let classes: Vec<ColorClass> = CORNERS
        .iter()
        .map(|(name, c)| {
            let lo = c.map(|v| v.saturating_sub(35));
            let hi = c.map(|v| v.saturating_add(35));
            ColorClass { name: name.to_string(), min: lo, max: hi, min_area: 4 }
        })
        .collect();
    let mut tracker = Tracker::new(&classes, Layout::Rgb8).expect("tracker");
    let img = ImageView::new(&px, w as usize, h as usize, w as usize * 3, Layout::Rgb8).expect("image");
    let seen = tracker.find(&img).expect("track");
    let corners: Vec<Point2<f64>> = seen.iter().map(|m| m.map(|m| Point2::new(m.x, m.y)).expect("every corner seen")).collect();
    let view = BoardView::from_corners(&[corners[0], corners[1], corners[2], corners[3]], &lens).expect("a homography");
    let board = scene.board_named(Some("B")).expect("board");
    let mut worst: f64 = 0.0;
    for k in 0..9 {
        let cell = view.cell(k, &lens).expect("cell corners");
        let (i, j) = ((k % 3) as f64, (k / 3) as f64);
        let (u0, v0) = (i / 3.0 - 0.5, j / 3.0 - 0.5);
        for (f, (u, v)) in cell.iter().zip([(u0, v0), (u0 + 1.0 / 3.0, v0), (u0 + 1.0 / 3.0, v0 + 1.0 / 3.0), (u0, v0 + 1.0 / 3.0)]) {
            let truth = rig.left.lens.project(&rig.left.to_camera(&board.at(u, v))).expect("in view");
            worst = worst.max((Point2::new(f.pos.x, f.pos.y) - Point2::new(truth.0, truth.1)).norm());
        }
    }
    assert!(worst < 0.5, "a cell corner is {worst:.3} px from where it is");
    eprintln!("cell corners through the board's homography: within {worst:.3} px");
    assert_eq!(view.grid("B", &lens).len(), 16);
    // three corners on a line (a straight line before the lens bends it), or two in one place, make no board
    let (a, c) = (lens.undistort(corners[0]).expect("a"), lens.undistort(corners[2]).expect("c"));
    let mid = lens.project(&nalgebra::Point3::new((a.x + c.x) / 2.0, (a.y + c.y) / 2.0, 1.0));
    assert!(BoardView::from_corners(&[corners[0], mid, corners[2], corners[3]], &lens).is_none());
    assert!(BoardView::from_corners(&[corners[0], corners[0], corners[2], corners[3]], &lens).is_none());
}

#[test]
fn two_image_paths_triangulate_into_the_root_frame_and_disagreeing_ones_are_refused() {
    use mimic::vision::calib::PathError;
    let rig = rig();
    let stereo = Stereo::from_ini(&rig.icub_eyes_ini()).expect("calibration");
    let root = RootFromCamera::from_ini(&rig.camera_to_root_ini()).expect("transform");
    // a 20 cm arc above a table, in the root frame
    let truth: Vec<Point3<f64>> = (0..50)
        .map(|i| {
            let s = i as f64 / 49.0;
            Point3::new(-0.35 + 0.1 * s, -0.15 + 0.2 * s, 0.05 + 0.08 * (std::f64::consts::PI * s).sin())
        })
        .collect();
    let project = |cam: &mimic_tools::scene::Camera| -> Vec<Point2<f64>> {
        truth.iter().map(|p| cam.lens.project(&cam.to_camera(p)).map(|(u, v)| Point2::new(u, v)).expect("in view")).collect()
    };
    let (left, right) = (project(&rig.left), project(&rig.right));
    let path = stereo.triangulate_path(&root, &left, &right, 0.5).expect("triangulated");
    let worst = path.iter().zip(&truth).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
    assert!(worst < 1e-6, "{worst} m");
    // one point of the right path moved 3 px up: the rays no longer meet there
    let mut off = right.clone();
    off[20].y -= 3.0;
    assert!(matches!(stereo.triangulate_path(&root, &left, &off, 0.5), Err(PathError::Disagree { index: 20, .. })));
    assert!(matches!(stereo.triangulate_path(&root, &left, &right[1..], 0.5), Err(PathError::Lengths { .. })));
}

#[test]
fn a_scene_camera_held_up_goes_on_at_its_next_slot_not_with_a_burst_of_the_pairs_it_missed() {
    use mimic_ipc::frames::FrameSubscriber;
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().expect("temp dir");
    let scene = dir.path().join("scene.json");
    std::fs::write(&scene, r#"{"version": 1, "width": 160, "height": 120}"#).expect("scene");
    let (l, r) = (format!("held-l-{}", std::process::id()), format!("held-r-{}", std::process::id()));
    let mut left = FrameSubscriber::open(&l).expect("subscribe");
    let camera =
        Kill(beside_mimic("mimic-fake-camera").arg("--scene").arg(&scene).args(["--pair", &format!("{l},{r}"), "--rate", "20"]).spawn().expect("camera"));
    let pid = camera.0.id().to_string();
    let signal = |s: &str| assert!(std::process::Command::new("kill").args([s, &pid]).status().expect("kill").success());
    // every pair's stamp in order, the camera stopped for 600 ms (12 periods) on the way
    let (mut stamps, mut held) = (Vec::new(), false);
    let deadline = Instant::now() + Duration::from_secs(30);
    while stamps.len() < 40 && Instant::now() < deadline {
        if let Some(f) = left.next(Duration::from_secs(2), Duration::from_secs(5)).expect("left") {
            stamps.push(f.header().capture_ns);
        }
        if stamps.len() == 10 && !held {
            signal("-STOP");
            std::thread::sleep(Duration::from_millis(600));
            signal("-CONT");
            held = true;
        }
    }
    assert!(stamps.len() >= 40, "{} pairs", stamps.len());
    let gaps: Vec<f64> = stamps.windows(2).map(|w| (w[1] as f64 - w[0] as f64) * 1e-6).collect();
    // 50 ms apart; a late wake-up may bring one pair closer to the next, a burst brings them all
    let least = gaps.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(least > 15.0, "pairs {least:.1} ms apart: {gaps:.1?}");
    assert!(gaps.iter().any(|&g| g > 500.0), "the hold shows as one long gap: {gaps:.1?}");
}
