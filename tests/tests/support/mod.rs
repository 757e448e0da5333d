//! Whole runs through the real processes: the stack's binaries built on demand, an `orl run`
//! child per run with its log in a file, a monitor of orl-sim's arm state beside it, and the
//! run's processes and dead iceoryx2 nodes cleaned up on drop (also when the test panics).

#![allow(dead_code)]

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use drivers::sim_client::protocol::{SIM_ROBOT_STATE, SIM_STATUS};
use messages::Ipc;
use robot_model::limits::JointLimits;

/// Every binary a run with `--backend sim` starts, by package.
pub const STACK: [(&str, &str); 6] = [
    ("orl", "orl"),
    ("sim_server", "orl-sim"),
    ("executive", "orl-executive"),
    ("camera_server", "orl-camera"),
    ("perception_server", "orl-perception"),
    ("planner_server", "orl-planner"),
];

pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ lies in the workspace")
        .to_path_buf()
}

/// Whole runs use most of the machine: one at a time per test binary.
pub fn exclusive() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// The folder that holds this test's binaries' siblings: <target>/<profile>, this executable
/// being <target>/<profile>/deps/<test>-<hash>.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent()
        .and_then(Path::parent)
        .expect("the test executable lies in <target>/<profile>/deps")
        .to_path_buf()
}

/// The stack's binaries, built when missing (cargo builds only the package under test's own
/// binaries); returns the folder holding them.
pub fn stack_binaries() -> &'static Path {
    binaries(&STACK)
}

/// Builds those of `bins` (package, binary) that are missing (all with ORL_TEST_REBUILD set)
/// with the profile of this test, at most once per test binary; returns the folder holding
/// them. Panics with cargo's output when the build fails.
pub fn binaries(bins: &[(&str, &str)]) -> &'static Path {
    static BUILT: Mutex<Vec<String>> = Mutex::new(Vec::new());
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    let dir = DIR.get_or_init(profile_dir);
    let mut built = BUILT.lock().unwrap_or_else(|e| e.into_inner());
    // Present binaries are taken as they are: a nested cargo would queue behind every other
    // build on the machine (`cargo build --bins -p ...` or ORL_TEST_REBUILD=1 refreshes them).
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

fn unique() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos())
}

/// Pids of live processes whose command line names `namespace` (the run's children pass it
/// with --namespace), the caller excluded.
pub fn processes_in(namespace: &str) -> Vec<(u32, String)> {
    let me = std::process::id();
    let mut found = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return found;
    };
    for entry in entries.flatten() {
        let Some(pid) = entry
            .file_name()
            .to_str()
            .and_then(|s| s.parse::<u32>().ok())
        else {
            continue;
        };
        if pid == me {
            continue;
        }
        let Ok(raw) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = raw
            .split(|&b| b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        let zombie = std::fs::read_to_string(entry.path().join("stat"))
            .map(|s| {
                s.rsplit(')')
                    .next()
                    .unwrap_or("")
                    .trim_start()
                    .starts_with('Z')
            })
            .unwrap_or(true);
        if !zombie && args.iter().any(|a| a == namespace) {
            found.push((pid, args.join(" ")));
        }
    }
    found
}

/// Waits up to `timeout` for every process of `namespace` to be gone; returns what is left.
pub fn wait_gone(namespace: &str, timeout: Duration) -> Vec<(u32, String)> {
    let start = Instant::now();
    loop {
        let left = processes_in(namespace);
        if left.is_empty() || start.elapsed() > timeout {
            return left;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// SIGKILLs whatever of `namespace` is left, then removes the resources of dead iceoryx2
/// nodes (what a process killed with -9 leaves in /dev/shm).
pub fn clean_up(namespace: &str) {
    for (pid, _) in processes_in(namespace) {
        // SAFETY: kill(2) on a process of this test's own run (it names the namespace).
        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    }
    wait_gone(namespace, Duration::from_secs(5));
    let _ = messages::ipc::cleanup_dead_nodes(iceoryx2::config::Config::global_config());
}

/// One `orl run` child.
pub struct OrlRun {
    child: Option<Child>,
    log: PathBuf,
    pub namespace: String,
}

impl OrlRun {
    /// Starts `orl run <args>` in `namespace` from the workspace root, the whole stack built.
    pub fn start(namespace: &str, args: &[&str]) -> Self {
        stack_binaries();
        Self::start_built(namespace, args)
    }

    /// Starts `orl run <args>` when the binaries its graph needs are built.
    pub fn start_built(namespace: &str, args: &[&str]) -> Self {
        let bin = binaries(&[("orl", "orl")]).join("orl");
        let log = std::env::temp_dir().join(format!("{namespace}_{}.log", unique()));
        let out = File::create(&log).expect("creating the run log");
        let child = Command::new(bin)
            .current_dir(workspace_root())
            .arg("run")
            .args(args)
            .args(["--namespace", namespace])
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(out.try_clone().expect("log handle"))
            .stderr(out)
            .spawn()
            .expect("starting orl run");
        OrlRun {
            child: Some(child),
            log,
            namespace: namespace.to_owned(),
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits until the log contains `pattern`; panics (with the log) after `timeout` or when
    /// the run ends first.
    pub fn wait_for_log(&mut self, pattern: &str, timeout: Duration) {
        let start = Instant::now();
        while !self.log().contains(pattern) {
            if let Some(status) = self
                .child
                .as_mut()
                .and_then(|c| c.try_wait().ok().flatten())
            {
                panic!(
                    "orl run ended ({status}) before logging {pattern:?}:\n{}",
                    self.log()
                );
            }
            assert!(
                start.elapsed() < timeout,
                "orl run did not log {pattern:?} within {timeout:?}:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The pid the launcher logged for `process` at its latest start.
    pub fn child_pid(&self, process: &str) -> Option<u32> {
        let marker = format!("started {process} (pid ");
        let log = self.log();
        let at = log.rfind(&marker)? + marker.len();
        log[at..]
            .split(|c: char| !c.is_ascii_digit())
            .next()?
            .parse()
            .ok()
    }

    /// Waits for the exit; panics (with the log) after `timeout`.
    pub fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let start = Instant::now();
        let child = self.child.as_mut().expect("still running");
        loop {
            if let Some(status) = child.try_wait().expect("waiting for orl run") {
                return status;
            }
            if start.elapsed() > timeout {
                let _ = child.kill();
                let _ = child.wait();
                panic!("orl run did not end within {timeout:?}:\n{}", self.log());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn signal(&self, signal: i32) {
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(self.pid() as i32, signal) };
    }
}

impl Drop for OrlRun {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take()
            && child.try_wait().ok().flatten().is_none()
        {
            // SAFETY: kill(2) on our own child; SIGCONT in case a test stopped it.
            unsafe {
                libc::kill(child.id() as i32, libc::SIGCONT);
                libc::kill(child.id() as i32, libc::SIGTERM);
            }
            let start = Instant::now();
            while child.try_wait().ok().flatten().is_none()
                && start.elapsed() < Duration::from_secs(15)
            {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
        clean_up(&self.namespace);
        if std::thread::panicking() {
            eprintln!("--- orl run log ---\n{}", self.log());
        }
        let _ = std::fs::remove_file(&self.log);
    }
}

/// What the monitor saw of orl-sim's arm.
#[derive(Debug, Clone, Default)]
pub struct ArmRecord {
    pub samples: u64,
    /// Highest |dq| / velocity limit over all joints and samples.
    pub peak_speed_ratio: f64,
    /// First sample outside a position limit: (joint from 1, q).
    pub position_violation: Option<(usize, f64)>,
    /// First reflex orl-sim reported.
    pub reflex: Option<String>,
    /// Highest |dq| of the newest sample, and when it arrived.
    pub last_speed: f64,
    pub last_sample_at: Option<Instant>,
    /// When |dq| last exceeded the rest threshold.
    pub last_moving_at: Option<Instant>,
}

/// Below this every joint counts as at rest, rad/s.
pub const REST_SPEED: f64 = 1e-3;

/// A node of the test in the run's namespace that records every state and status of orl-sim.
pub struct ArmMonitor {
    record: Arc<Mutex<ArmRecord>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl ArmMonitor {
    pub fn start(namespace: &str) -> Self {
        let record = Arc::new(Mutex::new(ArmRecord::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (r, s, ns) = (Arc::clone(&record), Arc::clone(&stop), namespace.to_owned());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
            let ipc = Ipc::builder("orltest-arm-monitor")
                .namespace(&ns)
                .open()
                .expect("monitor node");
            let states = ipc.subscriber(&SIM_ROBOT_STATE).expect("state subscriber");
            let status = ipc.subscriber(&SIM_STATUS).expect("status subscriber");
            let _ = ready_tx.send(());
            let limits = JointLimits::panda();
            while !s.load(Ordering::Relaxed) {
                while let Ok(Some(st)) = status.receive() {
                    if st.reflex.active {
                        let mut rec = r.lock().unwrap();
                        rec.reflex.get_or_insert_with(|| st.reflex.to_string());
                    }
                }
                while let Ok(Some(state)) = states.receive() {
                    let mut rec = r.lock().unwrap();
                    rec.samples += 1;
                    let now = Instant::now();
                    let mut speed: f64 = 0.0;
                    for j in 0..7 {
                        speed = speed.max(state.dq[j].abs());
                        rec.peak_speed_ratio = rec
                            .peak_speed_ratio
                            .max(state.dq[j].abs() / limits.velocity[j]);
                        let q = state.q[j];
                        if rec.position_violation.is_none()
                            && (q < limits.position_min[j] || q > limits.position_max[j])
                        {
                            rec.position_violation = Some((j + 1, q));
                        }
                    }
                    rec.last_speed = speed;
                    rec.last_sample_at = Some(now);
                    if speed > REST_SPEED {
                        rec.last_moving_at = Some(now);
                    }
                }
                std::thread::sleep(Duration::from_micros(500));
            }
        });
        ready_rx
            .recv_timeout(Duration::from_secs(10))
            .expect("the monitor opened its ports");
        ArmMonitor {
            record,
            stop,
            thread: Some(thread),
        }
    }

    pub fn record(&self) -> ArmRecord {
        self.record.lock().unwrap().clone()
    }

    /// Waits until the arm moves faster than `speed` rad/s; false after `timeout`.
    pub fn wait_moving(&self, speed: f64, timeout: Duration) -> bool {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if self.record().last_speed > speed {
                return true;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        false
    }

    /// Waits until the newest state shows every joint at rest; returns how long that took.
    pub fn wait_rest(&self, timeout: Duration) -> Option<Duration> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            let rec = self.record();
            if rec.last_speed <= REST_SPEED && rec.samples > 0 {
                return Some(start.elapsed());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        None
    }
}

impl Drop for ArmMonitor {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
