//! π and Θ through ONNX Runtime, compared with the fixture networks evaluated by hand.

use crate::common;

use common::*;
use orl_skills::{
    ActionScaling, Discriminator, Policy, PolicySpec, SkillBundle, SkillError, SkillManifest,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TOLERANCE: f64 = 1e-5;

fn manifest(test: &str, text: &str) -> SkillManifest {
    let dir = scratch(test);
    write_bundle(&dir, text);
    SkillManifest::load(&dir).unwrap()
}

fn random_rows(rng: &mut ChaCha8Rng, rows: usize, len: usize) -> Vec<f32> {
    (0..rows * len)
        .map(|_| rng.random_range(-1.5..1.5))
        .collect()
}

fn expected_action(observation: &[f32], goal: &[f32]) -> Vec<f64> {
    let o: Vec<f64> = observation.iter().map(|&v| f64::from(v)).collect();
    let g: Vec<f64> = goal.iter().map(|&v| f64::from(v)).collect();
    policy_mlp(&o, &g)
        .iter()
        .enumerate()
        .map(|(i, a)| ACTION_LOW[i] + (a + 1.0) * 0.5 * (ACTION_HIGH[i] - ACTION_LOW[i]))
        .collect()
}

fn assert_close(got: &[f32], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (f64::from(*g) - w).abs() <= TOLERANCE,
            "{what}[{i}]: ort {g}, closed form {w}"
        );
    }
}

#[test]
fn policy_matches_the_closed_form_one_by_one_and_batched() {
    let Some(runtime) = runtime() else { return };
    let m = manifest("policy", MANIFEST);
    let mut policy = Policy::load(runtime, &m.policy, &m.spaces).unwrap();
    assert_eq!(
        (
            policy.observation_len(),
            policy.goal_len(),
            policy.action_len()
        ),
        (5, Some(2), 3)
    );
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let rows = 16;
    let observations = random_rows(&mut rng, rows, 5);
    let goals = random_rows(&mut rng, rows, 2);
    let batched = policy.act_batch(&observations, Some(&goals)).unwrap();
    let mut spread = 0.0f64;
    for r in 0..rows {
        let (o, g) = (&observations[r * 5..r * 5 + 5], &goals[r * 2..r * 2 + 2]);
        let want = expected_action(o, g);
        let single = policy.act(o, Some(g)).unwrap();
        assert_close(&single, &want, &format!("row {r}"));
        assert_close(
            &batched[r * 3..r * 3 + 3],
            &want,
            &format!("batched row {r}"),
        );
        for (i, a) in single.iter().enumerate() {
            assert!((ACTION_LOW[i] as f32..=ACTION_HIGH[i] as f32).contains(a));
        }
        spread = spread.max((want[0] - expected_action(&observations[..5], &goals[..2])[0]).abs());
    }
    // The inputs really change the output (the comparison is not of constants).
    assert!(spread > 1e-3, "spread {spread}");
}

#[test]
fn discriminator_matches_the_closed_form() {
    let Some(runtime) = runtime() else { return };
    let m = manifest("discriminator", MANIFEST);
    let mut d = Discriminator::load(runtime, &m.discriminator, &m.spaces).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let states = random_rows(&mut rng, 32, 5);
    let batched = d.success_probabilities(&states).unwrap();
    let (mut accepted, mut rejected) = (0, 0);
    for r in 0..32 {
        let s = &states[r * 5..r * 5 + 5];
        let want = discriminator_mlp(&s.iter().map(|&v| f64::from(v)).collect::<Vec<_>>());
        let p = d.success_probability(s).unwrap();
        assert!(
            (f64::from(p) - want).abs() <= TOLERANCE,
            "row {r}: {p} vs {want}"
        );
        assert!((f64::from(batched[r]) - want).abs() <= TOLERANCE);
        if d.accepts(s).unwrap() {
            assert!(want >= 0.5 - TOLERANCE);
            accepted += 1;
        } else {
            rejected += 1;
        }
    }
    assert!(accepted + rejected == 32);
}

#[test]
fn an_sb3_style_export_loads_through_the_same_path_and_is_clipped() {
    let Some(runtime) = runtime() else { return };
    let mut m = manifest("sb3", MANIFEST);
    let spec = PolicySpec {
        file: fixtures().join("sb3_style_policy.onnx"),
        observation_input: "input".into(),
        goal_input: None,
        action_output: "actions".into(),
        action_scaling: ActionScaling::Bounded,
    };
    m.spaces.action = orl_skills::Space::new(vec![3], vec![-0.5; 3], vec![0.5; 3]).unwrap();
    let mut policy = Policy::load(runtime, &spec, &m.spaces).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut clipped = 0;
    for _ in 0..32 {
        let o = random_rows(&mut rng, 1, 5);
        let raw = sb3_actions(&o.iter().map(|&v| f64::from(v)).collect::<Vec<_>>());
        clipped += raw.iter().filter(|a| a.abs() > 0.5).count();
        let want: Vec<f64> = raw.iter().map(|a| a.clamp(-0.5, 0.5)).collect();
        assert_close(&policy.act(&o, None).unwrap(), &want, "sb3 action");
    }
    assert!(
        clipped > 0,
        "no raw action left the bounds: clipping untested"
    );
    let err = policy.act(&[0.0; 5], Some(&[0.0, 0.0])).unwrap_err();
    assert!(err.to_string().contains("takes no sub-goal"), "{err}");
}

fn load_error(test: &str, edit: impl Fn(&str) -> String) -> String {
    let runtime = runtime().expect("checked by the caller");
    let m = manifest(test, &edit(MANIFEST));
    match Policy::load(runtime, &m.policy, &m.spaces) {
        Ok(_) => match Discriminator::load(runtime, &m.discriminator, &m.spaces) {
            Ok(_) => panic!("{test}: loaded"),
            Err(e) => e.to_string(),
        },
        Err(e) => e.to_string(),
    }
}

#[test]
fn mismatched_signatures_are_refused_with_the_file_and_the_mismatch() {
    if runtime().is_none() {
        return;
    }
    let err = load_error("wrong_input", |m| {
        m.replace(
            r#"observation_input = "observation""#,
            r#"observation_input = "obs""#,
        )
    });
    assert!(err.contains("policy.onnx"), "{err}");
    assert!(
        err.contains("`obs`") && err.contains("`observation` f32[batch, 5]"),
        "{err}"
    );

    let err = load_error("wrong_shape", |m| {
        m.replace(
            "[spaces.observation]\nshape = [5]\nlow = [0.0, -1.2, -0.5, -1.2, -3.1416]\nhigh = [1.2, 1.2, 1.2, 1.2, 3.1416]",
            "[spaces.observation]\nshape = [6]\nlow = 0.0\nhigh = 1.0",
        )
    });
    assert!(
        err.contains("policy.onnx") && err.contains("dimension 1 is 5, not 6"),
        "{err}"
    );

    let err = load_error("undeclared_goal", |m| {
        m.replace("goal_input = \"goal\"\n", "")
    });
    assert!(
        err.contains("input `goal` f32[batch, 2] is not declared"),
        "{err}"
    );

    let err = load_error("wrong_output", |m| {
        m.replace(r#"output = "success_probability""#, r#"output = "p""#)
    });
    assert!(
        err.contains("discriminator.onnx") && err.contains("no output `p`"),
        "{err}"
    );

    let err = load_error("wrong_action", |m| {
        m.replace(
            "[spaces.action]\nshape = [3]\nlow = [0.4, -0.4, -1.5]\nhigh = [0.6, 0.4, 1.5]",
            "[spaces.action]\nshape = [2]\nlow = -1.0\nhigh = 1.0",
        )
    });
    assert!(
        err.contains("output `action`") && err.contains("not 2"),
        "{err}"
    );
}

#[test]
fn bad_inputs_at_run_time_are_errors_not_actions() {
    let Some(runtime) = runtime() else { return };
    let m = manifest("bad_inputs", MANIFEST);
    let mut policy = Policy::load(runtime, &m.policy, &m.spaces).unwrap();
    let goal = [0.0f32; 2];
    // (observation, goal, expected message)
    type Case<'a> = (&'a [f32], Option<&'a [f32]>, &'a str);
    let cases: [Case; 4] = [
        (&[0.0; 4], Some(&goal), "4 values"),
        (&[0.0; 5], None, "pass a sub-goal"),
        (&[0.0, 0.0, f32::NAN, 0.0, 0.0], Some(&goal), "NaN"),
        (&[0.0; 5], Some(&[0.0]), "goal"),
    ];
    for (observation, goal, expected) in cases {
        let err = policy.act(observation, goal).unwrap_err();
        assert!(matches!(err, SkillError::Input { .. }), "{err}");
        assert!(err.to_string().contains(expected), "{err}");
    }
}

#[test]
fn a_bundle_opens_whole() {
    if runtime().is_none() {
        return;
    }
    let dir = scratch("bundle");
    write_bundle(&dir, MANIFEST);
    let mut bundle = SkillBundle::open(&dir).unwrap();
    assert_eq!(bundle.manifest.name, "retrieve");
    assert_eq!(bundle.sub_goals.dataset().pairs(), 4);
    let x0 = [0.8f32, 0.0, 0.5, 0.0, 0.0];
    let action = bundle.policy.act(&x0, Some(&[0.5, 0.1])).unwrap();
    assert_close(&action, &expected_action(&x0, &[0.5, 0.1]), "bundle action");
    let best = bundle
        .sub_goals
        .most_optimistic(&[0.8, 0.0, 0.5, 0.0, 0.0], 4, |x| x[0] < 0.7)
        .unwrap()
        .expect("every pair has a success");
    // Pairs 1 and 3 only keep their in-reach success (optimism 1); pair 1 is nearer.
    assert_eq!((best.optimism, best.substitution.pair), (1.0, 1));
}
