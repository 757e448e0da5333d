//! An `orl-sim` child process per test, in a namespace of its own, killed and cleaned up on
//! drop (also when the test panics).

#![allow(dead_code)]

use std::fs::File;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use drivers::sim_client::SimClientConfig;

/// The scenario every test serves.
pub fn scenario() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/pick-place.toml")
}

/// A namespace no other test (or test run) uses.
pub fn namespace(test: &str) -> String {
    format!("orltest_{test}_{}", std::process::id())
}

/// Client settings for tests: the machine is shared with parallel builds, so waits get slack
/// beyond the topic deadlines (which `SimClientConfig::new` uses and the drivers test).
pub fn client_config(namespace: &str, lockstep: bool) -> SimClientConfig {
    let mut config = SimClientConfig::new(namespace, lockstep);
    config.state_timeout = Duration::from_millis(500);
    config.status_timeout = Duration::from_millis(500);
    config.frame_timeout = Duration::from_secs(2);
    config.connect_timeout = Duration::from_millis(200);
    config
}

/// Retries `connect` until it succeeds or 30 s pass (orl-sim takes a moment to start).
pub fn connect<T, E: std::fmt::Debug>(mut connect: impl FnMut() -> Result<T, E>) -> T {
    let start = Instant::now();
    loop {
        match connect() {
            Ok(t) => return t,
            Err(e) if start.elapsed() > Duration::from_secs(30) => {
                panic!("orl-sim did not answer within 30 s: {e:?}")
            }
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

pub struct SimProcess {
    child: Option<Child>,
    log: PathBuf,
}

impl SimProcess {
    /// Starts orl-sim on the test scenario in `namespace` with `args` added.
    pub fn spawn(namespace: &str, args: &[&str]) -> Self {
        // The test's own nodes: iceoryx2's notes about its default config are noise here.
        iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
        let log = std::env::temp_dir().join(format!("{namespace}_{}.log", unique()));
        let stderr = File::create(&log).expect("creating the orl-sim log");
        let child = Command::new(env!("CARGO_BIN_EXE_orl-sim"))
            .arg("--scenario")
            .arg(scenario())
            .args(["--namespace", namespace])
            // The machine running the tests is shared with parallel builds: let a real-time
            // motion wait up to 200 ms for a late command instead of tripping the reflex.
            .args(["--late-command-ticks", "200"])
            .args(args)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .expect("starting orl-sim");
        let mut sim = Self {
            child: Some(child),
            log,
        };
        sim.wait_serving();
        sim
    }

    /// Waits until orl-sim logs that its ports are open.
    fn wait_serving(&mut self) {
        let start = Instant::now();
        while !self.log().contains("serving") {
            let exited = self
                .child
                .as_mut()
                .and_then(|c| c.try_wait().ok().flatten());
            if let Some(status) = exited {
                panic!(
                    "orl-sim exited with {status} while starting:\n{}",
                    self.log()
                );
            }
            if start.elapsed() > Duration::from_secs(30) {
                panic!("orl-sim did not start within 30 s:\n{}", self.log());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    pub fn pid(&self) -> i32 {
        self.child.as_ref().map_or(0, |c| c.id() as i32)
    }

    /// What orl-sim logged so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// kill -9: no chance to clean up.
    pub fn kill_hard(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    /// SIGTERM, then waits up to `timeout` for the exit.
    pub fn terminate(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let mut child = self.child.take()?;
        // SAFETY: plain kill(2) on our own child's pid.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let start = Instant::now();
        loop {
            if let Ok(Some(status)) = child.try_wait() {
                return Some(status);
            }
            if start.elapsed() > timeout {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

fn unique() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos())
}

impl Drop for SimProcess {
    fn drop(&mut self) {
        self.terminate(Duration::from_secs(3));
        if std::thread::panicking() {
            eprintln!("--- orl-sim log ---\n{}", self.log());
        }
        let _ = std::fs::remove_file(&self.log);
        // A killed server leaves its shared memory behind; remove it as any new node would.
        let _ = messages::ipc::cleanup_dead_nodes(iceoryx2::prelude::Config::global_config());
    }
}
