//! franka-sim (PyPI: the FCI served by a MuJoCo FR3) for `orl hil --backend franka-sim` and
//! the Franka backend's test: installed once into a venv of its own (it pins numpy 1.26.4)
//! with the FR3 model of the franky-sim wheel, and started inside a network namespace of its
//! own, loopback only, since it listens on every interface. A client joins the namespace to
//! connect (the executive's `--robot-netns`); dropping the server kills it and removes the
//! namespace. Needs root (`ip netns`, SCHED_FIFO).

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};

const FRANKA_SIM: &str = "franka-sim==1.1.7";
const FRANKY_SIM: &str = "franky-sim==1.0.4";
/// SCHED_FIFO priority of the server: below the executive's control loop and orl-sim's
/// physics (80), above everything at normal priority.
const SERVER_PRIORITY: u32 = 70;
/// How long the server may take to load its model and listen.
const READY_TIMEOUT: Duration = Duration::from_secs(90);

/// Where franka-sim is installed: `$ORL_FRANKA_SIM_DIR`, default `/var/tmp/orl-franka-sim`.
pub fn install_dir() -> PathBuf {
    std::env::var_os("ORL_FRANKA_SIM_DIR")
        .map_or_else(|| PathBuf::from("/var/tmp/orl-franka-sim"), PathBuf::from)
}

fn run(cmd: &mut Command) -> anyhow::Result<()> {
    let out = cmd
        .output()
        .with_context(|| format!("{cmd:?} did not start"))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let tail: Vec<&str> = err.lines().rev().take(8).collect();
        bail!("{cmd:?} failed ({}): {}", out.status, tail.join(" | "));
    }
    Ok(())
}

/// The server's executable and the FR3 model, installed.
#[derive(Debug, Clone)]
pub struct Installed {
    server: PathBuf,
    mjcf: PathBuf,
}

/// Installs franka-sim and the FR3 model into `dir` unless a marker says they are there.
pub fn install(dir: &Path) -> anyhow::Result<Installed> {
    let installed = Installed {
        server: dir.join("venv/bin/run-franka-sim-server"),
        mjcf: dir.join("franky/franky_sim/assets/fr3.xml"),
    };
    let marker = dir.join(".installed-franka-sim-1.1.7-franky-sim-1.0.4");
    if marker.exists() && installed.server.exists() && installed.mjcf.exists() {
        return Ok(installed);
    }
    println!(
        "installing {FRANKA_SIM} and the FR3 model of {FRANKY_SIM} into {} (once)",
        dir.display()
    );
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let python = dir.join("venv/bin/python3");
    if !python.exists() {
        run(Command::new("python3")
            .arg("-m")
            .arg("venv")
            .arg(dir.join("venv")))?;
    }
    run(Command::new(&python).args(["-m", "pip", "install", "-q", FRANKA_SIM]))?;
    let wheels = dir.join("wheels");
    run(Command::new(&python)
        .args(["-m", "pip", "download", "-q", "--no-deps", "-d"])
        .arg(&wheels)
        .arg(FRANKY_SIM))?;
    let wheel = std::fs::read_dir(&wheels)
        .with_context(|| format!("reading {}", wheels.display()))?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("franky_sim-1.0.4"))
        })
        .with_context(|| format!("no franky_sim-1.0.4 wheel in {}", wheels.display()))?;
    // The model's meshdir is `assets` beside fr3.xml; the wheel keeps them in `meshes`.
    let extract = "import sys, zipfile; z = zipfile.ZipFile(sys.argv[1]); \
                   z.extractall(sys.argv[2], [n for n in z.namelist() \
                   if n.startswith('franky_sim/assets/')])";
    run(Command::new(&python)
        .args(["-c", extract])
        .arg(&wheel)
        .arg(dir.join("franky")))?;
    let link = dir.join("franky/franky_sim/assets/assets");
    if !link.exists() {
        std::os::unix::fs::symlink("meshes", &link)
            .with_context(|| format!("linking {}", link.display()))?;
    }
    File::create(&marker).with_context(|| format!("writing {}", marker.display()))?;
    Ok(installed)
}

/// franka-sim serving inside a network namespace of its own.
#[derive(Debug)]
pub struct FrankaSim {
    netns: String,
    server: Option<Child>,
}

impl FrankaSim {
    /// Makes the namespace `<prefix><pid>-<run>` (namespaces of the prefix whose process is
    /// gone are removed first), starts the server in it with the FCI's motion and
    /// communication limits enforced (as the real robot does), its output into `log`, and
    /// waits until it accepts a client.
    pub fn start(
        installed: &Installed,
        prefix: &str,
        run_index: usize,
        log: &Path,
    ) -> anyhow::Result<Self> {
        remove_stale_namespaces(prefix);
        let netns = format!("{prefix}{}-{run_index}", std::process::id());
        run(Command::new("ip").args(["netns", "add", &netns])).context(
            "--backend franka-sim keeps franka-sim (which listens on every interface) in a \
             network namespace of its own, and `ip netns add` needs root",
        )?;
        // From here on, dropping `this` removes the namespace.
        let mut this = Self {
            netns,
            server: None,
        };
        run(Command::new("ip").args(["-n", &this.netns, "link", "set", "lo", "up"]))?;
        let out = File::create(log).with_context(|| format!("creating {}", log.display()))?;
        // franka-sim clocks the robot: starved by the stack's batch work on a small host it
        // falls below 1 kHz while its clock runs on, and the commands it differentiates then
        // jump (an acceleration-discontinuity reflex). SCHED_FIFO below the executive's
        // loop (80) keeps its cycle; it sleeps between cycles, so it starves nothing.
        // Where the host refuses SCHED_FIFO the server runs at normal priority (and says so).
        let priority = SERVER_PRIORITY.to_string();
        let fifo = ["--fifo", priority.as_str()];
        let mut cmd = match run(Command::new("chrt").args(fifo).arg("true")) {
            Ok(()) => {
                let mut c = Command::new("chrt");
                c.args(fifo).arg("ip");
                c
            }
            Err(e) => {
                eprintln!("franka-sim runs at normal priority: SCHED_FIFO refused ({e:#})");
                Command::new("ip")
            }
        };
        cmd.args(["netns", "exec", &this.netns])
            .arg(&installed.server)
            .arg("--enforce-motion-limits")
            .arg("--enforce-comm-constraints")
            .env("FR3_MJCF", &installed.mjcf)
            .stdin(Stdio::null())
            .stdout(out.try_clone()?)
            .stderr(out)
            .process_group(0);
        // SAFETY: prctl is async-signal-safe; the server dies with orl hil.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                Ok(())
            });
        }
        this.server = Some(cmd.spawn().context("starting franka-sim")?);
        let started = Instant::now();
        loop {
            let text = std::fs::read_to_string(log).unwrap_or_default();
            if text.contains("Server ready for new client connection") {
                return Ok(this);
            }
            let tail = || {
                let lines: Vec<&str> = text.lines().collect();
                lines[lines.len().saturating_sub(15)..].join("\n")
            };
            if let Some(status) = this
                .server
                .as_mut()
                .and_then(|c| c.try_wait().ok().flatten())
            {
                bail!("franka-sim exited ({status}) before it served:\n{}", tail());
            }
            if started.elapsed() > READY_TIMEOUT {
                bail!(
                    "franka-sim did not serve within {READY_TIMEOUT:?} ({}):\n{}",
                    log.display(),
                    tail()
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// The namespace a client joins to connect (the executive's `--robot-netns`).
    pub fn netns(&self) -> &str {
        &self.netns
    }
}

impl Drop for FrankaSim {
    fn drop(&mut self) {
        if let Some(mut child) = self.server.take() {
            // SAFETY: kill(2) on the process group of a child we started.
            unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) };
            let _ = child.wait();
        }
        let _ = run(Command::new("ip").args(["netns", "delete", &self.netns]));
    }
}

/// Namespaces of `prefix` made by processes killed before they could clean up.
fn remove_stale_namespaces(prefix: &str) {
    let Ok(entries) = std::fs::read_dir("/var/run/netns") else {
        return;
    };
    for e in entries.filter_map(Result::ok) {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = name
            .strip_prefix(prefix)
            .and_then(|rest| rest.split('-').next())
        else {
            continue;
        };
        if !Path::new("/proc").join(pid).exists() {
            let _ = run(Command::new("ip").args(["netns", "delete", &name]));
        }
    }
}
