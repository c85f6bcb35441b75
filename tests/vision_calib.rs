//! Calibration files in the iCub's format, undistortion and triangulation.

use mimic::vision::calib::{CalibError, Intrinsics, RootFromCamera, Stereo};
use nalgebra::{Matrix3, Point2, Point3, Rotation3, Vector3};

/// As icub-main's stereoCalib writes it (tabs, `projection`, the QL/QR lists).
const ICUB_EYES: &str = "\
[CAMERA_CALIBRATION_RIGHT]
projection pinhole
w 320
h 240
fx 215.483
fy 214.935
cx 174.868
cy 105.63
k1 -0.343166
k2 0.0987467
p1 -0.00180031
p2 -0.000303536

[CAMERA_CALIBRATION_LEFT]
projection pinhole
w 320
h 240
fx 215.622
fy 215.056
cx 163.367
cy 111.212
k1 -0.367522
k2 0.132343
p1 -0.000399841
p2 -0.00016906

[STEREO_DISPARITY]
HN (0.996239 -0.016423 -0.0850726 -0.0667909 0.0189257 0.999409 0.0286955 -0.00388152 0.084551 -0.0301976 0.995961 -0.0128745 0 0 0 1)
QL ( 0.000000\t 0.000000\t 0.000000\t-0.020714\t-0.001918\t 0.000767\t-0.000575\t-0.000048)
QR ( 0.000000\t 0.000000\t 0.000000\t-0.020714\t-0.001918\t 0.000767\t-0.000575\t-0.000021)
";

#[test]
fn an_icub_eyes_file_reads_as_stereo_calib_wrote_it() {
    let s = Stereo::from_ini(ICUB_EYES).expect("parse");
    assert_eq!(s.left.size, Some((320, 240)));
    assert_eq!((s.left.fx, s.left.k1, s.right.cx, s.right.p2), (215.622, -0.367522, 174.868, -0.000303536));
    assert_eq!(s.t, Vector3::new(-0.0667909, -0.00388152, -0.0128745));
    assert!((s.r.determinant() - 1.0).abs() < 1e-3);
    assert!(s.left.check_size(320, 240).is_ok());
    assert_eq!(s.left.check_size(640, 480), Err(CalibError::Size { calibrated: (320, 240), actual: (640, 480) }));
    // the gaze controller's short form: intrinsics only, no size, no distortion
    let short =
        Intrinsics::from_ini("[CAMERA_CALIBRATION_LEFT]\nfx 219.057 // focal\nfy 219.028\ncx 174.742\ncy 102.874\n", "CAMERA_CALIBRATION_LEFT").expect("short");
    assert_eq!((short.size, short.k1), (None, 0.0));
}

#[test]
fn bad_calibration_files_say_what_is_wrong() {
    let without = |key: &str| ICUB_EYES.lines().filter(|l| !l.starts_with(&format!("{key} "))).collect::<Vec<_>>().join("\n");
    assert_eq!(Stereo::from_ini(&without("fx")), Err(CalibError::Missing { group: "CAMERA_CALIBRATION_LEFT".into(), key: "fx" }));
    assert!(matches!(Stereo::from_ini(&without("HN")), Err(CalibError::Missing { key: "HN", .. })));
    assert!(matches!(Stereo::from_ini("[CAMERA_CALIBRATION_LEFT]\nfx 1\n"), Err(CalibError::Missing { .. })));
    assert!(matches!(Stereo::from_ini(""), Err(CalibError::NoGroup { .. })));
    let nan = ICUB_EYES.replace("fy 215.056", "fy nan");
    assert!(matches!(Stereo::from_ini(&nan), Err(CalibError::NotANumber { .. })), "{:?}", Stereo::from_ini(&nan));
    let word = ICUB_EYES.replace("cx 163.367", "cx middle");
    assert!(matches!(Stereo::from_ini(&word), Err(CalibError::NotANumber { .. })));
    let short_hn = ICUB_EYES.replace(" 0 0 0 1)", " 0 0 1)");
    assert!(matches!(Stereo::from_ini(&short_hn), Err(CalibError::Bad { key: "HN", .. })));
    let sheared = ICUB_EYES.replace("HN (0.996239", "HN (1.5");
    assert!(matches!(Stereo::from_ini(&sheared), Err(CalibError::Bad { key: "HN", .. })));
    let negative = ICUB_EYES.replace("fx 215.622", "fx -215.622");
    assert!(matches!(Stereo::from_ini(&negative), Err(CalibError::Bad { key: "fx", .. })));
    let half_size = ICUB_EYES.replacen("h 240\n", "", 1);
    assert!(matches!(Stereo::from_ini(&half_size), Err(CalibError::Bad { key: "w", .. })));
    assert!(RootFromCamera::from_row_major(&[1.0; 16]).is_err());
    assert!(RootFromCamera::from_row_major(&[f64::NAN; 16]).is_err());
}

#[test]
fn undistortion_inverts_distortion_to_a_hundredth_of_a_pixel_over_the_view() {
    let s = Stereo::from_ini(ICUB_EYES).expect("parse");
    for cam in [s.left, s.right] {
        let mut worst: f64 = 0.0;
        for gy in 0..=24 {
            for gx in 0..=32 {
                let pixel = Point2::new(gx as f64 * 10.0, gy as f64 * 10.0);
                let u = cam.undistort(pixel).unwrap_or_else(|| panic!("{pixel} did not undistort"));
                let back = cam.distort(u);
                let again = Point2::new(cam.fx * back.x + cam.cx, cam.fy * back.y + cam.cy);
                worst = worst.max((again - pixel).norm());
            }
        }
        assert!(worst <= 0.01, "round trip off by {worst} px");
        eprintln!("worst distort-undistort round trip: {worst:.2e} px");
    }
    // a point far outside what the model can invert is refused, not made up
    assert!(s.left.undistort(Point2::new(1e9, -1e9)).is_none());
}

/// Gaussian noise from a fixed seed (Box-Muller).
fn gaussian(state: &mut u64) -> f64 {
    let mut uniform = || {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        ((*state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let (a, b) = (uniform(), uniform());
    (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
}

#[test]
fn a_synthetic_rig_triangulates_to_a_millimetre_at_half_a_metre() {
    // 1280x960 cameras (f = 1000 px) 12 cm apart, verging slightly, with distortion
    let cam = |cx: f64| Intrinsics { size: Some((1280, 960)), fx: 1000.0, fy: 1000.0, cx, cy: 480.0, k1: -0.2, k2: 0.05, p1: 0.001, p2: -0.0005 };
    let r = Rotation3::from_euler_angles(0.01, -0.12, 0.005).into_inner();
    let rig = Stereo { left: cam(640.0), right: cam(630.0), r, t: Vector3::new(-0.12, 0.002, 0.01) };
    let mut state = 0x1234_5678_9abc_def1u64;
    let (mut sq, mut n) = (0.0, 0);
    for i in 0..400 {
        let p = Point3::new(-0.1 + 0.0005 * i as f64, 0.08 * (i as f64 * 0.7).sin(), 0.5 + 0.01 * (i as f64 * 0.3).cos());
        let (l, rt) = (rig.left.project(&p), rig.right.project(&Point3::from(rig.r * p.coords + rig.t)));
        // exact without noise
        let exact = rig.triangulate(l, rt).expect("triangulate");
        assert!((exact.point - p).norm() < 1e-6, "{} m off without noise", (exact.point - p).norm());
        assert!(exact.reprojection_px < 1e-6);
        // 0.25 px of noise on every coordinate
        let mut noisy = |q: Point2<f64>| Point2::new(q.x + 0.25 * gaussian(&mut state), q.y + 0.25 * gaussian(&mut state));
        let t = rig.triangulate(noisy(l), noisy(rt)).expect("triangulate with noise");
        sq += (t.point - p).norm_squared();
        n += 1;
        assert!(t.reprojection_px < 2.0);
    }
    let rms = (sq / n as f64).sqrt();
    eprintln!("triangulation RMS error at 0.5 m with 0.25 px noise: {:.3} mm", rms * 1000.0);
    assert!(rms <= 0.001, "RMS {rms} m");
}

#[test]
fn degenerate_pairs_are_refused() {
    let s = Stereo::from_ini(ICUB_EYES).expect("parse");
    // a point behind the cameras: the same pixel offset the wrong way round
    let behind = s.triangulate(Point2::new(100.0, 100.0), Point2::new(300.0, 100.0));
    assert_eq!(behind, None, "a point behind the cameras is refused");
    // the mirror image of that pair is in front, so the refusal is about depth
    assert!(s.triangulate(Point2::new(300.0, 100.0), Point2::new(100.0, 100.0)).is_some_and(|t| t.point.z > 0.0));
    for bad in [f64::NAN, f64::INFINITY] {
        assert_eq!(s.triangulate(Point2::new(bad, 100.0), Point2::new(100.0, 100.0)), None);
        assert_eq!(s.triangulate(Point2::new(100.0, 100.0), Point2::new(100.0, bad)), None);
    }
    // transforms that are not rigid, or not 16 finite numbers
    let mut scaled = [0.0; 16];
    for (i, v) in [2.0, 2.0, 2.0, 1.0].into_iter().enumerate() {
        scaled[5 * i] = v;
    }
    assert!(RootFromCamera::from_row_major(&scaled).is_err());
    let mut nan = [0.0; 16];
    (0..4).for_each(|i| nan[5 * i] = 1.0);
    nan[3] = f64::NAN;
    assert!(RootFromCamera::from_row_major(&nan).is_err());
    assert!(RootFromCamera::from_row_major(&[1.0; 12]).is_err());
    // a rotation written to six digits, as by hand, is taken; one off by more than 1e-3, or a last row that is not 0 0 0 1, is not
    let (c, sn) = (0.3f64.cos(), 0.3f64.sin());
    let six = |v: f64| format!("{v:.6}").parse::<f64>().unwrap();
    let turned = [six(c), six(-sn), 0.0, 0.1, six(sn), six(c), 0.0, 0.0, 0.0, 0.0, 1.0, 0.3, 0.0, 0.0, 0.0, 1.0];
    assert!(RootFromCamera::from_row_major(&turned).is_ok());
    let mut skewed = turned;
    skewed[1] += 0.005;
    let e = RootFromCamera::from_row_major(&skewed).unwrap_err().to_string();
    assert!(e.contains("CAMERA_TO_ROOT") && e.contains("HN") && e.contains("not a rotation"), "{e}");
    let mut projective = turned;
    projective[12] = 0.1;
    assert!(RootFromCamera::from_row_major(&projective).unwrap_err().to_string().contains("last row"));
    let root = RootFromCamera::from_row_major(&[0.0, 0.0, 1.0, 0.1, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0]).expect("rigid");
    assert_eq!(root.apply(&Point3::new(0.0, 0.0, 0.5)), Point3::new(0.6, 0.0, 0.3));
    assert_eq!(root.r, Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0));
}
