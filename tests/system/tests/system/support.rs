//! Whole runs through the real processes: the stack's binaries built on demand, an `orl run`
//! child per run with its log in a file, a monitor of orl-sim's arm state beside it, and the
//! run's processes and dead iceoryx2 nodes cleaned up on drop (also when the test panics).

#![allow(dead_code)]

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use orl_drivers::sim_client::protocol::{SIM_ROBOT_STATE, SIM_STATUS};
use orl_messages::Ipc;
use orl_robot_model::limits::JointLimits;
pub use orl_test_support::{binaries, clean_up, namespace, unique, wait_gone, workspace_root};

/// Every binary a run with `--backend sim` starts, by package.
pub const STACK: [(&str, &str); 6] = [
    ("orl", "orl"),
    ("orl-sim-server", "orl-sim"),
    ("orl-executive", "orl-executive"),
    ("orl-capture", "orl-camera"),
    ("orl-perception-server", "orl-perception"),
    ("orl-planner-server", "orl-planner"),
];

/// How many whole runs may go at once: `ORL_SYSTEM_TEST_LANES`, 2 unless set. One run takes
/// about one of this machine's two cores (orl-sim half of one, perception a fifth, the
/// executive a tenth); two side by side met their goals with no more ticks lost than one
/// alone, and halve the suite's wall time, which is the arm's motion at the executive's speed
/// scale, not computation.
pub fn lanes() -> usize {
    match std::env::var("ORL_SYSTEM_TEST_LANES") {
        Ok(v) => v
            .parse()
            .ok()
            .filter(|&n: &usize| n > 0)
            .unwrap_or_else(|| panic!("ORL_SYSTEM_TEST_LANES={v:?}: expected a count above 0")),
        Err(_) => 2,
    }
}

/// Lanes held by one test until dropped.
pub struct Lane(&'static (Mutex<usize>, Condvar), usize);

impl Drop for Lane {
    fn drop(&mut self) {
        let (free, freed) = self.0;
        *free.lock().unwrap_or_else(|e| e.into_inner()) += self.1;
        freed.notify_all();
    }
}

/// Waits for one of the [`lanes`]: each test of this binary holds one for its whole length,
/// so no more runs than that share the machine.
pub fn lane() -> Lane {
    lanes_held(1)
}

/// Waits for every lane: for a run that must have the machine to itself (one that records
/// every 1 kHz topic: beside another whole run on 2 cores its writer fell behind and
/// dropped 1,595 robot states).
pub fn whole_machine() -> Lane {
    lanes_held(lanes())
}

fn lanes_held(n: usize) -> Lane {
    static LANES: OnceLock<(Mutex<usize>, Condvar)> = OnceLock::new();
    let lanes = LANES.get_or_init(|| (Mutex::new(lanes()), Condvar::new()));
    let (free, freed) = lanes;
    let mut free = free.lock().unwrap_or_else(|e| e.into_inner());
    while *free < n {
        free = freed.wait(free).unwrap_or_else(|e| e.into_inner());
    }
    *free -= n;
    Lane(lanes, n)
}

/// The stack's binaries, built when missing (cargo builds only the package under test's own
/// binaries); returns the folder holding them.
pub fn stack_binaries() -> &'static Path {
    binaries(&STACK)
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

    /// [`Self::start`] with `--report` to a scratch file, whose path comes back for
    /// [`take_report`].
    pub fn start_with_report(namespace: &str, args: &[&str]) -> (Self, PathBuf) {
        let report = std::env::temp_dir().join(format!("{namespace}-report.json"));
        let report_arg = report.display().to_string();
        let mut args = args.to_vec();
        args.extend(["--report", &report_arg]);
        (Self::start(namespace, &args), report)
    }

    /// Starts `orl run <args>` when the binaries its graph needs are built.
    pub fn start_built(namespace: &str, args: &[&str]) -> Self {
        Self::start_command(namespace, &["run"], args)
    }

    /// Starts `orl <command> <args> --namespace <namespace>` (`orl run`, `orl calibrate
    /// hand-eye`, ...) when the binaries its graph needs are built.
    pub fn start_command(namespace: &str, command: &[&str], args: &[&str]) -> Self {
        let bin = binaries(&[("orl", "orl")]).join("orl");
        let log = std::env::temp_dir().join(format!("{namespace}_{}.log", unique()));
        let out = File::create(&log).expect("creating the run log");
        let child = Command::new(bin)
            .current_dir(workspace_root())
            .args(command)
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

impl ArmRecord {
    /// What a run that reached its goal must show of the arm: no reflex, every joint inside
    /// its position and velocity limits throughout, and at rest at the end.
    pub fn assert_clean_run(&self) {
        assert!(self.reflex.is_none(), "{self:?}");
        assert!(self.position_violation.is_none(), "{self:?}");
        assert!(self.peak_speed_ratio <= 1.0, "{self:?}");
        assert!(self.last_speed <= REST_SPEED, "{self:?}");
    }
}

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

/// The report a run wrote to `path` (removed), as text and parsed.
pub fn take_report(path: &Path) -> (String, serde_json::Value) {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("reading the run report {}: {e}", path.display()));
    let _ = std::fs::remove_file(path);
    let value = serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("the run report {}: {e}\n{text}", path.display()));
    (text, value)
}

/// A JSON file a command wrote (a report, a summary), read; panics naming the file.
pub fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}\n{text}", path.display()))
}
