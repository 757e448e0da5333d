//! The pipeline against the simulator's ground truth.

mod common;

use common::{
    SCENARIOS, SimFrame, camera_looking_down, edge_angle_error, fully_in_view, wrap, yaw_of,
};
use nalgebra::{Point3, Vector3};
use orl_perception::{
    DepthView, ObjectTracker, Perception, PerceptionConfig, PerceptionError, SceneEstimate,
    ShapeClass, render_debug_image,
};
use orl_scenario::Shape;

fn perceive(frame: &SimFrame) -> SceneEstimate {
    let mut p = Perception::new(PerceptionConfig::default()).unwrap();
    p.process(&frame.view(10, 1), 10)
        .expect("a table is in view")
}

/// Every fully visible object found with its centre within `pos_tol` and every full extent
/// within `size_tol`, and of the right class; returns how many were checked.
fn check_objects(frame: &SimFrame, est: &SceneEstimate, pos_tol: f64, size_tol: f64) -> usize {
    let mut checked = 0;
    for o in frame
        .scene
        .objects
        .iter()
        .filter(|o| fully_in_view(frame, o, 3.0))
    {
        let gt = o.pose.translation.vector;
        let d = est
            .objects
            .iter()
            .min_by(|a, b| {
                let da = (a.pose.translation.vector - gt).norm();
                let db = (b.pose.translation.vector - gt).norm();
                da.total_cmp(&db)
            })
            .unwrap_or_else(|| panic!("{}: no object found", o.name));
        let err = (d.pose.translation.vector - gt).norm();
        assert!(err < pos_tol, "{}: centre off by {err} m", o.name);
        let (class, dims) = match o.shape {
            Shape::Cuboid { half_extents: h } => (
                ShapeClass::Box,
                [2.0 * h.x.max(h.y), 2.0 * h.x.min(h.y), 2.0 * h.z],
            ),
            Shape::Cylinder {
                radius,
                half_height,
            } => (
                ShapeClass::Cylinder,
                [2.0 * radius, 2.0 * radius, 2.0 * half_height],
            ),
        };
        assert_eq!(d.class, class, "{}: class", o.name);
        let he = d.half_extents;
        let est_dims = [2.0 * he.x.max(he.y), 2.0 * he.x.min(he.y), 2.0 * he.z];
        for k in 0..3 {
            let e = (est_dims[k] - dims[k]).abs();
            assert!(
                e < size_tol,
                "{}: extent {k} is {} m, truth {} m",
                o.name,
                est_dims[k],
                dims[k]
            );
        }
        if let Shape::Cuboid { half_extents: h } = o.shape {
            let long = if h.x >= h.y {
                yaw_of(&o.pose)
            } else {
                yaw_of(&o.pose) + std::f64::consts::FRAC_PI_2
            };
            let period = if (h.x - h.y).abs() < 0.005 {
                std::f64::consts::FRAC_PI_2
            } else {
                std::f64::consts::PI
            };
            let yaw_err = wrap(yaw_of(&d.pose) - long, period).abs();
            assert!(
                yaw_err < 2f64.to_radians(),
                "{}: yaw off by {yaw_err} rad",
                o.name
            );
        }
        assert!(d.hull_vertices.len() <= 64 && d.hull_vertices.len() >= 4);
        assert!(d.footprint.len() >= 3 && d.footprint.len() <= 64);
        assert!(
            d.confidence > 0.5,
            "{}: confidence {}",
            o.name,
            d.confidence
        );
        checked += 1;
    }
    checked
}

#[test]
fn table_plane_within_2_mm_and_half_a_degree() {
    let world = common::world("pick-place", 3);
    for (k, pose) in [
        camera_looking_down(Point3::new(0.6, 0.0, 0.15), 0.45, 0.3, 0.05, 1.0),
        camera_looking_down(Point3::new(0.8, 0.1, 0.15), 0.6, 2.0, 0.08, 4.0),
    ]
    .iter()
    .enumerate()
    {
        let frame = common::render(&world, pose, 11 + k as u64, false, None);
        let est = perceive(&frame);
        let top = frame.low_table().top_z();
        let n = est.plane.normal;
        let tilt = n.angle(&Vector3::z());
        let height = est.plane.offset / n.z;
        assert!(tilt < 0.5f64.to_radians(), "tilt {tilt} rad");
        assert!((height - top).abs() < 0.002, "height {height}, truth {top}");
    }
}

#[test]
fn edges_of_a_rotated_table_within_half_a_degree() {
    let mut seen = 0;
    for seed in [1u64, 2, 3] {
        let world = common::world("edge-push", seed);
        let table = world.scene().table("low_table").unwrap().clone();
        assert!(
            yaw_of(&table.pose).abs() > 1e-4,
            "edge-push randomises the table's yaw"
        );
        // Over the table's front-left corner, so two edges are in view.
        let corner = table.pose
            * Point3::new(
                -table.half_extents.x + 0.1,
                table.half_extents.y - 0.1,
                table.half_extents.z,
            );
        let pose = camera_looking_down(corner, 0.45, 0.4 * seed as f64, 0.04, seed as f64);
        let frame = common::render(&world, &pose, seed, false, None);
        let est = perceive(&frame);
        assert!(
            est.edges.len() >= 2,
            "seed {seed}: {} edges",
            est.edges.len()
        );
        for e in &est.edges {
            let err = edge_angle_error(&table, &e.direction()).to_degrees();
            assert!(err < 0.5, "seed {seed}: edge off by {err} deg");
            let mid = nalgebra::center(&e.start, &e.end);
            assert!(
                common::distance_to_table_side(&table, &mid) < 0.01,
                "edge lies on a table side"
            );
            seen += 1;
        }
    }
    assert!(seen >= 6);
}

#[test]
fn objects_of_every_scenario_found_within_tolerance() {
    for (si, name) in SCENARIOS.iter().enumerate() {
        let mut checked = 0;
        for seed in [7u64, 8] {
            let world = common::world(name, seed);
            let mut rng = common::seeded(seed * 10 + si as u64);
            let pose = common::random_pose_over_objects(world.scene(), &mut rng);
            let frame = common::render(&world, &pose, seed, false, None);
            checked += check_objects(&frame, &perceive(&frame), 0.005, 0.006);
        }
        assert!(checked >= 1, "{name}: no object fully in view");
    }
}

#[test]
fn five_percent_dropout_still_works() {
    for (name, seed) in [("serving", 4u64), ("edge-push", 9)] {
        let world = common::world(name, seed);
        let mut rng = common::seeded(seed);
        let pose = common::random_pose_over_objects(world.scene(), &mut rng);
        let frame = common::render(&world, &pose, seed, false, Some(0.05));
        let dropped = frame.image.data.iter().filter(|&&d| d == 0).count() as f64
            / frame.image.data.len() as f64;
        assert!(dropped > 0.04, "dropout applied: {dropped}");
        let est = perceive(&frame);
        assert!(check_objects(&frame, &est, 0.005, 0.006) >= 1, "{name}");
        assert!((est.plane.offset / est.plane.normal.z - frame.low_table().top_z()).abs() < 0.002);
    }
}

#[test]
fn no_phantom_objects_on_an_empty_table() {
    for (name, seed) in [("pick-place", 2u64), ("retrieve", 3), ("edge-push", 4)] {
        let world = common::world(name, seed);
        let object_names: Vec<String> = world
            .scene()
            .objects
            .iter()
            .map(|o| o.name.clone())
            .collect();
        let mut rng = common::seeded(seed);
        for _ in 0..2 {
            let pose = common::random_pose_over_objects(world.scene(), &mut rng);
            let shapes: Vec<_> = world
                .render_shapes()
                .into_iter()
                .filter(|s| {
                    let n = world.label_name(s.label).unwrap_or("");
                    !n.starts_with("panda_") && !object_names.iter().any(|o| o == n)
                })
                .collect();
            let image = world.depth_camera().render(&shapes, &pose, seed);
            let frame = SimFrame {
                scene: world.scene().clone(),
                image,
                intrinsics: common::render(&world, &pose, 0, false, None).intrinsics,
                camera_pose: pose,
            };
            let est = perceive(&frame);
            assert!(
                est.objects.is_empty(),
                "{name}: phantom objects {:?}",
                est.objects
                    .iter()
                    .map(|o| o.pose.translation.vector)
                    .collect::<Vec<_>>()
            );
        }
    }
}

#[test]
fn stale_and_future_frames_are_refused() {
    let world = common::world("pick-place", 1);
    let mut rng = common::seeded(1);
    let pose = common::random_pose_over_objects(world.scene(), &mut rng);
    let frame = common::render(&world, &pose, 1, false, None);
    let config = PerceptionConfig::default();
    let max_age = config.max_frame_age_ns;
    let mut p = Perception::new(config).unwrap();
    let view = frame.view(1_000_000_000, 42);
    let now = 1_000_000_000 + max_age + 1;
    match p.process(&view, now) {
        Err(PerceptionError::StaleFrame {
            sequence,
            age_ns,
            max_age_ns,
            ..
        }) => {
            assert_eq!(sequence, 42);
            assert_eq!(age_ns, max_age + 1);
            assert_eq!(max_age_ns, max_age);
        }
        other => panic!("stale frame accepted: {other:?}"),
    }
    let err = p.process(&view, now).unwrap_err().to_string();
    assert!(err.contains("stale depth frame 42"), "{err}");
    assert!(matches!(
        p.process(&view, 1_000_000_000 - 50_000_000),
        Err(PerceptionError::FrameFromFuture { .. })
    ));
    assert!(p.process(&view, 1_000_000_000 + max_age).is_ok());
}

#[test]
fn tracker_keeps_ids_across_two_nearby_views() {
    let world = common::world("serving", 5);
    let scene = world.scene();
    let target = Point3::new(0.65, 0.02, scene.table("low_table").unwrap().top_z());
    let a = camera_looking_down(target, 0.55, 0.5, 0.03, 0.0);
    let b = camera_looking_down(
        target + Vector3::new(0.015, -0.01, 0.0),
        0.53,
        0.53,
        0.05,
        1.0,
    );
    let mut p = Perception::new(PerceptionConfig::default()).unwrap();
    let mut tracker = ObjectTracker::default();
    let fa = common::render(&world, &a, 1, false, None);
    let mut ea = p.process(&fa.view(0, 1), 0).unwrap();
    tracker.update(&mut ea);
    let fb = common::render(&world, &b, 2, false, None);
    let mut eb = p.process(&fb.view(33_000_000, 2), 33_000_000).unwrap();
    tracker.update(&mut eb);
    assert!(ea.objects.len() >= 2, "{} objects", ea.objects.len());
    let mut matched = 0;
    for o in &scene.objects {
        let near = |e: &SceneEstimate| {
            e.objects
                .iter()
                .find(|d| {
                    (d.pose.translation.vector.xy() - o.pose.translation.vector.xy()).norm() < 0.03
                })
                .map(|d| d.id)
        };
        if let (Some(ia), Some(ib)) = (near(&ea), near(&eb)) {
            assert_ne!(ia, 0);
            assert_eq!(ia, ib, "{} changed id", o.name);
            matched += 1;
        }
    }
    assert!(matched >= 2);
    let mut ids: Vec<u32> = eb.objects.iter().map(|o| o.id).collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), eb.objects.len(), "ids are unique");
}

#[test]
fn robot_in_view_does_not_break_plane_or_objects() {
    let world = common::world("pick-place", 6);
    // The in-hand camera itself, on the arm at home, with the arm's own links rendered.
    let pose = world.camera_pose();
    let with = common::render(&world, &pose, 3, true, None);
    let without = common::render(&world, &pose, 3, false, None);
    let robot_pixels = with
        .image
        .labels
        .iter()
        .filter(|&&l| world.label_name(l).is_some_and(|n| n.starts_with("panda_")))
        .count();
    assert!(
        robot_pixels > 100,
        "the hand is in view ({robot_pixels} pixels)"
    );
    assert_ne!(with.image.data, without.image.data);
    let est = perceive(&with);
    let clean = perceive(&without);
    assert!((est.plane.offset / est.plane.normal.z - 0.15).abs() < 0.002);
    assert!(check_objects(&with, &est, 0.005, 0.006) >= 1);
    assert_eq!(
        est.objects.len(),
        clean.objects.len(),
        "no object made of the arm"
    );
}

#[test]
fn scene_estimate_fills_the_message_and_frames_convert() {
    let world = common::world("serving", 2);
    let mut rng = common::seeded(2);
    let pose = common::random_pose_over_objects(world.scene(), &mut rng);
    let frame = common::render(&world, &pose, 2, false, None);
    let est = perceive(&frame);
    let mut msg = orl_messages::boxed_default::<orl_messages::SceneEstimate>();
    let overflow = est.write_message(&mut msg);
    assert_eq!(overflow.objects_dropped, 0);
    assert_eq!(msg.objects().len(), est.objects.len());
    assert_eq!(msg.edges().len(), est.edges.len().min(8));
    assert_eq!(msg.table.normal, <[f64; 3]>::from(est.plane.normal));
    for m in msg.objects() {
        assert!(m.hull().len() >= 3);
        assert!(m.pose.is_valid(1e-9));
        assert!(
            est.objects
                .iter()
                .any(
                    |o| (o.pose.translation.vector - Vector3::from(m.pose.position)).norm() < 1e-12
                )
        );
    }

    // The same pixels through a orl_messages::DepthFrame give the same estimate.
    let mut df = orl_messages::boxed_default::<orl_messages::DepthFrame>();
    df.set_size(frame.image.width, frame.image.height).unwrap();
    df.pixels_mut().copy_from_slice(&frame.image.data);
    df.intrinsics = frame.intrinsics;
    df.depth_unit_m = frame.image.depth_unit;
    df.camera_pose = orl_perception::pose_from_isometry(&frame.camera_pose);
    df.time_ns = 10;
    df.sequence = 1;
    let view = DepthView::from_frame(&df).unwrap();
    let mut p = Perception::new(PerceptionConfig::default()).unwrap();
    let again = p.process(&view, 10).unwrap();
    assert_eq!(again.objects.len(), est.objects.len());
    for (a, b) in again.objects.iter().zip(&est.objects) {
        assert!((a.pose.translation.vector - b.pose.translation.vector).norm() < 1e-9);
    }

    let bad = DepthView::new(
        10,
        10,
        &frame.image.data[..50],
        0.001,
        frame.intrinsics,
        pose,
        0,
        0,
    );
    assert!(matches!(
        bad,
        Err(PerceptionError::InvalidView {
            field: "data.len()",
            ..
        })
    ));
}

#[test]
fn debug_image_shows_table_edges_and_objects() {
    let world = common::world("serving", 1);
    let mut rng = common::seeded(1);
    let pose = common::random_pose_over_objects(world.scene(), &mut rng);
    let frame = common::render(&world, &pose, 1, false, None);
    let view = frame.view(10, 1);
    let config = PerceptionConfig::default();
    let est = Perception::new(config.clone())
        .unwrap()
        .process(&view, 10)
        .unwrap();
    let img = render_debug_image(&view, &est, &config);
    let count = |c: [u8; 3]| img.rgb.chunks_exact(3).filter(|p| *p == c).count();
    assert!(count(orl_perception::COLOR_TABLE) > 10_000);
    assert!(count(orl_perception::OBJECT_COLORS[0]) > 500);
    assert!(count(orl_perception::COLOR_HULL) > 50);
    let path = std::env::temp_dir().join("perception_debug_test.png");
    img.write_png(&path).unwrap();
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
    let reader = decoder.read_info().unwrap();
    assert_eq!(reader.info().width, 848);
    assert_eq!(reader.info().height, 480);
}

/// Frame `f` of `scenario` in `cargo run --example evaluate` (its default seed 1): the same
/// scene and the same camera pose, redrawn without building the earlier worlds.
fn evaluation_frame(name: &str, f: u64) -> SimFrame {
    let si = SCENARIOS.iter().position(|s| *s == name).unwrap() as u64;
    let scenario = orl_scenario::Scenario::load(common::scenario_path(name)).unwrap();
    let mut rng = common::seeded(1000 + si);
    let mut pose = None;
    for k in 0..=f {
        let scene = scenario.instantiate(100_000 + k).unwrap();
        pose = Some(common::random_pose_over_objects(&scene, &mut rng));
    }
    let world = common::world(name, 100_000 + f);
    common::render(&world, &pose.unwrap(), 100_000 + f, false, None)
}

/// Detections with no real object under them.
fn phantoms(frame: &SimFrame, est: &SceneEstimate) -> usize {
    est.objects
        .iter()
        .filter(|d| {
            !frame.scene.objects.iter().any(|o| {
                let gap = (d.pose.translation.vector.xy() - o.pose.translation.vector.xy()).norm();
                gap < o.shape.footprint_radius() + 0.02
            })
        })
        .count()
}

#[test]
fn walls_of_the_neighbouring_table_are_no_objects() {
    // Serving frames whose view cuts the high table's wall and corner, standing on the low
    // table's edge, below the height limit: once taken for boxes.
    for f in [91, 152] {
        let frame = evaluation_frame("serving", f);
        let est = perceive(&frame);
        assert_eq!(phantoms(&frame, &est), 0, "frame {f}");
        check_objects(&frame, &est, 0.005, 0.006);
        let no_top_check = PerceptionConfig {
            object_min_top_coverage: 0.0,
            ..Default::default()
        };
        let est = Perception::new(no_top_check)
            .unwrap()
            .process(&frame.view(10, 1), 10)
            .unwrap();
        assert_eq!(phantoms(&frame, &est), 1, "frame {f} shows the wall");
    }
}

#[test]
fn touching_cups_are_told_apart() {
    // Multi-retrieve frames whose two cups are closer than a clustering cell.
    for f in [15, 19, 167] {
        let frame = evaluation_frame("multi-retrieve", f);
        let est = perceive(&frame);
        let cups: Vec<_> = frame
            .scene
            .objects
            .iter()
            .filter(|o| o.name.starts_with("cup"))
            .collect();
        assert!(
            cups.iter().all(|c| fully_in_view(&frame, c, 3.0)),
            "frame {f}"
        );
        assert!(check_objects(&frame, &est, 0.005, 0.006) >= 2, "frame {f}");
        let near_cups = |est: &SceneEstimate| {
            est.objects
                .iter()
                .filter(|d| {
                    cups.iter().any(|c| {
                        (d.pose.translation.vector.xy() - c.pose.translation.vector.xy()).norm()
                            < 0.05
                    })
                })
                .count()
        };
        assert_eq!(near_cups(&est), 2, "frame {f}");
        let no_split = PerceptionConfig {
            split_min_residual: 1.0,
            ..Default::default()
        };
        let merged = Perception::new(no_split)
            .unwrap()
            .process(&frame.view(10, 1), 10)
            .unwrap();
        assert_eq!(
            near_cups(&merged),
            1,
            "frame {f}: one cluster without the split"
        );
    }
}

#[test]
fn short_table_edges_within_half_a_degree() {
    // The frames whose 5 to 7 cm edges were 1.9 to 2.3 degrees off when fitted on the outline
    // grid alone.
    for (name, f) in [("edge-push", 130), ("retrieve", 160), ("pick-place", 105)] {
        let frame = evaluation_frame(name, f);
        let est = perceive(&frame);
        assert!(!est.edges.is_empty(), "{name} frame {f}");
        for e in &est.edges {
            let err = edge_angle_error(frame.low_table(), &e.direction()).to_degrees();
            assert!(err < 0.5, "{name} frame {f}: edge off by {err} deg");
        }
    }
}

/// The goal check of retrieve: the cup on the back table, a 0.2 x 0.4 m table standing alone,
/// seen from 0.45 m above with the floor all around it. The floor has more points, and is
/// not the table: the cell's table heights (orl-perception --scenario: its tops 5 cm either
/// way) say so, and the back table, no larger than a plate's top, has no table under it.
#[test]
fn a_small_table_seen_with_the_floor_around_it_is_the_table() {
    let mut world = common::world("retrieve", 0);
    let back = world.scene().table("back_table").unwrap().clone();
    let top = back.top_z();
    let cup = nalgebra::Isometry3::new(
        Vector3::new(-0.4215, -0.0264, top + 0.03),
        Vector3::z() * -0.5,
    );
    world.set_body_pose("cup", &cup).unwrap();
    for roll in [0.0, 1.0, 2.0] {
        let pose = camera_looking_down(Point3::new(-0.4, 0.0095, top + 0.03), 0.45, roll, 0.0, 0.0);
        let frame = common::render(&world, &pose, 3, false, None);
        let [lo, hi] = world.scene().table_tops_above_base().unwrap();
        let config = PerceptionConfig {
            table_height_range: Some([lo - 0.05, hi + 0.05]),
            ..PerceptionConfig::default()
        };
        let mut p = Perception::new(config).unwrap();
        let est = p
            .process(&frame.view(10, 1), 10)
            .expect("a table is in view");
        let z = est.plane.offset / est.plane.normal.z;
        assert!(
            (z - top).abs() < 0.005,
            "roll {roll}: the table found at z = {z}, the back table's top is {top}"
        );
        let found = est.objects.iter().any(|o| {
            (o.pose.translation.vector - cup.translation.vector)
                .xy()
                .norm()
                < 0.02
        });
        assert!(
            found,
            "roll {roll}: the cup is not among {:?}",
            est.objects
                .iter()
                .map(|o| o.pose.translation.vector)
                .collect::<Vec<_>>()
        );
    }
}

#[test]
fn a_plate_set_down_on_the_high_table_is_found_there() {
    // Serving seed 5 through the stack: the plate carried to the high table, every survey
    // view of that table then reported no object on it.
    let mut world = common::world("serving", 5);
    let high = world.scene().table("high_table").unwrap().clone();
    let top = high.top_z();
    let plate = nalgebra::Isometry3::new(
        Vector3::new(0.5166, -0.4922, top + 0.015),
        Vector3::z() * 0.25,
    );
    world.set_body_pose("plate", &plate).unwrap();
    let [lo, hi] = world.scene().table_tops_above_base().unwrap();
    let config = PerceptionConfig {
        table_height_range: Some([lo - 0.05, hi + 0.05]),
        ..PerceptionConfig::default()
    };
    let mut failures = Vec::new();
    for (dx, dy) in [(0.0, 0.0), (-0.1, 0.05), (0.1, -0.1), (-0.15, -0.1)] {
        for height in [0.35, 0.45] {
            let target = Point3::new(0.5166 + dx, -0.4922 + dy, top + 0.03);
            let pose = camera_looking_down(target, height, 0.5, 0.0, 0.0);
            let frame = common::render(&world, &pose, 3, false, None);
            let mut p = Perception::new(config.clone()).unwrap();
            let est = match p.process(&frame.view(10, 1), 10) {
                Ok(e) => e,
                Err(e) => {
                    failures.push(format!("({dx}, {dy}) at {height}: {e}"));
                    continue;
                }
            };
            let z = est.plane.offset / est.plane.normal.z;
            let found = est.objects.iter().find(|o| {
                (o.pose.translation.vector - plate.translation.vector)
                    .xy()
                    .norm()
                    < 0.02
            });
            if found.is_none() {
                failures.push(format!(
                    "({dx}, {dy}) at {height}: plane z {z:.3}, objects {:?}",
                    est.objects
                        .iter()
                        .map(|o| (o.pose.translation.vector, o.class, o.half_extents))
                        .collect::<Vec<_>>()
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Serving seeds 1, 2 (two runs) and 9 through the stack: a sweep left the bar against the cup it
/// pulled (the simulator's poses at the end of those runs). Both are 4 cm wide, so their
/// joint footprint has no neck, and the cup's top covers a tenth of it: the cluster was
/// reported as nothing, and the next Retrieve step ended "bar not found".
#[test]
fn a_bar_left_against_the_swept_cup_is_told_apart_from_it() {
    let ends = [
        (1u64, (0.4995, 0.1252, 0.168), (0.3320, 0.0600, 1.369)),
        (2, (0.5077, 0.1603, -2.472), (0.3781, 0.1161, 1.081)),
        (9, (0.6111, 0.0589, -2.287), (0.5366, 0.0445, -1.178)),
        (2, (0.5162, 0.1550, -2.638), (0.3633, 0.1163, 0.868)),
        (5, (0.6544, -0.0488, -2.205), (0.5245, -0.1456, -1.323)),
    ];
    for (seed, (bx, by, byaw), (cx, cy, cyaw)) in ends {
        let mut world = common::world("serving", seed);
        let top = world.scene().table("low_table").unwrap().top_z();
        let at = |x, y, z, yaw| nalgebra::Isometry3::new(Vector3::new(x, y, z), Vector3::z() * yaw);
        // The plate on the high table, out of these views.
        let ends = [
            ("bar", at(bx, by, top + 0.02, byaw)),
            ("cup", at(cx, cy, top + 0.03, cyaw)),
            ("plate", at(0.4, -0.66, 0.415, 0.7)),
        ];
        for (name, pose) in &ends {
            world.set_body_pose(name, pose).unwrap();
        }
        let [lo, hi] = world.scene().table_tops_above_base().unwrap();
        let config = PerceptionConfig {
            table_height_range: Some([lo - 0.05, hi + 0.05]),
            ..PerceptionConfig::default()
        };
        for (dx, dy) in [(0.0, 0.0), (0.05, -0.05), (-0.05, 0.05)] {
            let target = Point3::new(0.5 * (bx + cx) + dx, 0.5 * (by + cy) + dy, top);
            let mut frame = common::render(
                &world,
                &camera_looking_down(target, 0.45, 0.5, 0.0, 0.0),
                3,
                false,
                None,
            );
            // The truth the estimate is checked against: where the run left them.
            for (name, pose) in &ends {
                let o = frame.scene.objects.iter_mut().find(|o| o.name == *name);
                o.unwrap().pose = *pose;
            }
            let est = Perception::new(config.clone())
                .unwrap()
                .process(&frame.view(10, 1), 10)
                .unwrap();
            let checked = check_objects(&frame, &est, 0.005, 0.006);
            assert_eq!(
                checked, 2,
                "seed {seed}, view ({dx}, {dy}): bar and cup in view"
            );
        }
    }
}
