//! The real orl-camera binary against the real orl-sim, each a child process, in a namespace
//! of their own: frames come on orl/depth_frame with increasing sequences and the camera pose
//! of the arm at capture, and SIGTERM ends both with exit code 0.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use camera_server::{camera_pose, pose_message};
use messages::services::{DEPTH_FRAME, ROBOT_STATE};
use messages::{Ipc, Pose, RobotState};
use robot_model::{HOME, Panda};

fn scenario() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/pick-place.toml")
}

/// orl-sim: `$ORL_SIM_BIN` when set; else the one beside this test's profile folder when
/// present (`scripts/test-all` builds every binary first; ORL_TEST_REBUILD=1 refreshes it,
/// as for `system_tests`), else built here with the profile of this test (opt-level 2: the
/// simulated camera ray-casts every frame), so that it speaks the `messages` this test was
/// built with. A nested `cargo build -p sim_server` resolves features for that package
/// alone and so recompiled much of the dependency tree in every CI run.
fn orl_sim() -> PathBuf {
    if let Some(bin) = std::env::var_os("ORL_SIM_BIN") {
        return PathBuf::from(bin);
    }
    let present = profile_dir().join("orl-sim");
    if present.is_file() && std::env::var_os("ORL_TEST_REBUILD").is_none() {
        return present;
    }
    static BUILT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BUILT.get_or_init(build_orl_sim).clone()
}

/// `<target>/debug`: this test runs from its `deps` folder.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().and_then(Path::parent).unwrap().to_path_buf()
}

fn build_orl_sim() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let status = Command::new(env!("CARGO"))
        .args([
            "build",
            "-p",
            "sim_server",
            "--bin",
            "orl-sim",
            "--profile",
            "test",
        ])
        .current_dir(manifest)
        .stdout(Stdio::null())
        .status()
        .expect("running cargo build for orl-sim");
    assert!(
        status.success(),
        "cargo build -p sim_server --bin orl-sim failed"
    );
    let bin = profile_dir().join("orl-sim");
    assert!(bin.exists(), "orl-sim not found at {}", bin.display());
    bin
}

/// A child process, SIGTERMed (then killed) and its shared memory cleaned up on drop.
struct Process {
    name: &'static str,
    child: Option<Child>,
    log: PathBuf,
}

impl Process {
    /// Starts `program` and waits for `ready` in its log; `namespace` keeps the log apart
    /// from those of the tests running beside this one.
    fn spawn(
        name: &'static str,
        namespace: &str,
        program: &Path,
        args: &[&str],
        ready: &str,
    ) -> Self {
        iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
        let log = std::env::temp_dir().join(format!("{namespace}_{name}.log"));
        let child = Command::new(program)
            .args(args)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(File::create(&log).expect("creating a log"))
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        let mut p = Self {
            name,
            child: Some(child),
            log,
        };
        let start = Instant::now();
        while !p.log_text().contains(ready) {
            if let Some(status) = p.try_wait() {
                panic!("{name} exited with {status}:\n{}", p.log_text());
            }
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "{name} not ready within 30 s:\n{}",
                p.log_text()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        p
    }

    fn try_wait(&mut self) -> Option<ExitStatus> {
        self.child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits up to `timeout` for the process to exit by itself.
    fn wait_exit(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if let Some(status) = self.try_wait() {
                self.child = None;
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        None
    }

    fn terminate(&mut self) -> Option<ExitStatus> {
        let child = self.child.as_ref()?;
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let status = self.wait_exit(Duration::from_secs(10));
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
        status
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        self.terminate();
        if std::thread::panicking() {
            eprintln!("--- {} log ---\n{}", self.name, self.log_text());
        }
        let _ = std::fs::remove_file(&self.log);
        let _ = messages::ipc::cleanup_dead_nodes(iceoryx2::prelude::Config::global_config());
    }
}

fn namespace(test: &str) -> String {
    format!("orltest_camera_{test}_{}", std::process::id())
}

fn start_sim(namespace: &str) -> Process {
    let scenario = scenario();
    Process::spawn(
        "orl-sim",
        namespace,
        &orl_sim(),
        &[
            "--scenario",
            scenario.to_str().unwrap(),
            "--namespace",
            namespace,
        ],
        "serving",
    )
}

/// The machine running tests is shared with builds: silence and age limits get slack.
const SLACK: [&str; 4] = ["--silence-ms", "3000", "--max-frame-age-ms", "1000"];

fn start_camera(namespace: &str, extra: &[&str]) -> Process {
    let mut args = vec!["--namespace", namespace];
    args.extend(SLACK);
    args.extend(extra);
    Process::spawn(
        "orl-camera",
        namespace,
        Path::new(env!("CARGO_BIN_EXE_orl-camera")),
        &args,
        "ready",
    )
}

/// Receives `n` frames; checks their size and increasing sequences; returns their poses.
fn receive_frames(namespace: &str, n: usize) -> Vec<Pose> {
    let ipc = Ipc::builder("orl-camera-test")
        .namespace(namespace)
        .open()
        .unwrap();
    let frames = ipc.subscriber(&DEPTH_FRAME).unwrap();
    let mut poses = Vec::new();
    let mut last: Option<u64> = None;
    let start = Instant::now();
    while poses.len() < n {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "{} of {n} frames in 30 s",
            poses.len()
        );
        let Some(sample) = frames.wait_for_sample(Duration::from_millis(500)).unwrap() else {
            continue;
        };
        let f = sample.payload();
        assert!(
            last.is_none_or(|l| f.sequence > l),
            "sequence {} after {last:?}",
            f.sequence
        );
        last = Some(f.sequence);
        assert_eq!((f.width(), f.height()), (848, 480));
        let seen = f.pixels().iter().filter(|&&d| d != 0).count();
        assert!(seen > f.pixels().len() / 2, "only {seen} pixels with depth");
        assert!(f.camera_pose.is_valid(1e-9), "{:?}", f.camera_pose);
        poses.push(f.camera_pose);
    }
    poses
}

fn assert_pose_near(got: &Pose, want: &Pose, tolerance: f64) {
    let dp = (0..3)
        .map(|i| (got.position[i] - want.position[i]).abs())
        .fold(0.0, f64::max);
    let dot: f64 = (0..4)
        .map(|i| got.orientation_xyzw[i] * want.orientation_xyzw[i])
        .sum();
    assert!(
        dp < tolerance && dot.abs() > 1.0 - tolerance,
        "{got:?} vs {want:?}"
    );
}

fn mount() -> nalgebra::Isometry3<f64> {
    scenario::Scenario::load(scenario())
        .unwrap()
        .camera
        .mount
        .isometry()
}

#[test]
fn frames_from_orl_sim_are_republished_with_the_simulator_pose() {
    let ns = namespace("sim_pose");
    let mut sim = start_sim(&ns);
    let mut camera = start_camera(&ns, &[]);
    let poses = receive_frames(&ns, 10);
    // The arm rests at home: the simulator's camera is where FK and the mount put it.
    let want = pose_message(&camera_pose(&Panda::new(), &HOME, &mount()));
    for p in &poses {
        assert_pose_near(p, &want, 1e-9);
    }
    let status = camera.terminate().expect("orl-camera stops on SIGTERM");
    assert!(
        status.success(),
        "orl-camera: {status}\n{}",
        camera.log_text()
    );
    let status = sim.terminate().expect("orl-sim stops on SIGTERM");
    assert!(status.success(), "orl-sim: {status}");
}

#[test]
fn measured_poses_come_from_the_arm_state_nearest_each_capture() {
    let ns = namespace("measured_pose");
    let mut sim = start_sim(&ns);
    // The executive's part: arm states at 1 kHz, here with joint 1 turned away from where the
    // simulated arm is, so a frame posed by the simulator would show.
    let mut q = HOME;
    q[0] = 0.5;
    let stop = Arc::new(AtomicBool::new(false));
    let states = {
        let (stop, ns) = (Arc::clone(&stop), ns.clone());
        std::thread::spawn(move || {
            let ipc = Ipc::builder("orl-camera-test-states")
                .namespace(&ns)
                .open()
                .unwrap();
            let publisher = ipc.publisher(&ROBOT_STATE).unwrap();
            let mut sequence = 0;
            while !stop.load(Ordering::Relaxed) {
                sequence += 1;
                let state = RobotState {
                    time_ns: messages::clock::monotonic_ns(),
                    sequence,
                    q,
                    ..Default::default()
                };
                publisher.send_copy(state).unwrap();
                std::thread::sleep(Duration::from_millis(1));
            }
        })
    };
    let scenario = scenario();
    let mut camera = start_camera(
        &ns,
        &[
            "--pose-source",
            "measured",
            "--scenario",
            scenario.to_str().unwrap(),
        ],
    );
    let poses = receive_frames(&ns, 5);
    let want = pose_message(&camera_pose(&Panda::new(), &q, &mount()));
    for p in &poses {
        assert_pose_near(p, &want, 1e-9);
    }
    // The simulator goes away: the camera falls silent, which is an error.
    sim.terminate();
    let status = camera
        .wait_exit(Duration::from_secs(15))
        .expect("orl-camera exits when its camera falls silent");
    assert_eq!(status.code(), Some(1), "{}", camera.log_text());
    let log = camera.log_text();
    assert!(log.contains("camera silent"), "{log}");
    stop.store(true, Ordering::Relaxed);
    states.join().unwrap();
}

#[test]
fn a_missing_simulator_or_backend_is_a_clear_error() {
    let ns = namespace("errors");
    let camera = Path::new(env!("CARGO_BIN_EXE_orl-camera"));
    let run = |args: &[&str]| {
        let out = Command::new(camera)
            .args(["--namespace", &ns])
            .args(args)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, log) = run(&["--connect-timeout", "1"]);
    assert_eq!(code, Some(1), "{log}");
    assert!(log.contains("no depth frame from orl-sim"), "{log}");
    let (code, log) = run(&[
        "--backend",
        "hardware",
        "--scenario",
        scenario().to_str().unwrap(),
    ]);
    assert_eq!(code, Some(2), "{log}");
    assert!(log.contains("built without the RealSense backend"), "{log}");
    let (code, log) = run(&["--fps", "5"]);
    assert_eq!(code, Some(2), "{log}");
    assert!(log.contains("misses the 100 ms deadline"), "{log}");
    let _ = messages::ipc::cleanup_dead_nodes(iceoryx2::prelude::Config::global_config());
}
