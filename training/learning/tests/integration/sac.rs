//! SAC on the point mass: it learns, and a resumed run continues exactly.

use crate::common;

use common::{point_masses, scratch, success_rate};
use orl_training::{RunDir, SacConfig, read_curve, train_sac};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Small networks and batches so the test runs in seconds; the algorithm is the default's.
fn small(total_steps: u64, checkpoint_every: u64) -> SacConfig {
    SacConfig {
        total_steps,
        batch_size: 64,
        hidden: vec![64, 64],
        learning_rate: 1e-3,
        learning_starts: 200,
        checkpoint_every,
        log_every_updates: 50,
        seed: 7,
        ..SacConfig::default()
    }
}

#[test]
fn sac_learns_to_reach_the_goal() {
    let dir = scratch("sac-learns");
    let run = RunDir::create(&dir).unwrap();
    let out = train_sac(|seed| point_masses(4, seed), &small(6_000, 3_000), &run).unwrap();

    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let random = success_rate(200, 99, |_| {
        vec![rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0)]
    });
    let mut eval_rng = ChaCha8Rng::seed_from_u64(2);
    let learned = success_rate(200, 99, |obs| out.sac.act(obs, 1, true, &mut eval_rng));
    eprintln!(
        "success: random {random:.2}, SAC {learned:.2}, alpha {:.3}",
        out.sac.alpha()
    );
    assert!(
        random < 0.5,
        "the task is too easy for a test: random {random}"
    );
    assert!(
        learned > 0.9,
        "SAC success {learned} after 6,000 steps (random {random})"
    );

    // The critic's TD loss falls once the policy settles; the curve and plot are written.
    let early: f32 = out.losses[..5].iter().map(|l| l.1.critic).sum::<f32>() / 5.0;
    let late: f32 = out.losses[out.losses.len() - 5..]
        .iter()
        .map(|l| l.1.critic)
        .sum::<f32>()
        / 5.0;
    eprintln!("critic loss early {early:.3}, late {late:.3}");
    assert!(late < early, "critic loss rose: {early} -> {late}");
    let curve = read_curve(&run.curve_csv()).unwrap();
    assert_eq!(curve, out.curve);
    let tail = &curve[curve.len() - 50..];
    let tail_success = tail.iter().filter(|r| r.success).count();
    assert!(
        tail_success > 35,
        "last 50 training episodes: {tail_success} successes"
    );
    let png = std::fs::read(run.curve_png()).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn sac_resumes_exactly_from_a_checkpoint() {
    let config = small(900, 450);
    let whole_dir = scratch("sac-whole");
    let whole = RunDir::create(&whole_dir).unwrap();
    let uninterrupted = train_sac(|seed| point_masses(3, seed), &config, &whole).unwrap();

    // The same run stopped after its first checkpoint, then started again.
    let cut_dir = scratch("sac-cut");
    let cut = RunDir::create(&cut_dir).unwrap();
    let first = train_sac(
        |seed| point_masses(3, seed),
        &SacConfig {
            total_steps: 450,
            ..config.clone()
        },
        &cut,
    )
    .unwrap();
    assert_eq!(first.resumed_from, None);
    let resumed = train_sac(|seed| point_masses(3, seed), &config, &cut).unwrap();
    assert_eq!(resumed.resumed_from, Some(450));

    assert_eq!(resumed.curve, uninterrupted.curve);
    assert_eq!(resumed.sac.updates(), uninterrupted.sac.updates());
    assert_eq!(
        resumed.sac.alpha().to_bits(),
        uninterrupted.sac.alpha().to_bits()
    );
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let obs: Vec<f32> = (0..64 * 4).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut r1 = ChaCha8Rng::seed_from_u64(4);
    let mut r2 = ChaCha8Rng::seed_from_u64(4);
    let a = uninterrupted.sac.act(&obs, 64, false, &mut r1);
    let b = resumed.sac.act(&obs, 64, false, &mut r2);
    assert_eq!(a, b, "the resumed actor differs from the uninterrupted one");
    assert_eq!(
        read_curve(&cut.curve_csv()).unwrap(),
        read_curve(&whole.curve_csv()).unwrap()
    );
    let _ = std::fs::remove_dir_all(whole_dir);
    let _ = std::fs::remove_dir_all(cut_dir);
}

#[test]
fn bad_configuration_is_refused_by_field() {
    let dir = scratch("sac-bad-config");
    let run = RunDir::create(&dir).unwrap();
    let err = train_sac(
        |seed| point_masses(1, seed),
        &SacConfig {
            tau: 0.0,
            ..SacConfig::default()
        },
        &run,
    )
    .unwrap_err();
    assert!(err.to_string().contains("`tau`"), "{err}");
    let err = toml::from_str::<SacConfig>("batch_sise = 3").unwrap_err();
    assert!(err.to_string().contains("batch_sise"), "{err}");
    let _ = std::fs::remove_dir_all(dir);
}
