//! The planner end to end through its public API: scene maps, self-mapping,
//! forced waypoints, and random input that must never panic.

use mimic::metrics::score;
use mimic::plan::{plan, Control, Label, Params, PlanError, Planner, Point, Problem, Units, Warp, WarpKind};
use proptest::prelude::*;

type P2 = Point<2>;

fn reach(n: usize) -> Vec<P2> {
    (0..n)
        .map(|i| {
            let t = i as f64 / (n - 1) as f64;
            P2::new(20.0 + 200.0 * t, 180.0 - 120.0 * t - 50.0 * (std::f64::consts::PI * t).sin())
        })
        .collect()
}

fn features() -> Vec<P2> {
    vec![P2::new(230.0, 50.0), P2::new(260.0, 60.0), P2::new(240.0, 90.0), P2::new(120.0, 150.0)]
}

fn controls_through(map: impl Fn(P2) -> P2) -> Vec<Control<2>> {
    features().into_iter().enumerate().map(|(i, f)| Control { from: f, to: map(f), label: Label::Feature(format!("f{i}")) }).collect()
}

#[test]
fn an_affine_scene_moves_every_point_to_within_r_plus_half_a_cell() {
    let map = |p: P2| P2::new(0.9 * p.x - 0.25 * p.y + 40.0, 0.3 * p.x + 1.05 * p.y - 20.0);
    let template = reach(120);
    let controls = controls_through(map);
    for (r, h) in [(2.0, 1.0), (0.3, 1.0), (1.0, 0.5), (3.0, 2.0)] {
        let params = Params { relax_radius: r, lattice: h, ..Params::default() };
        let problem = Problem { template: &template, start: map(template[0]), features: &controls, waypoints: &[], params };
        let plan = plan(&problem).unwrap();
        assert_eq!(plan.warp.kind, WarpKind::Tps);
        let bound = r + h / 2.0 * 2f64.sqrt();
        for (m, q) in template.iter().zip(&plan.path).skip(1) {
            let d = (map(*m) - q).norm();
            assert!(d <= bound + 1e-9, "r {r} h {h}: {d} > {bound}");
        }
    }
}

#[test]
fn an_affine_scene_in_3d_moves_every_point_to_within_r_plus_half_a_cell() {
    type P3 = Point<3>;
    let map = |p: P3| P3::new(0.9 * p.x - 0.1 * p.z + 0.05, 0.2 * p.x + p.y, 1.1 * p.z + 0.1 * p.y - 0.02);
    let template: Vec<P3> = (0..80)
        .map(|i| {
            let t = i as f64 / 79.0;
            P3::new(0.1 + 0.3 * t, 0.2 * (3.0 * t).sin(), 0.05 + 0.2 * t * t)
        })
        .collect();
    let feats = [P3::new(0.4, 0.0, 0.3), P3::new(0.45, 0.05, 0.2), P3::new(0.35, 0.1, 0.25), P3::new(0.2, -0.1, 0.1)];
    let controls: Vec<Control<3>> = feats.iter().enumerate().map(|(i, f)| Control { from: *f, to: map(*f), label: Label::Feature(format!("f{i}")) }).collect();
    let params = Params { relax_radius: 0.004, lattice: 0.002, ..Params::default() };
    let problem = Problem { template: &template, start: map(template[0]), features: &controls, waypoints: &[], params };
    let plan = plan(&problem).unwrap();
    let bound = 0.004 + 0.001 * 3f64.sqrt();
    for (m, q) in template.iter().zip(&plan.path) {
        assert!((map(*m) - q).norm() <= bound + 1e-12);
    }
}

#[test]
fn mapping_a_template_onto_its_own_scene_keeps_r_above_0_9999() {
    let template = reach(200);
    let controls = controls_through(|p| p);
    let problem = Problem { template: &template, start: template[0], features: &controls, waypoints: &[], params: Params::default() };
    let plan = plan(&problem).unwrap();
    let s = score(&template, &plan.path).unwrap();
    assert!(s.r.unwrap() >= 0.9999, "{s:?}");
    // the route may cut a corner by up to r = 2 px, never more
    assert!(s.msd <= 4.0, "{s:?}");
}

#[test]
fn forced_waypoints_are_passed_within_tolerance() {
    let template = reach(150);
    let controls = controls_through(|p| p + P2::new(15.0, -10.0));
    let waypoints = [P2::new(110.0, 60.0), P2::new(200.0, 30.0)];
    for tol in [0.5, 2.0] {
        let params = Params { waypoint_tolerance: Some(tol), ..Params::default() };
        let problem = Problem { template: &template, start: P2::new(30.0, 175.0), features: &controls, waypoints: &waypoints, params };
        let plan = plan(&problem).unwrap();
        assert!(plan.adjustments >= 1);
        assert_eq!(plan.warp.control_points, 1 + controls.len() + plan.adjustments);
        for b in &waypoints {
            let d = plan.path.iter().map(|p| (p - b).norm()).fold(f64::INFINITY, f64::min);
            assert!(d <= tol, "waypoint {b:?} stays {d} away");
        }
    }
}

#[test]
fn a_waypoint_already_on_the_path_needs_no_adjustment() {
    let template = reach(100);
    let controls = controls_through(|p| p);
    let problem = Problem { template: &template, start: template[0], features: &controls, waypoints: &[template[50]], params: Params::default() };
    assert_eq!(plan(&problem).unwrap().adjustments, 0);
}

/// The first path point after `from` within `tol` of `b`.
fn first_pass(path: &[P2], from: usize, b: &P2, tol: f64) -> Option<usize> {
    (from..path.len()).find(|&i| (path[i] - b).norm() <= tol + 1e-9)
}

#[test]
fn waypoints_are_visited_in_the_order_given() {
    // a straight demonstration; the second waypoint lies nearer its start than the first
    let template: Vec<P2> = (0..100).map(|i| P2::new(i as f64 * 2.0, 0.0)).collect();
    let waypoints = [P2::new(140.0, 12.0), P2::new(60.0, 12.0)];
    let problem = Problem { template: &template, start: template[0], features: &[], waypoints: &waypoints, params: Params::default() };
    let plan = plan(&problem).expect("a plan");
    let first = first_pass(&plan.path, 0, &waypoints[0], 2.0).expect("waypoint 0 passed");
    assert!(first_pass(&plan.path, first + 1, &waypoints[1], 2.0).is_some(), "waypoint 1 is passed after waypoint 0");
    assert!(plan.pinned.iter().all(|(j, l)| plan.pinned.iter().all(|(k, m)| (j < k) == (l < m) || j == k)), "pins in waypoint order: {:?}", plan.pinned);
}

#[test]
fn many_far_waypoints_in_order_never_fold_the_path() {
    let template: Vec<P2> = (0..200).map(|i| P2::new(i as f64, (i as f64 * 0.05).sin() * 10.0)).collect();
    // twelve waypoints 60 px off the demonstration, along it
    let waypoints: Vec<P2> = (0..12).map(|k| P2::new(10.0 + 15.0 * k as f64, 60.0)).collect();
    let problem = Problem { template: &template, start: template[0], features: &[], waypoints: &waypoints, params: Params::default() };
    let plan = plan(&problem).expect("a plan");
    // the final warp: the start and each pinned point to its waypoint
    let mut controls = vec![Control { from: template[0], to: template[0], label: Label::Start }];
    controls.extend(plan.pinned.iter().map(|&(j, l)| Control { from: template[l], to: waypoints[j], label: Label::Waypoint(j) }));
    let warp = Warp::fit(&controls, 0.0).expect("the plan's warp");
    let warped: Vec<P2> = template.iter().map(|m| warp.apply(m)).collect();
    let (lo, hi) = warped.iter().chain(&waypoints).fold((P2::repeat(f64::INFINITY), P2::repeat(f64::NEG_INFINITY)), |(lo, hi), p| (lo.inf(p), hi.sup(p)));
    assert!(lo.x > -20.0 && hi.x < 230.0 && lo.y > -20.0 && hi.y < 80.0, "the warp itself stays near the scene: {lo:?} to {hi:?}");
    // every planned point within the relaxation of that box
    for (i, p) in plan.path.iter().enumerate() {
        assert!(p.x >= lo.x - 2.0 && p.x <= hi.x + 2.0 && p.y >= lo.y - 2.0 && p.y <= hi.y + 2.0, "point {i} at {p:?} leaves the box {lo:?} to {hi:?}");
    }
    let mut from = 0;
    for (j, b) in waypoints.iter().enumerate() {
        from = first_pass(&plan.path, from, b, 2.0).unwrap_or_else(|| panic!("waypoint {j} not passed in its order")) + 1;
    }
}

#[test]
fn a_waypoint_near_the_end_leaves_room_for_those_after_it() {
    // both waypoints are nearest the last point; in order, the first takes the middle one
    let template = [P2::new(0.0, 0.0), P2::new(10.0, 0.0), P2::new(20.0, 0.0)];
    let waypoints = [P2::new(18.0, 5.0), P2::new(20.0, 10.0)];
    let problem = Problem { template: &template, start: template[0], features: &[], waypoints: &waypoints, params: Params::default() };
    let plan = plan(&problem).expect("a plan: waypoint 0 at point 1, waypoint 1 at point 2");
    assert_eq!(plan.pinned, [(0, 1), (1, 2)]);
    assert_eq!(plan.path[1..], waypoints);
}

#[test]
fn messages_name_the_control_point_thrown_far_and_print_huge_numbers_short() {
    let template = reach(50);
    let mut controls = controls_through(|p| p);
    controls[0].to = P2::new(1e300, 100.0);
    let problem = Problem { template: &template, start: template[0], features: &controls, waypoints: &[], params: Params::default() };
    let e = plan(&problem).expect_err("a warp thrown 1e300 out").to_string();
    assert!(e.contains("the control point mapped farthest out: feature \"f0\", to [1e300, 100.0]"), "{e}");
    let params = Params { lattice: 1e300, ..Params::default() };
    let problem = Problem { template: &template, start: template[0], features: &[], waypoints: &[], params };
    let e = plan(&problem).expect_err("a lattice past the scene").to_string();
    assert!(e.contains("lattice 1e300 and") && e.len() < 400, "{e}");
}

#[test]
fn a_one_point_plan_costs_plus_zero() {
    let template = [P2::new(3.0, 4.0)];
    let problem = Problem { template: &template, start: template[0], features: &[], waypoints: &[], params: Params::default() };
    let plan = plan(&problem).expect("a plan of one point");
    assert!(plan.cost == 0.0 && plan.cost.is_sign_positive(), "{}", plan.cost);
}

#[test]
fn an_impossible_set_of_waypoints_is_an_error_that_names_them() {
    // Two path points, the first fixed to the start: room for one forced waypoint only.
    let template = [P2::new(0.0, 0.0), P2::new(10.0, 0.0)];
    let waypoints = [P2::new(50.0, 50.0), P2::new(-40.0, 80.0)];
    let problem = Problem { template: &template, start: template[0], features: &[], waypoints: &waypoints, params: Params::default() };
    match plan(&problem) {
        Err(e @ PlanError::OutOfOrder { index: 1, .. }) => assert!(e.to_string().contains("waypoint 1"), "{e}"),
        other => panic!("expected waypoint 1 out of order, got {other:?}"),
    }
    // A path that never leaves its start has no template point to pin at all.
    let still = [P2::new(5.0, 5.0); 10];
    let problem = Problem { template: &still, start: still[0], features: &[], waypoints: &waypoints[..1], params: Params::default() };
    assert!(matches!(plan(&problem), Err(PlanError::UnmetWaypoints(_))));
}

#[test]
fn bad_parameters_and_values_are_errors() {
    let template = reach(10);
    let base = Problem { template: &template, start: template[0], features: &[], waypoints: &[], params: Params::default() };
    for (params, name) in [
        (Params { lattice: 0.0, ..Params::default() }, "lattice"),
        (Params { relax_radius: -1.0, ..Params::default() }, "relax_radius"),
        (Params { lambda: f64::NAN, ..Params::default() }, "lambda"),
        (Params { waypoint_tolerance: Some(f64::INFINITY), ..Params::default() }, "waypoint_tolerance"),
    ] {
        match plan(&Problem { params, ..base.clone() }) {
            Err(PlanError::BadParam { name: got, .. }) => assert_eq!(got, name),
            other => panic!("{name}: {other:?}"),
        }
    }
    assert_eq!(plan(&Problem { template: &[], ..base.clone() }), Err(PlanError::EmptyPath));
    let nan = [P2::new(f64::NAN, 0.0)];
    assert!(matches!(plan(&Problem { waypoints: &nan, ..base.clone() }), Err(PlanError::NonFinite { .. })));
    let err = plan(&Problem { start: P2::new(0.0, f64::INFINITY), ..base }).unwrap_err();
    assert!(err.to_string().contains("task start"), "{err}");
}

#[test]
fn replanning_with_one_planner_gives_the_same_plan_as_a_fresh_one() {
    let template = reach(300);
    let controls = controls_through(|p| P2::new(p.y * 0.5 + 100.0, -p.x * 0.5 + 300.0));
    let waypoints = [P2::new(150.0, 200.0)];
    let problem = Problem { template: &template, start: P2::new(200.0, 280.0), features: &controls, waypoints: &waypoints, params: Params::default() };
    let fresh = plan(&problem).unwrap();
    let mut planner = Planner::default();
    let other = Problem { waypoints: &[], ..problem.clone() };
    planner.plan(&other).unwrap();
    assert_eq!(planner.plan(&problem).unwrap(), fresh);
    assert_eq!(planner.plan(&problem).unwrap(), fresh);
}

fn point() -> impl Strategy<Value = P2> {
    (-300.0..300.0f64, -300.0..300.0f64).prop_map(|(x, y)| P2::new(x, y))
}

/// Mostly ordinary values, sometimes a repeat of the one before (a paused hand).
fn template() -> impl Strategy<Value = Vec<P2>> {
    prop::collection::vec((point(), prop::bool::weighted(0.2)), 1..40).prop_map(|v| {
        let mut out: Vec<P2> = Vec::with_capacity(v.len());
        for (p, repeat) in v {
            out.push(if repeat && !out.is_empty() { out[out.len() - 1] } else { p });
        }
        out
    })
}

/// One random problem: the template, the start, the features (some reusing a
/// template point, to reach the degenerate cases), waypoints and parameters.
type Random = (Vec<P2>, P2, Vec<(P2, P2, bool)>, Vec<P2>, f64, f64, f64);

fn problem() -> impl Strategy<Value = Random> {
    (
        template(),
        point(),
        prop::collection::vec((point(), point(), prop::bool::weighted(0.15)), 0..6),
        prop::collection::vec(point(), 0..3),
        0.1..5.0f64,
        0.2..3.0f64,
        prop::sample::select(vec![0.0, 0.0, 1e-3, 1.0, 100.0]),
    )
}

/// Random problems never panic; a plan keeps the planner's promises; a refusal
/// is one that the input explains (coincident or degenerate control points,
/// unreachable waypoints), and refusals stay a minority: a planner that always
/// failed would fail this test.
#[test]
fn random_problems_never_panic_and_keep_their_promises() {
    const CASES: u32 = 300;
    let refused = std::cell::RefCell::new(std::collections::BTreeMap::<String, u32>::new());
    let kept = std::cell::RefCell::new(Planner::default());
    // A fixed seed: the share of refusals is a property of the generator, and a
    // bound on it must not flake.
    let rng = proptest::test_runner::TestRng::deterministic_rng(proptest::test_runner::RngAlgorithm::ChaCha);
    let mut runner = proptest::test_runner::TestRunner::new_with_rng(ProptestConfig::with_cases(CASES), rng);
    let result = runner.run(&problem(), |(template, start, feats, waypoints, r, h, lambda)| {
        let controls: Vec<Control<2>> = feats
            .iter()
            .enumerate()
            .map(|(i, (a, b, reuse))| Control { from: if *reuse { template[i % template.len()] } else { *a }, to: *b, label: Label::Feature(format!("f{i}")) })
            .collect();
        let params = Params { relax_radius: r, lattice: h, lambda, waypoint_tolerance: None };
        let problem = Problem { template: &template, start, features: &controls, waypoints: &waypoints, params };
        // one planner through all the cases, as the daemon keeps one: what it kept
        // from the problems before changes nothing, a refusal included
        let fresh = plan(&problem);
        prop_assert_eq!(&kept.borrow_mut().plan(&problem), &fresh, "a kept planner's plan differs from a fresh one's");
        let plan = match fresh {
            Ok(plan) => plan,
            Err(e) => {
                let kind = match &e {
                    PlanError::Coincident { .. } => "coincident",
                    PlanError::Singular => "singular",
                    PlanError::OffLattice { .. } => "off lattice",
                    PlanError::UnmetWaypoints(_) => "unmet waypoints",
                    PlanError::OutOfOrder { .. } => "waypoints out of order",
                    PlanError::Coarse { .. } => "coarse settings",
                    other => return Err(TestCaseError::fail(format!("refused a well-formed problem: {other}"))),
                };
                *refused.borrow_mut().entry(kind.to_string()).or_default() += 1;
                return Ok(());
            }
        };
        prop_assert_eq!(plan.path.len(), template.len());
        prop_assert_eq!(plan.path[0], start);
        prop_assert!(plan.cost.is_finite() && plan.cost >= 0.0);
        // every waypoint passed, each after the one before it
        let mut from = 0;
        for (j, b) in waypoints.iter().enumerate() {
            let at = (from..plan.path.len()).find(|&i| (plan.path[i] - b).norm() <= r + 1e-9);
            prop_assert!(at.is_some(), "waypoint {} not passed after waypoint {}", j, j.saturating_sub(1));
            from = at.unwrap_or(from) + 1;
        }
        if waypoints.is_empty() {
            let mut all = vec![Control { from: template[0], to: start, label: Label::Start }];
            all.extend(controls.iter().cloned());
            let warp = Warp::fit(&all, lambda).unwrap();
            let bound = r.max(h * 2f64.sqrt() / 2.0) * (1.0 + 1e-9) + 1e-9;
            for (m, q) in template.iter().zip(&plan.path).skip(1) {
                let d = (warp.apply(m) - q).norm();
                prop_assert!(d <= bound, "point {:?} is {} from its warped point (bound {})", m, d, bound);
            }
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    let refused = refused.into_inner();
    let total: u32 = refused.values().sum();
    eprintln!("refused {total} of {CASES}: {refused:?}");
    assert!(total * 4 <= CASES, "{total} of {CASES} random problems refused ({refused:?}): more than a quarter");
}

/// Random problems of either kind, planned with the defaults of their units: pixels
/// in 2-D, metres in 3-D (a reach of 10 to 60 cm). Every planned point stays within
/// the relaxation of its warped point, and no plan collapses onto one point.
fn defaults_keep_the_shape<const D: usize>(units: Units, scale: f64, seed: u64) {
    use proptest::test_runner::{RngAlgorithm, TestRng, TestRunner};
    let params = Params::defaults(units);
    let coord = move || (-1.0..1.0f64).prop_map(move |v| v * scale);
    let pt = move || prop::array::uniform::<_, D>(coord()).prop_map(Point::<D>::from);
    let strategy = (pt(), pt(), prop::collection::vec((pt(), pt()), 0..4), 10..80usize, 0.2..1.0f64);
    let mut seed_bytes = [0u8; 32];
    seed_bytes[..8].copy_from_slice(&seed.to_le_bytes());
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &seed_bytes);
    let mut runner = TestRunner::new_with_rng(ProptestConfig::with_cases(150), rng);
    let refused = std::cell::Cell::new(0u32);
    let kept = std::cell::RefCell::new(Planner::<D>::default());
    let result = runner.run(&strategy, |(from, to, feats, n, size)| {
        // a smooth reach of `size * scale` from `from`
        let dir = (to - from).normalize() * size * scale;
        let template: Vec<Point<D>> = (0..n)
            .map(|i| {
                let t = i as f64 / (n - 1) as f64;
                let mut p = from + dir * t;
                p[1] += 0.2 * size * scale * (std::f64::consts::PI * t).sin();
                p
            })
            .collect();
        let controls: Vec<Control<D>> =
            feats.iter().enumerate().map(|(i, (a, b))| Control { from: *a, to: a + (b - a) * 0.1, label: Label::Feature(format!("f{i}")) }).collect();
        let start = template[0] + (to - from) * 0.05;
        let problem = Problem { template: &template, start, features: &controls, waypoints: &[], params };
        let fresh = plan(&problem);
        prop_assert_eq!(&kept.borrow_mut().plan(&problem), &fresh, "a kept planner's plan differs from a fresh one's");
        let plan = match fresh {
            Ok(plan) => plan,
            Err(PlanError::Coincident { .. }) => {
                refused.set(refused.get() + 1);
                return Ok(());
            }
            Err(e) => return Err(TestCaseError::fail(format!("refused: {e}"))),
        };
        let mut all = vec![Control { from: template[0], to: start, label: Label::Start }];
        all.extend(controls.iter().cloned());
        let warp = Warp::fit(&all, 0.0).unwrap();
        let bound = params.relax_radius.max(params.lattice * (D as f64).sqrt() / 2.0) * (1.0 + 1e-9) + 1e-12;
        for (m, q) in template.iter().zip(&plan.path).skip(1) {
            let d = (warp.apply(m) - q).norm();
            prop_assert!(d <= bound, "{} from its warped point (bound {})", d, bound);
        }
        let spread = mimic::plan::extent(plan.path.iter());
        prop_assert!(spread > 0.05 * mimic::plan::extent(template.iter()), "the plan collapsed: spread {}", spread);
        Ok(())
    });
    if let Err(e) = result {
        panic!("{} defaults: {e}", units.as_str());
    }
    assert!(refused.get() <= 15, "{} of 150 refused", refused.get());
}

#[test]
fn default_settings_fit_pixels_in_2d_and_metres_in_3d() {
    defaults_keep_the_shape::<2>(Units::Px, 300.0, 1);
    defaults_keep_the_shape::<3>(Units::M, 0.6, 2);
    // and the pixel settings on a path in metres are refused, not collapsed
    let template: Vec<Point<3>> = (0..50).map(|i| Point::<3>::new(0.3 + 0.004 * i as f64, 0.1, 0.05)).collect();
    let problem = Problem { template: &template, start: Point::<3>::new(0.31, 0.1, 0.05), features: &[], waypoints: &[], params: Params::defaults(Units::Px) };
    assert!(matches!(plan(&problem), Err(PlanError::Coarse { .. })), "{:?}", plan(&problem).map(|p| p.path[10]));
    let metres = Problem { params: Params::defaults(Units::M), ..problem.clone() };
    let p = plan(&metres).expect("metres plan");
    assert!(p.path.iter().all(|q| q[2] > 0.04), "no point near the origin");
}

#[test]
fn nearly_collinear_or_coincident_controls_fall_back_to_the_similarity_and_say_so() {
    use mimic::plan::{review, Feature, Warning, CONDITION_LIMIT};
    // a demonstration that starts on the line the controls below nearly lie on
    let template: Vec<P2> = (0..60).map(|i| P2::new(50.0 + i as f64 * 2.0, (i as f64 * 0.1).sin() * 20.0)).collect();
    let control = |from: P2, to: P2, name: &str| Control { from, to, label: Label::Feature(name.into()) };
    // well spread: a thin-plate spline, well conditioned
    let good = [
        control(P2::new(0.0, 0.0), P2::new(5.0, 3.0), "a"),
        control(P2::new(200.0, 0.0), P2::new(210.0, 8.0), "b"),
        control(P2::new(100.0, 120.0), P2::new(98.0, 130.0), "c"),
    ];
    let w = Warp::fit(&good, 0.0).expect("warp");
    assert_eq!(w.kind(), WarpKind::Tps);
    assert!(w.condition() < 100.0, "{}", w.condition());
    // three points a hair off one line, the middle one pulled across it: a spline would swing wildly
    let line = [
        control(P2::new(0.0, 0.0), P2::new(0.0, 0.0), "a"),
        control(P2::new(100.0, 0.001), P2::new(100.0, 30.0), "b"),
        control(P2::new(200.0, 0.0), P2::new(200.0, 0.0), "c"),
    ];
    let w = Warp::fit(&line, 0.0).expect("warp");
    assert_eq!(w.kind(), WarpKind::Similarity, "condition {}", w.condition());
    assert!(w.condition() > CONDITION_LIMIT);
    assert!((w.apply(&P2::new(100.0, 50.0)) - P2::new(100.0, 50.0)).norm() < 40.0, "no wild warp off the line");
    // two points a ten-thousandth of the scene apart, sent different ways
    let close = [
        control(P2::new(0.0, 0.0), P2::new(0.0, 0.0), "a"),
        control(P2::new(0.01, 0.0), P2::new(5.0, 5.0), "b"),
        control(P2::new(100.0, 80.0), P2::new(100.0, 80.0), "c"),
    ];
    assert_eq!(Warp::fit(&close, 0.0).expect("warp").kind(), WarpKind::Similarity);
    // exactly on a line: no spline at all, and the similarity misses the middle one
    let on_line = [
        control(P2::new(0.0, 0.0), P2::new(0.0, 0.0), "a"),
        control(P2::new(100.0, 0.0), P2::new(100.0, 30.0), "b"),
        control(P2::new(200.0, 0.0), P2::new(200.0, 0.0), "c"),
    ];
    let w = Warp::fit(&on_line, 0.0).expect("warp");
    assert!(w.kind() != WarpKind::Tps && w.condition() == f64::INFINITY, "{:?} {}", w.kind(), w.condition());
    // on a line in both scenes, the second twice the first: the similarity is exact, the condition 1
    let copy: Vec<Control<2>> = on_line.iter().map(|c| Control { to: c.from * 2.0, ..c.clone() }).collect();
    let w = Warp::fit(&copy, 0.0).expect("warp");
    assert_eq!(w.condition(), 1.0);
    assert!((w.apply(&P2::new(100.0, 0.0)) - P2::new(200.0, 0.0)).norm() < 1e-9);
    // in 3-D three points always lie in a plane: condition 1 only when the similarity meets them
    let c3 = |from: [f64; 3], to: [f64; 3], name: &str| Control { from: Point::<3>::from(from), to: Point::<3>::from(to), label: Label::Feature(name.into()) };
    let bent = [c3([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], "a"), c3([1.0, 0.0, 0.0], [1.0, 0.0, 0.0], "b"), c3([0.0, 1.0, 0.0], [0.0, 1.0, 0.5], "c")];
    assert_eq!(Warp::fit(&bent, 0.0).expect("warp").condition(), f64::INFINITY);
    let moved: Vec<Control<3>> = bent.iter().map(|c| Control { to: c.from + Point::<3>::new(0.1, 0.2, 0.3), ..c.clone() }).collect();
    assert_eq!(Warp::fit(&moved, 0.0).expect("warp").condition(), 1.0);
    // the planner says so in the plan
    let features: Vec<Feature<2>> = line.iter().map(|c| Feature { name: c.label.to_string(), pos: c.from }).collect();
    let task: Vec<Feature<2>> = line.iter().map(|c| Feature { name: c.label.to_string(), pos: c.to }).collect();
    let problem = Problem { template: &template, start: template[0], features: &line, waypoints: &[], params: Params::default() };
    let p = plan(&problem).expect("a plan");
    assert_eq!(p.warp.kind, WarpKind::Similarity);
    let warnings = review(&template, &features, &task, &template[0], &[], &p);
    assert!(warnings.iter().any(|w| matches!(w, Warning::IllConditioned { .. })), "{warnings:?}");
    assert!(warnings.iter().any(|w| w.to_string().contains("does not pass through")), "{warnings:?}");
}

#[test]
fn obstacles_are_kept_clear_by_their_margin_and_the_shape_away_from_them_is_kept() {
    use mimic::plan::Obstacle;
    let template: Vec<P2> = (0..100).map(|i| P2::new(i as f64 * 2.0, (i as f64 * 0.06).sin() * 8.0)).collect();
    // a scene that stays where it was: four features around the path
    let corners: Vec<Control<2>> = [(-10.0, -40.0), (210.0, -40.0), (210.0, 40.0), (-10.0, 40.0)]
        .iter()
        .enumerate()
        .map(|(i, &(x, y))| Control { from: P2::new(x, y), to: P2::new(x, y), label: Label::Feature(format!("c{i}")) })
        .collect();
    let problem = Problem { template: &template, start: template[0], features: &corners, waypoints: &[], params: Params::default() };
    let free = plan(&problem).expect("a plan without obstacles");
    let disc = |x: f64, y: f64| Obstacle::ball(P2::new(x, y), 12.0, 4.0);
    for obstacles in [vec![disc(100.0, 0.0)], vec![disc(60.0, 2.0), disc(140.0, -2.0)]] {
        let avoided = Planner::default().plan_avoiding(&problem, &[], &obstacles).expect("a plan around the obstacles");
        for (k, o) in obstacles.iter().enumerate() {
            let closest = avoided.path.iter().map(|p| (p - o.centre).norm()).fold(f64::INFINITY, f64::min);
            assert!(closest >= 12.0 + o.margin - 1e-9, "obstacle {k}: the path comes within {closest:.2} of its centre");
        }
        assert!(avoided.adjustments > 0);
        // away from the obstacles (two radii and more), the path keeps its shape
        let far = |p: &P2| obstacles.iter().all(|o| (p - o.centre).norm() > 2.0 * 12.0 + 10.0);
        let (a, b): (Vec<P2>, Vec<P2>) = free.path.iter().zip(&avoided.path).filter(|(p, _)| far(p)).map(|(p, q)| (*p, *q)).unzip();
        assert!(a.len() > 15, "{} points away from the obstacles", a.len());
        let r = score(&a, &b).expect("score").r.expect("r");
        assert!(r >= 0.99, "R {r:.4} on the untouched part");
    }
    // in 3-D, a sphere across a straight reach
    let line: Vec<Point<3>> = (0..60).map(|i| Point::<3>::new(i as f64 * 0.005, 0.0, 0.1)).collect();
    let sphere = Obstacle::ball(Point::<3>::new(0.15, 0.0, 0.1), 0.03, 0.01);
    let p3 = Problem { template: &line, start: line[0], features: &[], waypoints: &[], params: Params::defaults(Units::M) };
    let around = Planner::default().plan_avoiding(&p3, &[], &[sphere]).expect("around the sphere");
    assert!(around.path.iter().all(|p| (p - sphere.centre).norm() >= 0.04 - 1e-9));
    // a forced waypoint inside an obstacle, a start inside one: errors that name them
    let on_waypoint = Problem { waypoints: &[P2::new(100.0, 5.0)], ..problem.clone() };
    assert!(matches!(
        Planner::default().plan_avoiding(&on_waypoint, &[], &[disc(100.0, 0.0)]),
        Err(PlanError::WaypointInObstacle { waypoint: 0, obstacle: 0 })
    ));
    let err = Planner::default().plan_avoiding(&problem, &[], &[disc(0.0, 0.0)]).expect_err("the start is inside");
    assert!(matches!(err, PlanError::StartInObstacle { obstacle: 0 }), "{err}");
    // boxes in 3-D, square to the axes and turned 30 degrees about z, across the reach
    let turned = *nalgebra::Rotation3::from_euler_angles(0.0, 0.0, 30f64.to_radians()).matrix();
    for rotation in [nalgebra::Matrix3::identity(), turned] {
        let cuboid = Obstacle::cuboid(Point::<3>::new(0.15, 0.005, 0.1), Point::<3>::new(0.02, 0.03, 0.015), rotation, 0.01);
        let around = Planner::default().plan_avoiding(&p3, &[], &[cuboid]).expect("around the box");
        let closest = around.path.iter().map(|p| cuboid.distance(p)).fold(f64::INFINITY, f64::min);
        assert!(closest >= 0.01 - 1e-9, "the path comes {closest:.4} m from the box's surface");
        assert!(cuboid.distance(&Point::<3>::new(0.15, 0.0, 0.1)) < 0.0, "the straight reach went through it");
    }
}

#[test]
fn a_box_measures_its_distance_and_pushes_points_out_through_the_nearest_face_square_to_the_step() {
    use mimic::plan::Obstacle;
    let square = Obstacle::cuboid(P2::new(0.0, 0.0), P2::new(1.0, 2.0), nalgebra::Matrix2::identity(), 0.5);
    for (p, want) in [((3.0, 0.0), 2.0), ((2.0, 3.0), 2f64.sqrt()), ((0.0, 0.0), -1.0), ((0.5, 1.5), -0.5), ((0.0, -2.5), 0.5)] {
        let d = square.distance(&P2::new(p.0, p.1));
        assert!((d - want).abs() < 1e-12, "{p:?}: {d} not {want}");
    }
    // inside, out through the nearest face; within the margin, straight away from the box
    assert_eq!(square.push_out(&P2::new(0.5, 1.8), 0.1, &P2::new(1.0, 0.0)), P2::new(0.5, 2.6));
    assert_eq!(square.push_out(&P2::new(-0.9, 0.0), 0.1, &P2::new(0.0, 1.0)), P2::new(-1.6, 0.0));
    // but not through the face a step runs into: a path cannot go round that way
    assert_eq!(square.push_out(&P2::new(-0.9, 0.0), 0.1, &P2::new(1.0, 0.1)), P2::new(-0.9, 2.6));
    let out = square.push_out(&P2::new(1.2, 2.2), 0.1, &P2::new(1.0, 0.0));
    assert!((square.distance(&out) - 0.6).abs() < 1e-12, "{out:?}");
    // turned a quarter: its long side lies along x
    let turned = Obstacle::cuboid(P2::new(0.0, 0.0), P2::new(1.0, 2.0), *nalgebra::Rotation2::new(std::f64::consts::FRAC_PI_2).matrix(), 0.0);
    assert!((turned.distance(&P2::new(2.5, 0.0)) - 0.5).abs() < 1e-12);
    assert!((turned.distance(&P2::new(0.0, 1.5)) - 0.5).abs() < 1e-12);
}

/// How far the step from `a` to `b` comes to `c`.
fn step_distance(a: &P2, b: &P2, c: &P2) -> f64 {
    let ab = b - a;
    let t = if ab.norm_squared() > 0.0 { ((c - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
    (a + ab * t - c).norm()
}

#[test]
fn no_step_of_a_plan_crosses_an_obstacle_and_a_wall_across_the_scene_is_an_error() {
    use mimic::plan::Obstacle;
    // a straight reach in 2 px steps and a disc dead on it: points either side of
    // the disc, a step through it, are not a way round
    let template: Vec<P2> = (0..101).map(|i| P2::new(2.0 * i as f64, 100.0)).collect();
    let problem = Problem { template: &template, start: template[0], features: &[], waypoints: &[], params: Params::default() };
    for centre in [P2::new(100.0, 100.0), P2::new(101.0, 100.0), P2::new(100.0, 101.0)] {
        let disc = Obstacle::ball(centre, 5.0, 1.0);
        let around = Planner::default().plan_avoiding(&problem, &[], &[disc]).expect("a way round");
        for (i, s) in around.path.windows(2).enumerate() {
            let d = step_distance(&s[0], &s[1], &centre);
            assert!(d >= 6.0 - 1e-9, "disc at {centre:?}: the step from point {i} ({:?} to {:?}) comes within {d:.3} of its centre", s[0], s[1]);
        }
    }
    // a small disc between two points of a reach in 10 px steps: both points are
    // clear of it, the step between them is not
    let sparse: Vec<P2> = (0..21).map(|i| P2::new(10.0 * i as f64, 100.0)).collect();
    let between = Obstacle::ball(P2::new(105.0, 100.0), 2.0, 0.5);
    let problem_sparse = Problem { template: &sparse, ..problem.clone() };
    let around = Planner::default().plan_avoiding(&problem_sparse, &[], &[between]).expect("a way round");
    assert!(around.adjustments > 0, "the step through the disc was not seen");
    for (i, s) in around.path.windows(2).enumerate() {
        let d = step_distance(&s[0], &s[1], &between.centre);
        assert!(d >= 2.5 - 1e-9, "the step from point {i} ({:?} to {:?}) comes within {d:.3} of the small disc's centre", s[0], s[1]);
    }
    // thin walls across the reach, short and far longer than the scene: the plan
    // goes round their ends, and no step of it passes through
    for half_length in [8.0, 1000.0] {
        let wall = Obstacle::cuboid(P2::new(100.0, 100.0), P2::new(0.5, half_length), nalgebra::Matrix2::identity(), 1.0);
        let around = Planner::default().plan_avoiding(&problem, &[], &[wall]).expect("round the wall");
        for (i, s) in around.path.windows(2).enumerate() {
            let (_, depth) = wall.deepest_on(&s[0], &s[1]);
            assert!(depth <= 0.0, "wall {half_length}: the step from point {i} ({:?} to {:?}) is {depth:.3} inside it", s[0], s[1]);
        }
    }
    // a room round the start and a waypoint outside it: no way out, and said so
    let side = |x: f64, y: f64, hx: f64, hy: f64| Obstacle::cuboid(P2::new(x, y), P2::new(hx, hy), nalgebra::Matrix2::identity(), 0.5);
    let room = [side(0.0, 130.0, 30.0, 1.0), side(0.0, 70.0, 30.0, 1.0), side(-30.0, 100.0, 1.0, 30.0), side(30.0, 100.0, 1.0, 30.0)];
    let outside = Problem { waypoints: &[P2::new(150.0, 100.0)], ..problem.clone() };
    let err = Planner::default().plan_avoiding(&outside, &[], &room).expect_err("shut in");
    assert!(matches!(err, PlanError::Blocked { tries: 16, .. }), "{err}");
    let short = Obstacle::cuboid(P2::new(100.0, 100.0), P2::new(0.5, 8.0), nalgebra::Matrix2::identity(), 1.0);
    // the deepest point of a step is where it comes nearest (a disc), or deepest (a box)
    let disc = Obstacle::ball(P2::new(0.0, 0.0), 1.0, 0.0);
    let (q, d) = disc.deepest_on(&P2::new(-3.0, 0.5), &P2::new(3.0, 0.5));
    assert!((q - P2::new(0.0, 0.5)).norm() < 1e-12 && (d - 0.5).abs() < 1e-12, "{q:?} {d}");
    let (q, d) = short.deepest_on(&P2::new(90.0, 100.0), &P2::new(110.0, 100.0));
    assert!((q.x - 100.0).abs() < 0.5 && (d - 1.5).abs() < 1e-6, "{q:?} {d}");
}

#[test]
fn a_warp_too_large_to_hold_is_refused_before_it_is_fitted() {
    // 400 features over 100,000 template points: 40 M kernel values, 320 MB
    let template: Vec<P2> = (0..100_000).map(|i| P2::new(i as f64 * 0.01, 0.0)).collect();
    let features: Vec<Control<2>> =
        (0..400).map(|i| Control { from: P2::new(i as f64 * 2.5, 5.0), to: P2::new(i as f64 * 2.5, 6.0), label: Label::Feature(format!("f{i}")) }).collect();
    let problem = Problem { template: &template, start: template[0], features: &features, waypoints: &[], params: Params::default() };
    let err = plan(&problem).expect_err("too large");
    assert!(matches!(err, PlanError::TooManyControls { controls: 401, points: 100_000 }), "{err}");
    assert!(err.to_string().contains("fewer"), "{err}");
    // and more control points than a fit should take, on a short path
    let short = &template[..100];
    let crowd: Vec<Control<2>> = (0..1100)
        .map(|i| Control { from: P2::new(i as f64, (i % 7) as f64), to: P2::new(i as f64, (i % 7) as f64), label: Label::Feature(format!("f{i}")) })
        .collect();
    let problem = Problem { template: short, start: short[0], features: &crowd, waypoints: &[], params: Params::default() };
    assert!(matches!(plan(&problem), Err(PlanError::TooManyControls { controls: 1101, .. })));
}
