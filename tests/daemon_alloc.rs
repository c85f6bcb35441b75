//! The daemon's per-frame path allocates nothing once warmed up: a camera's
//! tracking stage, the channel to the control loop, the stereo pairing and the
//! heart's step for the pair and the tick, counted by this binary's allocator.

mod support;

use std::sync::Arc;

use mimic::daemon::config::Config;
use mimic::daemon::event::Event;
use mimic::daemon::settings::Settings;
use mimic::daemon::state::{Calibration, Daemon};
use mimic::daemon::tracking::{Observation, TrackStage};
use mimic::vision::calib::{RootFromCamera, Stereo};
use mimic::vision::{ImageView, Layout};
use mimic_ipc::stereo::{Side, StereoPairer};
use mimic_tools::scene::{render, Ball, SceneFile, View, HAND};

#[global_allocator]
static GLOBAL: support::alloc::Counting = support::alloc::Counting;

#[test]
fn a_frame_through_the_daemon_allocates_nothing_once_warmed_up() {
    let scene = SceneFile::parse(include_str!("../examples/board.scene.json")).expect("scene");
    let rig = scene.rig();
    let calib =
        Calibration { stereo: Stereo::from_ini(&rig.icub_eyes_ini()).expect("eyes"), root: RootFromCamera::from_ini(&rig.camera_to_root_ini()).expect("root") };
    let settings = Settings::from_config(&Config::defaults()).expect("settings");
    let (w, h) = (rig.width as usize, rig.height as usize);
    // the board and a hand moving over it, both cameras, rendered before counting
    let frames: Vec<(Vec<u8>, Vec<u8>)> = (0..16)
        .map(|k| {
            let mut balls = scene.still();
            balls.push(Ball { center: nalgebra::Point3::new(-0.32 + 0.004 * k as f64, -0.08, 0.05), radius: 0.008, color: HAND });
            let view = View { balls, ink: vec![] };
            let (mut l, mut r) = (vec![0u8; w * h * 3], vec![0u8; w * h * 3]);
            render(&rig.left, rig.width, rig.height, &view, scene.background, &mut l);
            render(&rig.right, rig.width, rig.height, &view, scene.background, &mut r);
            (l, r)
        })
        .collect();
    let mut stages = [0, 1].map(|k| TrackStage::new(k, &settings.classes).expect("stage"));
    let (tx, rx) = crossbeam_channel::bounded::<Observation>(64);
    let mut pairer = StereoPairer::<Observation>::new(settings.pair_tolerance_ns, settings.pair_hold_ns());
    let mut daemon = Daemon::new(settings, Arc::new(calib), vec![]);
    let mut fx = Vec::with_capacity(64);
    let mut frame = |i: usize, fx: &mut Vec<_>| {
        let (l, r) = &frames[i % frames.len()];
        let stamp = 1_000_000_000 + i as u64 * 50_000_000;
        for (stage, px) in stages.iter_mut().zip([l, r]) {
            let img = ImageView::new(px, w, h, w * 3, Layout::Rgb8).expect("image");
            let obs = stage.process(&img, stamp, i as u64, || stamp).expect("tracked");
            tx.try_send(obs).expect("room in the channel");
        }
        while let Ok(o) = rx.try_recv() {
            let side = if o.camera == 0 { Side::Left } else { Side::Right };
            if let Some((l, r)) = pairer.push(side, o) {
                assert!(l.point(0).is_some() && r.point(0).is_some(), "the hand is seen");
                daemon.step(Event::Pair(l, r), i as f64 * 0.05, fx);
            }
        }
        daemon.step(Event::Tick, i as f64 * 0.05, fx);
        fx.clear();
    };
    for i in 0..32 {
        frame(i, &mut fx);
    }
    let before = support::alloc::allocations();
    for i in 32..132 {
        frame(i, &mut fx);
    }
    let allocated = support::alloc::allocations() - before;
    assert_eq!(allocated, 0, "{allocated} allocations in 100 stereo pairs");
}
