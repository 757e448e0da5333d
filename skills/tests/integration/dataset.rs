//! The sub-goal dataset: round trip, append, and corrupt or truncated columns.

use crate::common;

use common::scratch;
use orl_skills::{DatasetShape, DatasetWriter, EpisodeOutcome, SkillError, SubGoalDataset};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SHAPE: DatasetShape = DatasetShape {
    state_dim: 5,
    goal_dim: 2,
    effects_per_pair: 3,
};

fn random_pairs(writer: &mut DatasetWriter, rng: &mut ChaCha8Rng, pairs: usize) {
    for _ in 0..pairs {
        let x0: Vec<f64> = (0..5).map(|_| rng.random_range(-1.0..1.0)).collect();
        let xg: Vec<f64> = (0..2).map(|_| rng.random_range(-1.0..1.0)).collect();
        let effects: Vec<Vec<f64>> = (0..3)
            .map(|_| (0..5).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let episodes: Vec<EpisodeOutcome> = effects
            .iter()
            .map(|e| EpisodeOutcome {
                effect_state: e,
                success: rng.random_bool(0.5),
            })
            .collect();
        writer.append(&x0, &xg, &episodes).unwrap();
    }
}

fn written(test: &str, pairs: usize) -> (std::path::PathBuf, SubGoalDataset) {
    let dir = scratch(test).join("dataset");
    let mut writer = DatasetWriter::create(&dir, SHAPE).unwrap();
    random_pairs(&mut writer, &mut ChaCha8Rng::seed_from_u64(1), pairs);
    (dir.clone(), writer.finish().unwrap())
}

#[test]
fn round_trip_keeps_every_value() {
    let (dir, data) = written("round_trip", 40);
    let read = SubGoalDataset::read(&dir).unwrap();
    assert_eq!(read, data);
    assert_eq!((read.pairs(), read.records()), (40, 120));
    // Record access agrees with the columns.
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let first: Vec<f64> = (0..5).map(|_| rng.random_range(-1.0..1.0)).collect();
    assert_eq!(read.initial_state(0), first.as_slice());
}

#[test]
fn append_extends_and_create_refuses_an_existing_dataset() {
    let (dir, data) = written("append", 10);
    assert!(DatasetWriter::create(&dir, SHAPE).is_err());
    let mut writer = DatasetWriter::append_to(&dir).unwrap();
    random_pairs(&mut writer, &mut ChaCha8Rng::seed_from_u64(2), 5);
    writer.flush().unwrap();
    let read = SubGoalDataset::read(&dir).unwrap();
    assert_eq!(read.pairs(), 15);
    assert_eq!(read.sub_goal(9), data.sub_goal(9));
}

#[test]
fn wrong_records_are_refused() {
    let dir = scratch("wrong_records").join("dataset");
    let mut writer = DatasetWriter::create(&dir, SHAPE).unwrap();
    let e = [0.0; 5];
    let ok = EpisodeOutcome {
        effect_state: &e,
        success: true,
    };
    let err = writer.append(&[0.0; 5], &[0.0; 2], &[ok, ok]).unwrap_err();
    assert!(err.to_string().contains("2 episodes"), "{err}");
    let err = writer
        .append(&[0.0, f64::NAN, 0.0, 0.0, 0.0], &[0.0; 2], &[ok, ok, ok])
        .unwrap_err();
    assert!(err.to_string().contains("NaN"), "{err}");
    assert_eq!(writer.pairs(), 0);
}

fn dataset_error(dir: &std::path::Path) -> (String, String, String) {
    match SubGoalDataset::read(dir) {
        Err(SkillError::Dataset {
            file,
            location,
            message,
        }) => (
            file.file_name().unwrap().to_string_lossy().into_owned(),
            location,
            message,
        ),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_truncated_column_names_file_and_offset() {
    let (dir, _) = written("truncated", 20);
    let file = dir.join("effect_states.npy");
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&file, &bytes[..bytes.len() - 13]).unwrap();
    let (name, location, message) = dataset_error(&dir);
    assert_eq!(name, "effect_states.npy");
    assert_eq!(location, "data at byte offset 128");
    assert!(message.contains("truncated"), "{message}");
    assert!(
        message.contains(&format!("offset {}", bytes.len() - 13)),
        "{message}"
    );
}

#[test]
fn a_corrupt_header_names_the_header() {
    let (dir, _) = written("corrupt_header", 3);
    let file = dir.join("sub_goals.npy");
    let mut bytes = std::fs::read(&file).unwrap();
    bytes[20] = b'!';
    std::fs::write(&file, &bytes).unwrap();
    let (name, location, _) = dataset_error(&dir);
    assert_eq!(
        (name.as_str(), location.as_str()),
        ("sub_goals.npy", "header (bytes 0..128)")
    );
}

#[test]
fn a_non_finite_value_names_its_byte_offset() {
    let (dir, _) = written("nan", 3);
    let file = dir.join("initial_states.npy");
    let mut bytes = std::fs::read(&file).unwrap();
    let element = 7;
    let at = 128 + 8 * element;
    bytes[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    std::fs::write(&file, &bytes).unwrap();
    let (name, location, message) = dataset_error(&dir);
    assert_eq!(name, "initial_states.npy");
    assert_eq!(location, format!("data at byte offset {at}"));
    assert!(message.contains("element 7 is NaN"), "{message}");
}

#[test]
fn columns_that_disagree_with_the_header_are_refused() {
    let (dir, _) = written("disagree", 6);
    let (short, _) = written("disagree_short", 5);
    std::fs::copy(short.join("success.npy"), dir.join("success.npy")).unwrap();
    let (name, location, message) = dataset_error(&dir);
    assert_eq!(name, "success.npy");
    assert!(location.starts_with("header"), "{location}");
    assert!(
        message.contains("[5, 3]") && message.contains("[6, 3]"),
        "{message}"
    );

    // A column of the wrong dtype.
    std::fs::copy(dir.join("effect_states.npy"), dir.join("success.npy")).unwrap();
    let (_, _, message) = dataset_error(&dir);
    assert!(
        message.contains("descr") || message.contains("dimensions"),
        "{message}"
    );
}

#[test]
fn a_bad_header_file_names_line_and_field() {
    let (dir, _) = written("bad_header", 2);
    let file = dir.join("format.toml");
    let text = std::fs::read_to_string(&file).unwrap();
    std::fs::write(&file, text.replace("version = 1", "version = 9")).unwrap();
    match SubGoalDataset::read(&dir) {
        Err(SkillError::Manifest { line, field, .. }) => {
            assert_eq!(field, "version");
            assert_eq!(line, 2);
        }
        other => panic!("{other:?}"),
    }
}

/// NumPy reads the columns as documented (numpy comes from the fixtures' Python folder,
/// installed on first use).
#[test]
fn numpy_reads_the_columns() {
    let (dir, data) = written("numpy", 7);
    let env = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/make-fixtures");
    let out = std::process::Command::new(&env)
        .arg("--env-only")
        .output()
        .unwrap();
    if out.status.code() == Some(75) {
        orl_test_support::unavailable("numpy", "not installed and PyPI is unreachable");
        return;
    }
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let python_path = String::from_utf8(out.stdout).unwrap().trim().to_string();
    let script = r#"
import sys, numpy as np
d = sys.argv[1]
x0 = np.load(d + "/initial_states.npy"); xg = np.load(d + "/sub_goals.npy")
e = np.load(d + "/effect_states.npy"); s = np.load(d + "/success.npy")
assert x0.dtype == np.float64 and s.dtype == np.bool_
print(x0.shape, xg.shape, e.shape, s.shape)
print(repr(float(e[3, 2, 4])), int(s.sum()))
"#;
    let out = std::process::Command::new("python3")
        .env("PYTHONPATH", &python_path)
        .arg("-c")
        .arg(script)
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let successes = (0..7)
        .flat_map(|p| (0..3).map(move |e| (p, e)))
        .filter(|&(p, e)| data.success(p, e))
        .count();
    let expected = format!(
        "(7, 5) (7, 2) (7, 3, 5) (7, 3)\n{:?} {successes}\n",
        data.effect_state(3, 2)[4]
    );
    assert_eq!(String::from_utf8(out.stdout).unwrap(), expected);
}
