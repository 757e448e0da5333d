//! The shipped scenario files load, match REFERENCE.md's geometry, randomise within their
//! ranges deterministically, and malformed files are refused with file, line and field.

use std::path::PathBuf;

use orl_scenario::{Overlay, Scenario, ScenarioError, Shape, TargetShape};

fn scenarios_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

fn load(name: &str) -> Scenario {
    Scenario::load(scenarios_dir().join(format!("{name}.toml"))).unwrap_or_else(|e| panic!("{e}"))
}

const ALL: [&str; 9] = [
    "pick-place",
    "pick-place-tall-tables",
    "pick-place-cylinder",
    "pick-place-turned",
    "retrieve",
    "multi-retrieve",
    "edge-push",
    "serving",
    "calibrate-hand-eye",
];

#[test]
fn every_shipped_scenario_loads_and_instantiates() {
    for name in ALL {
        let s = load(name);
        assert_eq!(s.name, name);
        for seed in 0..200 {
            let scene = s
                .instantiate(seed)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            for o in &scene.objects {
                let t = scene.table(&o.support).unwrap();
                let p = o.pose.translation;
                assert!(
                    t.covers_xy(p.x, p.y, 0.0),
                    "{name} seed {seed}: {} off its table",
                    o.name
                );
                assert!((p.z - (t.top_z() + o.shape.half_height())).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn serving_geometry_matches_reference() {
    let scene = load("serving").nominal();
    let low = scene.table("low_table").unwrap();
    assert!((low.top_z() - 0.15).abs() < 1e-12);
    assert_eq!(low.half_extents, nalgebra::Vector3::new(0.5, 0.25, 0.075));
    let high = scene.table("high_table").unwrap();
    assert!((high.top_z() - 0.4).abs() < 1e-12);
    let plate = scene.object("plate").unwrap();
    assert_eq!(
        plate.shape,
        Shape::Cylinder {
            radius: 0.08,
            half_height: 0.015
        }
    );
    assert_eq!(plate.friction, 0.1);
    let bar = scene.object("bar").unwrap();
    assert_eq!(bar.mass, 0.1);
    assert_eq!(bar.role, orl_scenario::ObjectRole::Tool);
    let cup = scene.object("cup").unwrap();
    // Out of reach by the released reachability test: xy distance from the base over 0.7 m.
    assert!(cup.pose.translation.vector.xy().norm() > 0.7);
    assert_eq!(scene.robot.home, [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0]);
    assert_eq!(scene.goal.len(), 2);
    assert_eq!(scene.goal[0].to_string(), "(on plate high_table)");
}

#[test]
fn same_seed_same_scene_and_seeds_differ() {
    let s = load("retrieve");
    let a = s.instantiate(7).unwrap();
    let b = s.instantiate(7).unwrap();
    assert_eq!(a, b);
    let c = s.instantiate(8).unwrap();
    assert_ne!(a.object("cup").unwrap().pose, c.object("cup").unwrap().pose);
}

#[test]
fn retrieve_draws_stay_in_reference_ranges() {
    let s = load("retrieve");
    let (mut min_x, mut max_x) = (f64::MAX, f64::MIN);
    for seed in 0..500 {
        let scene = s.instantiate(seed).unwrap();
        let cup = scene.object("cup").unwrap();
        let p = cup.pose.translation;
        assert!(
            (0.75..=1.1).contains(&p.x) && (-0.2..=0.2).contains(&p.y),
            "cup at {p:?}"
        );
        assert!((0.4..=1.0).contains(&cup.friction));
        let Shape::Cuboid { half_extents } = cup.shape else {
            panic!("cup is a box")
        };
        assert!((0.02..=0.05).contains(&half_extents.x) && (0.02..=0.05).contains(&half_extents.y));
        assert_eq!(half_extents.z, 0.03);
        min_x = min_x.min(p.x);
        max_x = max_x.max(p.x);
        let bar = scene.object("bar").unwrap().pose.translation;
        assert!((0.35..=0.6).contains(&bar.x) && (-0.2..=0.2).contains(&bar.y));
    }
    // The draws actually spread over the range.
    assert!(min_x < 0.8 && max_x > 1.05, "x spread {min_x}..{max_x}");
}

#[test]
fn edge_push_draws_both_shapes_and_tilts_the_table() {
    let s = load("edge-push");
    let (mut cylinders, mut boxes) = (0, 0);
    let mut yaws = Vec::new();
    for seed in 0..200 {
        let scene = s.instantiate(seed).unwrap();
        match scene.object("plate").unwrap().shape {
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                assert!((0.06..=0.10).contains(&radius));
                assert_eq!(half_height, 0.015);
                cylinders += 1;
            }
            Shape::Cuboid { half_extents } => {
                assert!((0.06..=0.10).contains(&half_extents.x));
                assert_eq!(half_extents.z, 0.015);
                boxes += 1;
            }
        }
        let yaw = scene
            .table("low_table")
            .unwrap()
            .pose
            .rotation
            .euler_angles()
            .2;
        assert!(yaw.abs() <= std::f64::consts::PI / 36.0 + 1e-12);
        yaws.push(yaw);
    }
    assert!(
        cylinders > 60 && boxes > 60,
        "{cylinders} cylinders, {boxes} boxes"
    );
    assert!(yaws.iter().any(|y| y.abs() > 0.05));
}

#[test]
fn multi_retrieve_cups_never_overlap() {
    let s = load("multi-retrieve");
    for seed in 0..300 {
        let scene = s.instantiate(seed).unwrap();
        let a = scene.object("cup1").unwrap().pose.translation.vector;
        let b = scene.object("cup2").unwrap().pose.translation.vector;
        assert!((a - b).xy().norm() > 2.0 * 0.02 * 2f64.sqrt());
        for p in [a, b] {
            let r = p.xy().norm();
            assert!((0.8..=1.0).contains(&r), "radius {r}");
        }
    }
}

fn serving_text() -> String {
    std::fs::read_to_string(scenarios_dir().join("serving.toml")).unwrap()
}

fn refused(text: &str) -> ScenarioError {
    Scenario::parse(text, "bad.toml").expect_err("the file must be refused")
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .expect("needle in text")
        + 1
}

#[test]
fn syntax_error_names_file_and_line() {
    let text = serving_text().replacen("mass = 0.5", "mass = = 0.5", 1);
    let e = refused(&text);
    let ScenarioError::Syntax { path, line, .. } = &e else {
        panic!("{e}")
    };
    assert_eq!(path, &PathBuf::from("bad.toml"));
    assert_eq!(*line, line_of(&text, "mass = = 0.5"));
    assert!(e.to_string().starts_with("bad.toml:"), "{e}");
}

#[test]
fn unknown_field_is_named() {
    let text = serving_text().replacen("mass = 0.5", "maas = 0.5", 1);
    let e = refused(&text).to_string();
    assert!(e.contains("maas"), "{e}");
}

#[test]
fn negative_mass_names_object_field_and_line() {
    let text = serving_text().replacen("mass = 0.5", "mass = -0.5", 1);
    let e = refused(&text);
    let ScenarioError::Invalid {
        field,
        line,
        message,
        ..
    } = &e
    else {
        panic!("{e}")
    };
    assert_eq!(field, "objects[0] (plate).mass");
    assert!(message.contains("-0.5"));
    // The line of the offending [[objects]] entry.
    let entry = line_of(&text, "name = \"plate\"");
    assert!(
        (entry - 1..=entry + 6).contains(line),
        "line {line}, entry at {entry}"
    );
}

#[test]
fn unknown_support_and_goal_names_are_refused() {
    let e = refused(&serving_text().replacen(
        "on = \"low_table\"\nxy = [0.55",
        "on = \"kitchen\"\nxy = [0.55",
        1,
    ));
    assert!(e.to_string().contains("no table named `kitchen`"), "{e}");
    let e = refused(&serving_text().replace("\"on cup high_table\"", "\"on mug high_table\""));
    assert!(
        e.to_string().contains("goal[1]") && e.to_string().contains("mug"),
        "{e}"
    );
    let e = refused(&serving_text().replace("\"on cup high_table\"", "\"holding cup\""));
    assert!(e.to_string().contains("unknown goal predicate"), "{e}");
}

#[test]
fn home_outside_joint_limits_is_refused() {
    let e = refused(
        &serving_text().replace("home = [0.0, 0.0, 0.0, -1.5", "home = [0.0, 0.0, 0.0, 0.5"),
    );
    let ScenarioError::Invalid { field, .. } = &e else {
        panic!("{e}")
    };
    assert_eq!(field, "robot.home[3]");
}

#[test]
fn bad_ranges_and_overlaps_are_refused() {
    let e = refused(&serving_text().replace("x = [0.75, 0.95]", "x = [0.95, 0.75]"));
    assert!(e.to_string().contains("randomize[0].x"), "{e}");
    let e = refused(&serving_text().replace("xy = [0.8, 0.05]", "xy = [0.56, 0.1]"));
    assert!(e.to_string().contains("overlaps object `plate`"), "{e}");
    let e = refused(&serving_text().replace("xy = [0.8, 0.05]", "xy = [2.0, 0.05]"));
    assert!(
        e.to_string().contains("is not over table `low_table`"),
        "{e}"
    );
}

#[test]
fn missing_file_names_the_path() {
    let e = Scenario::load("/nonexistent/serving.toml").unwrap_err();
    assert!(e.to_string().contains("/nonexistent/serving.toml"), "{e}");
}

#[test]
fn the_calibration_cell_holds_a_sphere_and_no_task() {
    let s = load("calibrate-hand-eye");
    let scene = s.nominal();
    assert!(scene.objects.is_empty() && scene.goal.is_empty());
    let sphere = scene.target("sphere").unwrap();
    let TargetShape::Sphere { radius } = sphere.shape;
    assert_eq!(radius, 0.05);
    let table = scene.table(&sphere.support).unwrap();
    assert!((sphere.centre.z - (table.top_z() + radius)).abs() < 1e-12);
    assert_eq!(s.instantiate(3).unwrap().targets, scene.targets);
    // A task still needs a goal; a target needs a table and a positive radius.
    let e = refused(&serving_text().replace(
        "goal = [\"on plate high_table\", \"on cup high_table\"]",
        "goal = []",
    ));
    assert!(
        e.to_string().contains("goal: must hold at least one fact"),
        "{e}"
    );
    let cell = std::fs::read_to_string(scenarios_dir().join("calibrate-hand-eye.toml")).unwrap();
    let e = refused(&cell.replace("radius = 0.05", "radius = -0.05"));
    assert!(
        e.to_string().contains("targets[0] (sphere).shape.radius"),
        "{e}"
    );
    let e = refused(&cell.replace("on = \"low_table\"\nxy", "on = \"shelf\"\nxy"));
    assert!(e.to_string().contains("targets[0] (sphere).on"), "{e}");
    let e = refused(&cell.replace("xy = [0.55, 0.1]", "xy = [3.0, 0.1]"));
    assert!(e.to_string().contains("targets[0] (sphere).xy"), "{e}");
}

const OVERLAY: &str = r#"
scenario = "edge-push"

[[tables]]
name = "low_table"
center = [0.76, 0.01, 0.07]
size = [1.0, 0.5, 0.14]
yaw = 0.02

[tables.measured]
top_z = 0.14
normal = [0.0, 0.0, 1.0]
plane_rms_mm = 0.5
views = 4
edges = [{ side = "-x", start = [0.26, -0.2, 0.14], end = [0.26, 0.2, 0.14], support = 100 }]
"#;

#[test]
fn an_overlay_moves_its_tables_and_ends_their_randomisation() {
    let base = load("edge-push");
    let overlay = Overlay::parse(OVERLAY, "table.overlay.toml").unwrap();
    let s = base.clone().with_overlay(&overlay).unwrap();
    assert_eq!(
        s.overlay.as_deref(),
        Some(std::path::Path::new("table.overlay.toml"))
    );
    for seed in [0, 5, 9] {
        let scene = s.instantiate(seed).unwrap();
        let t = scene.table("low_table").unwrap();
        assert!((t.top_z() - 0.14).abs() < 1e-12);
        assert!(
            (t.pose.rotation.euler_angles().2 - 0.02).abs() < 1e-12,
            "seed {seed}"
        );
        // The objects stand on the measured top.
        let plate = scene.object("plate").unwrap();
        assert!((plate.pose.translation.z - (0.14 + plate.shape.half_height())).abs() < 1e-12);
    }
    // The other table and everything without an overlay are as the file says.
    assert_eq!(
        s.nominal().table("high_table"),
        base.nominal().table("high_table")
    );
}

#[test]
fn bad_overlays_name_the_file_line_and_field() {
    let base = load("edge-push");
    let bad = |text: &str| -> String {
        match Overlay::parse(text, "bad.overlay.toml") {
            Err(e) => e.to_string(),
            Ok(o) => base.clone().with_overlay(&o).unwrap_err().to_string(),
        }
    };
    let e = bad(&OVERLAY.replace("name = \"low_table\"", "name = \"bench\""));
    assert!(
        e.starts_with("bad.overlay.toml:4: tables[0].name") && e.contains("no table `bench`"),
        "{e}"
    );
    let e = bad(&OVERLAY.replace("size = [1.0, 0.5, 0.14]", "size = [1.0, -0.5, 0.14]"));
    assert!(e.contains("tables[0] (low_table).size"), "{e}");
    let e = bad(&OVERLAY.replace("normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, 2.0]"));
    assert!(e.contains("measured.normal"), "{e}");
    let e = bad(&OVERLAY.replace("side = \"-x\"", "side = \"left\""));
    assert!(e.contains("measured.edges[0].side"), "{e}");
    let e = bad(&OVERLAY.replace("scenario = \"edge-push\"", "scenario = \"serving\""));
    assert!(
        e.contains("bad.overlay.toml:1: scenario") && e.contains("edge-push"),
        "{e}"
    );
    let e = bad(&OVERLAY.replace("yaw = 0.02", "yaw = 0.02\ncolour = 1"));
    assert!(
        e.contains("bad.overlay.toml") && e.contains("colour"),
        "{e}"
    );
    // The plate no longer over the table: the overlay is refused, not the scenario file.
    let e = bad(&OVERLAY.replace("center = [0.76, 0.01, 0.07]", "center = [2.0, 0.01, 0.07]"));
    assert!(
        e.starts_with("bad.overlay.toml:") && e.contains("no longer holds"),
        "{e}"
    );
    let e = Scenario::load_with_overlay(
        scenarios_dir().join("edge-push.toml"),
        Some(std::path::Path::new("/nonexistent/t.overlay.toml")),
    )
    .unwrap_err();
    assert!(e.to_string().contains("/nonexistent/t.overlay.toml"), "{e}");
}
