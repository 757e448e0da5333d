//! The sphere model: coverage, the checked pairs, and self-collision of known
//! configurations.

use orl_robot_model::{HOME, JointVector, LinkId, Panda, SphereModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_q(panda: &Panda, rng: &mut ChaCha8Rng) -> JointVector {
    let j = &panda.limits().joints;
    std::array::from_fn(|i| rng.random_range(j.position_min[i]..=j.position_max[i]))
}

#[test]
fn every_body_has_spheres_and_the_count_is_about_sixty() {
    let model = SphereModel::panda();
    assert_eq!(model.spheres.len(), 56);
    for link in LinkId::ALL {
        assert!(
            model.spheres.iter().any(|s| s.link == link),
            "{link:?} has no sphere"
        );
    }
    for s in &model.spheres {
        assert!(s.radius > 0.005 && s.radius <= 0.08, "{s:?}");
        assert!(s.center.norm() < 0.3, "{s:?} far from its link frame");
    }
}

#[test]
fn checked_pairs_are_not_neighbours_and_not_repeated() {
    let model = SphereModel::panda();
    let neighbours = |a: LinkId, b: LinkId| {
        let (i, j) = (a.index().min(b.index()), a.index().max(b.index()));
        j == i + 1 && j <= LinkId::Hand.index() || (i == LinkId::Hand.index() && j > i)
    };
    for (k, &(a, b)) in model.self_collision_pairs.iter().enumerate() {
        assert_ne!(a, b);
        assert!(!neighbours(a, b), "{a:?}-{b:?} are neighbours");
        assert!(
            !model.self_collision_pairs[k + 1..]
                .iter()
                .any(|&p| p == (a, b) || p == (b, a))
        );
    }
}

#[test]
fn home_is_free_for_every_finger_opening() {
    let panda = Panda::new();
    for finger in [0.0, 0.02, 0.04] {
        assert!(
            !panda.in_self_collision(&HOME, finger),
            "home with fingers at {finger}"
        );
    }
    let model = panda.sphere_model();
    let world = model.world_spheres(&panda.link_poses(&HOME), 0.02, &panda);
    let clearance = model.self_clearance(&world);
    assert!(clearance > 0.02, "home clearance {clearance}");
}

#[test]
fn hand_folded_into_link_one_collides() {
    // Shoulder leaning back, elbow folded to its limit and the wrist bent forward: the TCP
    // ends at (0, 0, 0.33), on the shoulder axis just above link 1.
    let panda = Panda::new();
    let q = [0.0, -1.6, 0.0, -3.0, 0.0, 0.8, 0.0];
    let tcp = panda.tcp_pose(&q).translation.vector;
    assert!(
        tcp.xy().norm() < 0.01 && (tcp.z - 0.33).abs() < 0.01,
        "tcp at {tcp:?}"
    );
    assert!(panda.in_self_collision(&q, 0.02));
    let model = panda.sphere_model();
    let pairs = model.colliding_pairs(&model.world_spheres(&panda.link_poses(&q), 0.02, &panda));
    assert!(pairs.contains(&(LinkId::Link1, LinkId::Hand)), "{pairs:?}");
}

#[test]
fn random_configurations_mostly_free_and_spheres_move_rigidly() {
    let panda = Panda::new();
    let model = panda.sphere_model();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let trials = 20_000;
    let mut colliding = 0;
    let mut buffer = Vec::new();
    for _ in 0..trials {
        let q = random_q(&panda, &mut rng);
        let finger = rng.random_range(0.0..=0.04);
        let poses = panda.link_poses(&q);
        model.world_spheres_into(&poses, finger, &panda, &mut buffer);
        assert_eq!(buffer.len(), model.spheres.len());
        let hit = model.spheres_in_self_collision(&buffer);
        assert_eq!(hit, model.self_clearance(&buffer) < 0.0);
        assert_eq!(hit, !model.colliding_pairs(&buffer).is_empty());
        colliding += usize::from(hit);
        // Each sphere keeps its distance from its body's origin.
        for (s, w) in model.spheres.iter().zip(&buffer) {
            let frame = match s.link {
                LinkId::LeftFinger => panda.finger_poses(poses.hand(), finger)[0],
                LinkId::RightFinger => panda.finger_poses(poses.hand(), finger)[1],
                link => *poses.get(link).unwrap(),
            };
            let d = (w.center - frame.translation.vector).norm();
            assert!((d - s.center.norm()).abs() < 1e-12);
        }
    }
    let rate = colliding as f64 / trials as f64;
    // Uniform samples over the joint box fold the arm onto itself now and then, not usually.
    assert!((0.01..0.2).contains(&rate), "self-collision rate {rate}");
}
