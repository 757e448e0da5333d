//! What the tests of every orl crate share, so that it lives once: the stack's binaries built
//! on demand ([`binaries`]), child processes with their logs and a clean stop on drop
//! ([`ChildProcess`]), namespaces no other test uses and the clean-up of what a killed process
//! leaves in shared memory ([`namespace`], [`clean_up`]), scratch folders ([`scratch`]), the
//! ONNX Runtime ([`onnxruntime`]), and the rule for tests that cannot run here
//! ([`unavailable`]): they fail, unless the run says explicitly that skipping is allowed.
//!
//! A dev-dependency only. It must never depend on an orl crate other than `orl-messages` (the
//! IPC clean-up), so that any crate's tests can use it without a cycle.

mod child;
mod process_table;

pub use child::ChildProcess;
pub use process_table::{clean_up, processes_in, wait_gone};

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};

/// Set to 1 to let tests whose requirements cannot be had here (PyPI unreachable, no
/// network namespaces) skip instead of failing. CI never sets it.
pub const ALLOW_SKIP: &str = "ORL_TEST_ALLOW_SKIP";

/// A test that cannot run here: panics naming `what` and `why`, unless [`ALLOW_SKIP`] is 1,
/// in which case it prints `SKIPPED` with the reason and returns (the caller then returns).
pub fn unavailable(what: &str, why: &str) {
    if std::env::var(ALLOW_SKIP).is_ok_and(|v| v == "1") {
        eprintln!("SKIPPED ({ALLOW_SKIP}=1): {what}: {why}");
        return;
    }
    panic!("{what} cannot run here: {why} (set {ALLOW_SKIP}=1 to skip it on purpose)");
}

/// The workspace's root folder (this crate lies in `<root>/tests/support`).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("tests/support lies two levels below the workspace root")
        .to_path_buf()
}

/// A shipped scenario file, by name (`pick-place`, `serving`, ...).
pub fn scenario(name: &str) -> PathBuf {
    workspace_root().join(format!("scenarios/{name}.toml"))
}

/// The folder that holds the test's sibling binaries: `<target>/<profile>`, the test
/// executable being `<target>/<profile>/deps/<test>-<hash>`.
pub fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent()
        .and_then(Path::parent)
        .expect("the test executable lies in <target>/<profile>/deps")
        .to_path_buf()
}

/// Builds those of `bins` (package, binary) that are missing (all of them with
/// `ORL_TEST_REBUILD` set) with the profile of this test, at most once per test binary;
/// returns the folder holding them. Panics with cargo's output when the build fails.
///
/// Present binaries are taken as they are: `scripts/test-all` builds every binary first, and
/// a nested cargo would queue behind every other build on the machine.
pub fn binaries(bins: &[(&str, &str)]) -> &'static Path {
    static BUILT: Mutex<Vec<String>> = Mutex::new(Vec::new());
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    let dir = DIR.get_or_init(profile_dir);
    let mut built = BUILT.lock().unwrap_or_else(|e| e.into_inner());
    let rebuild = std::env::var_os("ORL_TEST_REBUILD").is_some();
    let missing: Vec<&(&str, &str)> = bins
        .iter()
        .filter(|(_, bin)| !built.iter().any(|b| b == bin))
        .filter(|(_, bin)| rebuild || !dir.join(bin).is_file())
        .collect();
    if missing.is_empty() {
        return dir;
    }
    let target = dir.parent().expect("<target>/<profile>");
    // target/debug holds both the dev and the test profile; tests run at the test profile's
    // opt-level, so the processes do too.
    let profile = match dir.file_name().and_then(|n| n.to_str()) {
        Some("debug") => "test",
        Some(other) => other,
        None => panic!("{} has no profile name", dir.display()),
    };
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut command = Command::new(&cargo);
    command
        .current_dir(workspace_root())
        .env("CARGO_TARGET_DIR", target)
        .args(["build", "--profile", profile]);
    for (package, bin) in &missing {
        command.args(["-p", package, "--bin", bin]);
    }
    let output = command
        .output()
        .unwrap_or_else(|e| panic!("running {cargo}: {e}"));
    assert!(
        output.status.success(),
        "building {missing:?} failed ({}):\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    for (_, bin) in missing {
        assert!(
            dir.join(bin).is_file(),
            "{bin} was not built into {}",
            dir.display()
        );
        built.push(bin.to_string());
    }
    dir
}

/// A namespace no other test (or test run) uses.
pub fn namespace(test: &str) -> String {
    format!("orltest_{test}_{}", std::process::id())
}

/// Nanoseconds since the epoch: tells apart files of one process's successive children.
pub fn unique() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos())
}

/// A fresh, empty folder for one test under `root` (cargo's `CARGO_TARGET_TMPDIR` of the
/// calling crate). Folders an earlier run left, whose process has exited, are removed.
pub fn scratch(root: &Path, test: &str) -> PathBuf {
    let prefix = format!("orl-{test}-");
    for entry in std::fs::read_dir(root).into_iter().flatten().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let stale = name
            .strip_prefix(&prefix)
            .and_then(|pid| pid.parse::<u32>().ok())
            .is_some_and(|pid| !Path::new(&format!("/proc/{pid}")).exists());
        if stale {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
    let dir = root.join(format!("{prefix}{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Makes the ONNX Runtime available to this process: unless `ORT_DYLIB_PATH` is set, runs
/// `scripts/onnxruntime` (idempotent, milliseconds once installed). True when the runtime
/// can be loaded; false only when PyPI cannot be reached and [`ALLOW_SKIP`] lets the test
/// skip. Any other failure panics.
pub fn onnxruntime() -> bool {
    if std::env::var_os("ORT_DYLIB_PATH").is_some() {
        return true;
    }
    let script = workspace_root().join("scripts/onnxruntime");
    let out = Command::new(&script)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", script.display()));
    // 75 (EX_TEMPFAIL): the wheel is not installed and PyPI is unreachable.
    if out.status.code() == Some(75) {
        unavailable(
            "ONNX Runtime",
            &format!(
                "not installed and PyPI is unreachable ({})",
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        );
        return false;
    }
    assert!(
        out.status.success(),
        "{} failed: {}",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    true
}

/// Scenario `name` drawn with `seed`, the objects named moved to `[x, y, z, yaw]` (z snapped
/// to the top of the table under them).
pub fn scene_at(name: &str, seed: u64, poses: &[(&str, [f64; 4])]) -> orl_scenario::SceneInstance {
    let mut scene = orl_scenario::Scenario::load(scenario(name))
        .unwrap()
        .instantiate(seed)
        .unwrap();
    for (name, [x, y, z, yaw]) in poses {
        let shape = scene.object(name).unwrap().shape;
        let centre = nalgebra::Vector3::new(*x, *y, *z);
        let (table, top) = scene
            .table_under(&centre, &shape)
            .map(|(t, _)| (t.name.clone(), t.top_z()))
            .unwrap_or_else(|| panic!("{name} at {centre:?} is over no table"));
        let o = scene.objects.iter_mut().find(|o| o.name == *name).unwrap();
        o.support = table;
        o.pose = nalgebra::Isometry3::new(
            nalgebra::Vector3::new(*x, *y, top + shape.half_height()),
            nalgebra::Vector3::z() * *yaw,
        );
    }
    scene
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_workspace_root_holds_the_scenarios() {
        assert!(scenario("pick-place").is_file());
        assert!(workspace_root().join("Cargo.toml").is_file());
    }

    #[test]
    fn a_test_that_cannot_run_fails_unless_skipping_is_allowed() {
        if std::env::var_os(ALLOW_SKIP).is_none() {
            let outcome = std::panic::catch_unwind(|| unavailable("a test", "no reason"));
            assert!(
                outcome.is_err(),
                "unavailable() returned without {ALLOW_SKIP}"
            );
        }
    }

    #[test]
    fn a_scratch_folder_is_fresh() {
        let root = std::env::temp_dir();
        let dir = scratch(&root, "support-self-test");
        std::fs::write(dir.join("x"), "1").unwrap();
        let again = scratch(&root, "support-self-test");
        assert_eq!(dir, again);
        assert!(!again.join("x").exists());
        std::fs::remove_dir_all(again).unwrap();
    }
}
