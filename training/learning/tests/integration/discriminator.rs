//! The discriminators learn separable problems on a held-out split.

use orl_skill_envs::BoxSpace;
use orl_training::{
    CnnDiscriminator, DiscriminatorConfig, DiscriminatorNet, LabelledSet, MlpDiscriminator,
    train_discriminator,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn mlp_discriminator_separates_a_half_plane() {
    // Retrieve-like states: success iff the object lies within 0.9 m and the bar is left of it.
    let space = BoxSpace::vector(&[
        (0.0, 1.2),
        (-1.2, 1.2),
        (-0.5, 1.2),
        (-1.2, 1.2),
        (-3.2, 3.2),
    ]);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut inputs = Vec::new();
    let mut labels = Vec::new();
    for _ in 0..1000 {
        let x: Vec<f32> = space
            .low
            .iter()
            .zip(&space.high)
            .map(|(lo, hi)| rng.random_range(*lo..*hi))
            .collect();
        labels.push(x[0] + 0.5 * x[1] < 0.6 + 0.3 * x[2]);
        inputs.extend(x);
    }
    let data = LabelledSet {
        inputs,
        labels,
        input_len: 5,
    };
    let config = DiscriminatorConfig {
        epochs: 60,
        learning_rate: 3e-3,
        ..DiscriminatorConfig::default()
    };
    let (model, report) =
        train_discriminator(MlpDiscriminator::new(&space, 1), &data, &config).unwrap();
    let acc = report.final_validation_accuracy();
    eprintln!(
        "MLP: validation accuracy {acc:.3} on {} held out, train {:.3}, loss {:.3} -> {:.3}",
        report.validation_examples,
        report.train_accuracy,
        report.train_loss[0],
        report.train_loss.last().unwrap()
    );
    assert_eq!(report.validation_examples, 200);
    assert!(acc > 0.95, "validation accuracy {acc}");
    assert!(report.validation_loss.last().unwrap() < &report.validation_loss[0]);
    let p = model.probabilities(&[0.1, 0.0, 0.5, 0.0, 0.0, 1.1, 0.5, -0.4, 0.0, 0.0]);
    assert!(p[0] > 0.5 && p[1] < 0.5, "{p:?}");
    let png = std::env::temp_dir().join(format!("orl-disc-loss-{}.png", std::process::id()));
    report.plot(&png).unwrap();
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    let _ = std::fs::remove_file(png);
}

#[test]
fn cnn_discriminator_separates_images() {
    // 48 x 64 label images (0 below the edge, 1 table, 2 object): success iff the object
    // overhangs the table edge, i.e. some object pixel lies in the "below" region.
    let (h, w) = (48usize, 64usize);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let mut inputs = Vec::new();
    let mut labels = Vec::new();
    for _ in 0..400 {
        let edge = rng.random_range(40..56usize);
        let r = rng.random_range(6..10usize);
        let overhang = rng.random_bool(0.5);
        let cx = if overhang {
            edge + rng.random_range(1..r - 1)
        } else {
            edge - r - rng.random_range(1..6)
        };
        let cy = rng.random_range(12..36usize);
        for y in 0..h {
            for x in 0..w {
                let inside =
                    (x as i64 - cx as i64).pow(2) + (y as i64 - cy as i64).pow(2) <= (r * r) as i64;
                inputs.push(if inside {
                    2.0
                } else if x < edge {
                    1.0
                } else {
                    0.0
                });
            }
        }
        labels.push(overhang);
    }
    let data = LabelledSet {
        inputs,
        labels,
        input_len: h * w,
    };
    let config = DiscriminatorConfig {
        epochs: 8,
        batch_size: 32,
        ..DiscriminatorConfig::default()
    };
    let (_, report) =
        train_discriminator(CnnDiscriminator::new(h, w, 2).unwrap(), &data, &config).unwrap();
    let acc = report.final_validation_accuracy();
    eprintln!(
        "CNN: validation accuracy {acc:.3}, losses {:?}",
        report.train_loss
    );
    assert!(acc > 0.95, "validation accuracy {acc}");
}

#[test]
fn bad_data_is_refused() {
    let space = BoxSpace::uniform(vec![2], -1.0, 1.0);
    let data = LabelledSet {
        inputs: vec![0.0, f32::NAN, 1.0, 1.0],
        labels: vec![true, false],
        input_len: 2,
    };
    let err = train_discriminator(
        MlpDiscriminator::new(&space, 0),
        &data,
        &DiscriminatorConfig::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("row 0 element 1"), "{err}");
    assert!(CnnDiscriminator::new(8, 64, 0).is_err());
}
