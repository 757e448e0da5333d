//! Manifest validation: every bad value is refused with file:line:column and the field.

use crate::common;

use common::*;
use orl_skills::{ActionScaling, DiscriminatorInput, ObservationKind, SkillError, SkillManifest};

fn load(test: &str, text: &str) -> Result<SkillManifest, SkillError> {
    let dir = scratch(test);
    write_bundle(&dir, text);
    SkillManifest::load(&dir)
}

/// Loads an edited manifest and returns (line, field, message) of its error.
fn error(test: &str, text: String) -> (usize, String, String) {
    match load(test, &text) {
        Err(SkillError::Manifest {
            file,
            line,
            field,
            message,
            ..
        }) => {
            assert!(file.ends_with("skill.toml"), "{}", file.display());
            (line, field, message)
        }
        other => panic!("{test}: {other:?}"),
    }
}

fn line_of(text: &str, needle: &str) -> usize {
    text[..text.find(needle).expect(needle)]
        .matches('\n')
        .count()
        + 1
}

#[test]
fn a_valid_manifest_loads_with_its_values() {
    let m = load("valid", MANIFEST).unwrap();
    assert_eq!(m.name, "retrieve");
    assert_eq!(m.arguments, ["?a", "?o", "?p", "?x_0", "?x_g"]);
    assert!(m.operator.contains("(Around ?o ?x_g)"));
    assert_eq!((m.epsilon, m.k), (0.05, 10));
    assert_eq!((m.versions.opset, m.versions.ort.as_str()), (17, "1.32.0"));
    assert_eq!(m.spaces.state.shape(), [5]);
    assert_eq!(m.spaces.action.high(), ACTION_HIGH);
    assert_eq!(m.policy.goal_input.as_deref(), Some("goal"));
    assert_eq!(m.policy.action_scaling, ActionScaling::Normalized);
    assert_eq!(m.discriminator.input_space, DiscriminatorInput::State);
    assert!(m.policy.file.is_file() && m.dataset.is_dir());
}

#[test]
fn scalar_bounds_broadcast_and_operator_files_are_read() {
    let text = MANIFEST
        .replace(
            "[spaces.observation]\nshape = [5]\nlow = [0.0, -1.2, -0.5, -1.2, -3.1416]\nhigh = [1.2, 1.2, 1.2, 1.2, 3.1416]",
            "[spaces.observation]\nshape = [1, 48, 64]\nlow = 0\nhigh = 2",
        );
    let start = text.find("operator = \"\"\"").unwrap();
    let end = text[start + 14..].find("\"\"\"").unwrap() + start + 17;
    let operator = &text[start + 14..end - 3];
    let text = format!(
        "{}operator_file = \"retrieve.pddl\"{}",
        &text[..start],
        &text[end..]
    );
    let dir = scratch("operator_file");
    write_bundle(&dir, &text);
    std::fs::write(dir.join("retrieve.pddl"), operator).unwrap();
    let m = SkillManifest::load(&dir).unwrap();
    assert_eq!(m.spaces.observation.len(), 48 * 64);
    assert_eq!(m.spaces.observation.high()[3071], 2.0);
    assert_eq!(m.operator, operator);
}

#[test]
fn bad_values_name_line_and_field() {
    let cases: Vec<(&str, String, &str, &str, &str)> = vec![
        (
            "missing_policy",
            MANIFEST.replace("file = \"policy.onnx\"", "file = \"nope.onnx\""),
            "file = \"nope.onnx\"",
            "policy.file",
            "no such file",
        ),
        (
            "bound_count",
            MANIFEST.replace("low = [-1.2, -1.2]", "low = [-1.2]"),
            "low = [-1.2]",
            "spaces.goal.low",
            "1 values",
        ),
        (
            "low_above_high",
            MANIFEST.replace("high = [0.6, 0.4, 1.5]", "high = [0.6, -0.5, 1.5]"),
            "high = [0.6, -0.5, 1.5]",
            "spaces.action.high",
            "is below",
        ),
        (
            "k_zero",
            MANIFEST.replace("k = 10", "k = 0"),
            "k = 0",
            "k",
            "at least 1",
        ),
        (
            "epsilon",
            MANIFEST.replace("epsilon = 0.05", "epsilon = -1.0"),
            "epsilon = -1.0",
            "epsilon",
            "positive",
        ),
        (
            "unknown_field",
            MANIFEST.replace("k = 10", "k = 10\nkk = 3"),
            "kk = 3",
            "kk",
            "unknown field",
        ),
        (
            "argument_missing_from_operator",
            MANIFEST.replace("\"?x_g\"]", "\"?x_g\", \"?y\"]"),
            "arguments",
            "arguments",
            "",
        ),
        (
            "bad_scaling",
            MANIFEST.replace("\"normalized\"", "\"squashed\""),
            "action_scaling",
            "(syntax)",
            "squashed",
        ),
        (
            "state_image",
            MANIFEST.replacen("shape = [5]", "shape = [5, 1]", 1),
            "shape = [5, 1]",
            "spaces.state.shape",
            "KD-tree",
        ),
        (
            "opset_mismatch",
            MANIFEST.replace("opset = 17", "opset = 18"),
            "opset = 18",
            "versions.opset",
            "imports opset 17",
        ),
        (
            "bad_version",
            MANIFEST.replace("ort = \"1.32.0\"", "ort = \"latest\""),
            "ort = \"latest\"",
            "versions.ort",
            "not a version",
        ),
    ];
    for (test, text, at, field, message) in cases {
        let (line, got_field, got_message) = error(test, text.clone());
        if test == "argument_missing_from_operator" {
            assert_eq!(got_field, "operator", "{test}");
            assert!(
                got_message.contains("`?y` does not occur"),
                "{test}: {got_message}"
            );
            continue;
        }
        assert_eq!(line, line_of(&text, at), "{test}: {got_message}");
        if field != "(syntax)" {
            assert_eq!(got_field, field, "{test}: {got_message}");
        }
        assert!(got_message.contains(message), "{test}: {got_message}");
    }
}

/// A copy of the committed Retrieve bundle with its manifest passed through `edit`.
fn retrieve_copy(test: &str, edit: impl Fn(&str) -> String) -> std::path::PathBuf {
    bundle_copy("retrieve", test, edit)
}

/// The (field, message) a copy of the committed bundle `models/NAME` is refused with once
/// `from` in its manifest is replaced by `to`.
fn refused(name: &str, test: &str, from: &str, to: &str) -> (String, String) {
    let dir = bundle_copy(name, test, |t| t.replace(from, to));
    match SkillManifest::load(&dir) {
        Err(SkillError::Manifest { field, message, .. }) => (field, message),
        other => panic!("{test}: expected a refusal, got {other:?}"),
    }
}

/// A copy of the committed bundle `models/NAME` with its manifest passed through `edit`.
fn bundle_copy(name: &str, test: &str, edit: impl Fn(&str) -> String) -> std::path::PathBuf {
    let from = orl_test_support::workspace_root().join("models").join(name);
    let dir = scratch(test);
    for file in ["policy.onnx", "discriminator.onnx"] {
        std::fs::copy(from.join(file), dir.join(file)).unwrap();
    }
    std::fs::create_dir_all(dir.join("dataset")).unwrap();
    for entry in std::fs::read_dir(from.join("dataset")).unwrap().flatten() {
        std::fs::copy(entry.path(), dir.join("dataset").join(entry.file_name())).unwrap();
    }
    let text = std::fs::read_to_string(from.join("skill.toml")).unwrap();
    std::fs::write(dir.join("skill.toml"), edit(&text)).unwrap();
    dir
}

#[test]
fn the_planning_table_is_checked_against_the_operator_and_the_state_space() {
    let m = SkillManifest::load(&retrieve_copy("planning-ok", str::to_string)).unwrap();
    let p = m.planning.expect("the committed bundle plans");
    assert_eq!(p.state, "RetrieveState");
    assert_eq!((p.objects, p.target_index, p.steered), (2, 1, true));
    assert_eq!(
        (p.from.as_str(), p.to.as_str()),
        ("CanRetrieveFrom", "CanRetrieveTo")
    );

    let refused = |test: &str, from: &str, to: &str| refused("retrieve", test, from, to);
    // The target must be one of the state's objects, not a pose.
    let (field, message) = refused("planning-target", "target = \"?o\"", "target = \"?pb\"");
    assert_eq!(field, "planning.target");
    assert!(message.contains("RetrieveState"), "{message}");
    // A state predicate takes (object, pose) pairs and the state.
    let (field, message) = refused(
        "planning-state",
        "state = \"RetrieveState\"",
        "state = \"CanRetrieveTo\"",
    );
    assert_eq!(field, "planning.state");
    assert!(message.contains("2 arguments"), "{message}");
    // A predicate the operator does not use.
    let (field, _) = refused(
        "planning-from",
        "from = \"CanRetrieveFrom\"",
        "from = \"Nope\"",
    );
    assert_eq!(field, "planning.from");
    // Two objects of three features fill the 6-element state; one object would not.
    let (field, message) = refused(
        "planning-features",
        "(RetrieveState ?b ?pb ?o ?p ?x_0)",
        "(RetrieveState ?o ?p ?x_0)",
    );
    assert_eq!(field, "planning.object_state");
    assert!(message.contains("spaces.state has 6"), "{message}");
}

#[test]
fn a_theta_that_reads_images_names_the_view_the_planner_renders_for_it() {
    let m =
        SkillManifest::load(&bundle_copy("edge-push", "observation-ok", str::to_string)).unwrap();
    assert_eq!(
        m.planning.expect("the committed bundle plans").observation,
        Some(ObservationKind::TopDownDepth)
    );
    let refused = |name: &str, test: &str, from: &str, to: &str| -> (String, String) {
        let dir = bundle_copy(name, test, |t| t.replace(from, to));
        match SkillManifest::load(&dir) {
            Err(SkillError::Manifest { field, message, .. }) => (field, message),
            other => panic!("{test}: expected a refusal, got {other:?}"),
        }
    };
    let (field, message) = refused(
        "edge-push",
        "observation-missing",
        "observation = \"top_down_depth\"\n",
        "",
    );
    assert_eq!(field, "planning.observation");
    assert!(message.contains("top_down_depth"), "{message}");
    let (field, message) = refused(
        "retrieve",
        "observation-on-states",
        "steered = true",
        "steered = true\nobservation = \"top_down_depth\"",
    );
    assert_eq!(field, "planning.observation");
    assert!(message.contains("reads the state"), "{message}");
}

#[test]
fn the_motion_table_says_what_an_action_does_and_bad_values_are_refused() {
    let m = SkillManifest::load(&bundle_copy("edge-push", "motion-ok", str::to_string)).unwrap();
    let Some(orl_skills::MotionSpec::EdgePush(push)) = m.motion else {
        panic!(
            "the committed EdgePush bundle declares its push: {:?}",
            m.motion
        )
    };
    assert_eq!(
        (push.push_radius, push.max_push, push.max_steps),
        (0.15, 0.2, 20)
    );
    // The action's angle 0 starts on +x of the object and heads back across it, a full push.
    let (start, end) = push.push_line(&[0.0, 0.5, 1.0], [0.5, 0.0], 0.08);
    assert!(
        (start[0] - 0.65).abs() < 1e-12 && start[1].abs() < 1e-12,
        "{start:?}"
    );
    assert!(
        (end[0] - 0.45).abs() < 1e-12 && end[1].abs() < 1e-12,
        "{end:?}"
    );
    // A wide object starts the pusher clear of it.
    assert!(push.start_radius(0.2) > 0.2 + 0.014);
    let refused = |test: &str, from: &str, to: &str| refused("edge-push", test, from, to);
    let (field, message) = refused("motion-speed", "speed = 0.1", "speed = -0.1");
    assert_eq!(field, "motion.speed");
    assert!(message.contains("-0.1"), "{message}");
    let (field, _) = refused("motion-steps", "max_steps = 20", "max_steps = 0");
    assert_eq!(field, "motion.max_steps");
    let (_, message) = refused("motion-kind", "kind = \"edge_push\"", "kind = \"juggle\"");
    assert!(
        message.contains("`juggle`") && message.contains("edge_push"),
        "{message}"
    );
    // A bundle without the table loads; the stack then cannot carry it out.
    let m = SkillManifest::load(&retrieve_copy("motion-none", str::to_string)).unwrap();
    assert!(m.motion.is_none());
}

#[test]
fn a_push_turns_the_hand_at_most_an_eighth_of_a_turn_from_home() {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    for yaw in [-3.0, -1.0, 0.0, 0.7, 2.0, 3.1] {
        let h = orl_skills::EdgePushMotion::hand_yaw(yaw, 0.3);
        assert!((h - 0.3).abs() <= FRAC_PI_4 + 1e-12, "{yaw}: {h}");
        // The same face: a multiple of a quarter turn from the push's heading.
        let k = (h - yaw) / FRAC_PI_2;
        assert!((k - k.round()).abs() < 1e-9, "{yaw}: {h}");
    }
}

#[test]
fn a_skills_target_size_is_read_and_a_range_that_is_no_range_is_refused() {
    let m = SkillManifest::load(&retrieve_copy("target-size-ok", str::to_string)).unwrap();
    let p = m.planning.expect("the committed bundle plans");
    assert_eq!(p.target_size, Some([0.02, 0.05]));
    for (test, to) in [
        ("target-size-reversed", "target_size = [0.05, 0.02]"),
        ("target-size-zero", "target_size = [0.0, 0.05]"),
    ] {
        let (field, message) = refused("retrieve", test, "target_size = [0.02, 0.05]", to);
        assert_eq!(field, "planning.target_size", "{test}");
        assert!(message.contains("smallest <= largest"), "{test}: {message}");
    }
}
