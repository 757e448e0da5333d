//! σ against a brute-force oracle, and its tie-breaking.

use orl_skills::{DatasetShape, EpisodeOutcome, Space, SubGoalDataset, SubGoalGenerator};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn state_space() -> Space {
    // Retrieve's observation bounds (REFERENCE.md): metres and radians, normalised by σ.
    Space::new(
        vec![5],
        vec![0.0, -1.2, -0.5, -1.2, -std::f64::consts::PI],
        vec![1.2, 1.2, 1.2, 1.2, std::f64::consts::PI],
    )
    .unwrap()
}

fn random_state(rng: &mut ChaCha8Rng, space: &Space) -> Vec<f64> {
    space
        .low()
        .iter()
        .zip(space.high())
        .map(|(l, h)| rng.random_range(*l..*h))
        .collect()
}

/// `initial_states` distinct x0, each with `goals_per_state` pairs of n = 4 episodes.
fn random_dataset(seed: u64, initial_states: usize, goals_per_state: usize) -> SubGoalDataset {
    let space = state_space();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = 4;
    let mut data = SubGoalDataset::new(DatasetShape {
        state_dim: 5,
        goal_dim: 2,
        effects_per_pair: n,
    })
    .unwrap();
    for _ in 0..initial_states {
        let x0 = random_state(&mut rng, &space);
        for _ in 0..goals_per_state {
            let xg = [rng.random_range(0.3..0.7), rng.random_range(-0.4..0.4)];
            let effects: Vec<Vec<f64>> = (0..n)
                .map(|_| {
                    let mut e = x0.clone();
                    e[0] = xg[0] + rng.random_range(-0.2..0.2);
                    e[1] = xg[1] + rng.random_range(-0.2..0.2);
                    e
                })
                .collect();
            let episodes: Vec<EpisodeOutcome> = effects
                .iter()
                .map(|e| EpisodeOutcome {
                    effect_state: e,
                    success: rng.random_bool(0.6),
                })
                .collect();
            data.push(&x0, &xg, &episodes).unwrap();
        }
    }
    data
}

fn normalised_distance(space: &Space, a: &[f64], b: &[f64]) -> f64 {
    (0..a.len())
        .map(|i| ((a[i] - b[i]) / (space.high()[i] - space.low()[i])).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The Retrieve → Pick hand-off: the object ends within the arm's reach (REFERENCE: xy
/// distance from the base <= 0.7).
fn reachable(x: &[f64]) -> bool {
    x[0].hypot(x[1]) <= 0.7
}

#[test]
fn query_matches_brute_force() {
    let space = state_space();
    let data = random_dataset(5, 300, 3);
    let sigma = SubGoalGenerator::new(data.clone(), &space).unwrap();
    assert_eq!(sigma.initial_states(), 300);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..50 {
        let x = random_state(&mut rng, &space);
        let k = rng.random_range(1..12);
        let found = sigma.query(&x, k).unwrap();

        // Oracle: every distinct x0 (pairs 3i..3i+3 share one) by normalised distance.
        let mut oracle: Vec<(f64, usize)> = (0..300)
            .map(|s| {
                (
                    normalised_distance(&space, &x, data.initial_state(3 * s)),
                    s,
                )
            })
            .collect();
        oracle.sort_by(|a, b| a.0.total_cmp(&b.0));
        assert_eq!(found.initial_states.len(), k);
        for (near, (d, s)) in found.initial_states.iter().zip(&oracle) {
            assert!(
                (near.distance - d).abs() < 1e-12,
                "{} vs {d}",
                near.distance
            );
            assert_eq!(near.state, data.initial_state(3 * s));
            assert_eq!(
                near.pairs,
                [3 * *s as u32, 3 * *s as u32 + 1, 3 * *s as u32 + 2]
            );
        }

        let mut expected: Vec<usize> = oracle[..k]
            .iter()
            .flat_map(|&(_, s)| 3 * s..3 * s + 3)
            .filter(|&p| (0..4).any(|e| data.success(p, e)))
            .collect();
        expected.sort_by(|a, b| {
            let (da, db) = (
                oracle.iter().find(|o| o.1 == a / 3).unwrap().0,
                oracle.iter().find(|o| o.1 == b / 3).unwrap().0,
            );
            da.total_cmp(&db).then(a.cmp(b))
        });
        let got: Vec<usize> = found.substitutions.iter().map(|s| s.pair).collect();
        assert_eq!(got, expected);
        for s in &found.substitutions {
            let effects: Vec<&[f64]> = s.effect_states().collect();
            let want: Vec<&[f64]> = (0..4)
                .filter(|&e| data.success(s.pair, e))
                .map(|e| data.effect_state(s.pair, e))
                .collect();
            assert_eq!(effects, want);
            assert_eq!(s.successes, want.len());
            assert_eq!(s.sub_goal(), data.sub_goal(s.pair));
        }
    }
}

#[test]
fn most_optimistic_is_the_oracle_argmax() {
    let space = state_space();
    let data = random_dataset(6, 200, 2);
    let sigma = SubGoalGenerator::new(data.clone(), &space).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let mut partial = 0;
    for _ in 0..50 {
        let x = random_state(&mut rng, &space);
        let found = sigma.query(&x, 8).unwrap();
        let mut calls = 0;
        let best = sigma
            .most_optimistic(&x, 8, |e| {
                calls += 1;
                reachable(e)
            })
            .unwrap()
            .expect("some neighbour succeeded");
        assert_eq!(
            calls,
            found
                .substitutions
                .iter()
                .map(|s| s.successes)
                .sum::<usize>()
        );
        // Oracle: maximise (optimism, successes, -distance, -pair).
        let scored: Vec<(f64, usize, f64, usize)> = found
            .substitutions
            .iter()
            .map(|s| {
                let ok = s.effect_states().filter(|e| reachable(e)).count();
                (
                    ok as f64 / s.successes as f64,
                    s.successes,
                    s.distance,
                    s.pair,
                )
            })
            .collect();
        let want = scored
            .iter()
            .max_by(|a, b| {
                a.0.total_cmp(&b.0)
                    .then(a.1.cmp(&b.1))
                    .then(b.2.total_cmp(&a.2))
                    .then(b.3.cmp(&a.3))
            })
            .unwrap();
        assert_eq!(best.substitution.pair, want.3);
        assert_eq!(best.optimism, want.0);
        if best.optimism < 1.0 {
            partial += 1;
        }
    }
    // The predicate decided something: not every answer was trivially optimism 1.
    assert!(partial > 0 || scored_some_rejections(&sigma, &space));
}

fn scored_some_rejections(sigma: &SubGoalGenerator, space: &Space) -> bool {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    (0..50).any(|_| {
        let x = random_state(&mut rng, space);
        sigma
            .query(&x, 8)
            .unwrap()
            .substitutions
            .iter()
            .any(|s| s.effect_states().any(|e| !reachable(e)))
    })
}

fn pair(data: &mut SubGoalDataset, x0: [f64; 5], xg: [f64; 2], effects: &[([f64; 5], bool)]) {
    let episodes: Vec<EpisodeOutcome> = effects
        .iter()
        .map(|(e, s)| EpisodeOutcome {
            effect_state: e,
            success: *s,
        })
        .collect();
    data.push(&x0, &xg, &episodes).unwrap();
}

#[test]
fn ties_break_by_success_rate_then_distance_then_index() {
    let shape = DatasetShape {
        state_dim: 5,
        goal_dim: 2,
        effects_per_pair: 4,
    };
    let mut data = SubGoalDataset::new(shape).unwrap();
    let near = [0.8, 0.0, 0.5, 0.0, 0.0];
    let far = [0.9, 0.0, 0.5, 0.0, 0.0];
    let inside = [0.5, 0.0, 0.5, 0.0, 0.0];
    let outside = [0.9, 0.0, 0.5, 0.0, 0.0];
    // 0: far, optimism 2/2 with 2 successes.
    pair(
        &mut data,
        far,
        [0.5, 0.0],
        &[
            (inside, true),
            (inside, true),
            (outside, false),
            (outside, false),
        ],
    );
    // 1: near, optimism 2/2 with 2 successes (beats 0 on distance).
    pair(
        &mut data,
        near,
        [0.5, 0.1],
        &[
            (inside, true),
            (inside, true),
            (outside, false),
            (outside, false),
        ],
    );
    // 2: near, optimism 1/2: worse than 1.
    pair(
        &mut data,
        near,
        [0.5, 0.2],
        &[
            (inside, true),
            (outside, true),
            (outside, false),
            (outside, false),
        ],
    );
    // 3: never succeeded: not a substitution.
    pair(&mut data, near, [0.5, 0.3], &[(inside, false); 4]);
    let sigma = SubGoalGenerator::new(data.clone(), &state_space()).unwrap();
    assert_eq!(sigma.initial_states(), 2);
    let found = sigma.query(&near, 2).unwrap();
    assert_eq!(
        found
            .substitutions
            .iter()
            .map(|s| s.pair)
            .collect::<Vec<_>>(),
        [1, 2, 0]
    );
    let best = sigma.most_optimistic(&near, 2, reachable).unwrap().unwrap();
    assert_eq!(
        (best.substitution.pair, best.satisfied, best.optimism),
        (1, 2, 1.0)
    );

    // 4: near, optimism 3/3 — the same optimism as pair 1 but a higher success rate.
    pair(
        &mut data,
        near,
        [0.5, 0.4],
        &[
            (inside, true),
            (inside, true),
            (inside, true),
            (outside, false),
        ],
    );
    // 5: a copy of 4: equal in everything, so the lower index (4) stays.
    pair(
        &mut data,
        near,
        [0.5, 0.4],
        &[
            (inside, true),
            (inside, true),
            (inside, true),
            (outside, false),
        ],
    );
    let sigma = SubGoalGenerator::new(data, &state_space()).unwrap();
    let best = sigma.most_optimistic(&near, 2, reachable).unwrap().unwrap();
    assert_eq!(best.substitution.pair, 4);
    assert_eq!(best.substitution.success_rate(), 0.75);

    // k = 1 sees only the nearest initial state; nothing reachable means optimism 0.
    let best = sigma.most_optimistic(&far, 1, |_| false).unwrap().unwrap();
    assert_eq!((best.substitution.pair, best.optimism), (0, 0.0));
}

#[test]
fn no_success_nearby_means_no_substitution_and_bad_queries_are_errors() {
    let mut data = SubGoalDataset::new(DatasetShape {
        state_dim: 5,
        goal_dim: 2,
        effects_per_pair: 1,
    })
    .unwrap();
    let x0 = [0.8, 0.0, 0.5, 0.0, 0.0];
    pair(&mut data, x0, [0.5, 0.0], &[(x0, false)]);
    let sigma = SubGoalGenerator::new(data, &state_space()).unwrap();
    assert!(sigma.query(&x0, 5).unwrap().substitutions.is_empty());
    assert_eq!(sigma.query(&x0, 5).unwrap().initial_states.len(), 1);
    assert!(sigma.most_optimistic(&x0, 5, |_| true).unwrap().is_none());
    assert!(sigma.query(&x0[..4], 1).is_err());
    assert!(sigma.query(&[f64::NAN, 0.0, 0.0, 0.0, 0.0], 1).is_err());
    assert!(sigma.query(&x0, 0).is_err());
}

/// The neighbourhood share against a brute-force count over the dataset: every episode of
/// every pair whose x0 is among the k nearest, successful and satisfying the predicate,
/// over all of them; it never exceeds the argmax η.
#[test]
fn neighbourhood_share_counts_every_nearby_episode() {
    let space = state_space();
    let data = random_dataset(7, 150, 2);
    let sigma = SubGoalGenerator::new(data.clone(), &space).unwrap();
    let shape = data.shape();
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for _ in 0..30 {
        let x = random_state(&mut rng, &space);
        let k = 6;
        let near: Vec<&[f64]> = sigma
            .query(&x, k)
            .unwrap()
            .initial_states
            .iter()
            .map(|s| s.state)
            .collect();
        let (mut episodes, mut satisfied) = (0, 0);
        for pair in 0..data.pairs() {
            if !near.contains(&data.initial_state(pair)) {
                continue;
            }
            for e in 0..shape.effects_per_pair {
                episodes += 1;
                satisfied +=
                    usize::from(data.success(pair, e) && reachable(data.effect_state(pair, e)));
            }
        }
        let share = sigma
            .neighbourhood_share(&x, k, reachable)
            .unwrap()
            .unwrap();
        assert_eq!(episodes, k * 2 * shape.effects_per_pair);
        assert_eq!(share, satisfied as f64 / episodes as f64);
        if let Some(best) = sigma.most_optimistic(&x, k, reachable).unwrap() {
            assert!(share <= best.optimism);
        }
    }
}
