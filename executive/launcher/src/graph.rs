//! Graph files: which processes a run starts, in which order, with which arguments, which topics
//! each publishes and subscribes, when each counts as ready, and what its death means.
//!
//! ```toml
//! description = "The whole stack on the simulation backend."
//! stop_grace_s = 5.0
//!
//! [[process]]
//! name = "orl-sim"
//! binary = "orl-sim"
//! args = ["--scenario", "{scenario}", "--seed", "{seed}", "--namespace", "{namespace}"]
//! publishes = ["orl/sim/robot_state"]
//! subscribes = ["orl/sim/joint_command"]
//! ready = "serving"          # a stderr line containing this counts as ready (default "ready")
//! ready_timeout_s = 30.0
//! restart = "on-failure"     # or "never" (default)
//! max_restarts = 3
//! backoff_s = 0.5            # doubles after each restart
//! restart_window_s = 60.0    # ready this long since its last start: restarts count afresh
//! nice = 10                  # lower CPU weight (0-19) for batch work beside the 1 kHz loops,
//!                            # applied where the host refuses them SCHED_FIFO
//! fails_run = true           # its final death ends the run (default true)
//! ```
//!
//! Processes start in file order, each once the one before it is ready, and stop in reverse.

use std::collections::{BTreeMap, HashSet};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;
use toml::Spanned;

/// Why a graph file was refused; every variant names the file, and where it can the line and
/// the field.
#[derive(Debug, thiserror::Error)]
pub enum GraphError {
    #[error("{path}: cannot read graph file: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// TOML syntax, or a field missing, unknown or of the wrong type.
    #[error("{path}:{line}:{column}: {message}")]
    Syntax {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    /// A well-formed field whose value makes no sense.
    #[error("{path}:{line}: {field}: {message}")]
    Invalid {
        path: PathBuf,
        line: usize,
        field: String,
        message: String,
    },
}

/// When a process that exited is started again.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RestartPolicy {
    Never,
    /// After a non-zero exit or a signal, up to `max_restarts` times, waiting `backoff` before
    /// the first restart and twice as long before each further one. A process that stayed
    /// ready for `window` since its last start has recovered: its count starts again from 0
    /// (systemd's start-limit interval), so occasional recovered faults over a long run do not
    /// add up to a death.
    OnFailure {
        max_restarts: u32,
        backoff: Duration,
        window: Duration,
    },
}

/// One process of the graph, validated; its arguments still hold `{placeholders}`.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcessSpec {
    pub name: String,
    /// A bare name is looked up next to the current executable, then on PATH.
    pub binary: String,
    pub args: Vec<String>,
    /// Topic names, as in `orl_messages::services` (documentation of the graph, checked).
    pub publishes: Vec<String>,
    pub subscribes: Vec<String>,
    /// A stderr line containing this marks the process ready.
    pub ready: String,
    pub ready_timeout: Duration,
    pub restart: RestartPolicy,
    /// Whether its final death (no restart left) fails the run.
    pub fails_run: bool,
    /// Nice value it starts with at least (0 to 19; 0 leaves the launcher's).
    pub nice: i32,
}

impl ProcessSpec {
    /// The binary's file name, whatever folder the graph names it in.
    pub fn binary_name(&self) -> &str {
        self.binary.rsplit('/').next().unwrap_or_default()
    }
}

/// A validated graph file.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    /// Where it was read from (for messages).
    pub path: PathBuf,
    pub description: String,
    /// Time between SIGTERM and SIGKILL when stopping a process.
    pub stop_grace: Duration,
    /// In start order.
    pub processes: Vec<ProcessSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GraphFile {
    #[serde(default)]
    description: String,
    stop_grace_s: Option<Spanned<f64>>,
    process: Spanned<Vec<Spanned<ProcessFile>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProcessFile {
    name: Spanned<String>,
    binary: Spanned<String>,
    #[serde(default)]
    args: Vec<Spanned<String>>,
    #[serde(default)]
    publishes: Vec<Spanned<String>>,
    #[serde(default)]
    subscribes: Vec<Spanned<String>>,
    ready: Option<Spanned<String>>,
    ready_timeout_s: Option<Spanned<f64>>,
    restart: Option<Spanned<RestartFile>>,
    max_restarts: Option<Spanned<u32>>,
    backoff_s: Option<Spanned<f64>>,
    restart_window_s: Option<Spanned<f64>>,
    nice: Option<Spanned<i32>>,
    #[serde(default = "yes")]
    fails_run: bool,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum RestartFile {
    Never,
    OnFailure,
}

/// Default time a process gets to log its ready line, s.
pub const DEFAULT_READY_TIMEOUT_S: f64 = 30.0;
/// Default time between SIGTERM and SIGKILL, s.
pub const DEFAULT_STOP_GRACE_S: f64 = 5.0;
/// Default wait before the first restart, s.
pub const DEFAULT_BACKOFF_S: f64 = 0.5;
/// Default time a restarted process must stay ready before its restarts count afresh, s.
pub const DEFAULT_RESTART_WINDOW_S: f64 = 60.0;

/// The placeholders every graph may use in its arguments.
/// `skills` is the comma-separated list of skill bundle folders of the run (may be empty);
/// `robot_netns` the network namespace the robot is reached in (empty: the process's own).
pub const PLACEHOLDERS: [&str; 6] = [
    "scenario",
    "seed",
    "namespace",
    "backend",
    "skills",
    "robot_netns",
];

/// Every topic name a graph may list: the stack's services and orl-sim's private wire.
pub fn known_topics() -> Vec<&'static str> {
    use orl_drivers::sim_client::protocol as sim;
    let mut names: Vec<&'static str> = orl_messages::services::all()
        .iter()
        .map(|s| s.name)
        .collect();
    names.extend([
        sim::SIM_ROBOT_STATE.name,
        sim::SIM_JOINT_COMMAND.name,
        sim::SIM_DEPTH_FRAME.name,
        sim::SIM_REQUEST.name,
        sim::SIM_STATUS.name,
    ]);
    names
}

/// Line (1-based) of a byte offset in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

struct Checker<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Checker<'_> {
    fn invalid(&self, span: Range<usize>, field: String, message: String) -> GraphError {
        GraphError::Invalid {
            path: self.path.to_path_buf(),
            line: line_of(self.text, span.start),
            field,
            message,
        }
    }

    fn seconds(&self, value: &Spanned<f64>, field: String) -> Result<Duration, GraphError> {
        let v = *value.get_ref();
        if v.is_finite() && v > 0.0 && v < 86_400.0 {
            Ok(Duration::from_secs_f64(v))
        } else {
            Err(self.invalid(
                value.span(),
                field,
                format!("must be a positive number of seconds below one day, got {v}"),
            ))
        }
    }
}

impl Graph {
    /// Reads and validates a graph file.
    pub fn load(path: impl AsRef<Path>) -> Result<Graph, GraphError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| GraphError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Graph::parse(&text, path)
    }

    /// Validates graph text; `path` names it in errors.
    pub fn parse(text: &str, path: impl AsRef<Path>) -> Result<Graph, GraphError> {
        let path = path.as_ref();
        let file: GraphFile = toml::from_str(text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            let line = line_of(text, span.start);
            let column = span.start - text[..span.start].rfind('\n').map_or(0, |nl| nl + 1) + 1;
            GraphError::Syntax {
                path: path.to_path_buf(),
                line,
                column,
                message: e.message().trim_end().to_owned(),
            }
        })?;
        let c = Checker { path, text };
        let stop_grace = match &file.stop_grace_s {
            Some(v) => c.seconds(v, "stop_grace_s".into())?,
            None => Duration::from_secs_f64(DEFAULT_STOP_GRACE_S),
        };
        if file.process.get_ref().is_empty() {
            return Err(c.invalid(
                file.process.span(),
                "process".into(),
                "a graph needs at least one [[process]]".into(),
            ));
        }
        let topics = known_topics();
        let mut names = HashSet::new();
        let mut processes = Vec::new();
        for (i, p) in file.process.get_ref().iter().enumerate() {
            let p = p.get_ref();
            let field = |k: &str| format!("process[{i}] ({}).{k}", p.name.get_ref());
            let name = p.name.get_ref().trim();
            if name.is_empty() || name.chars().any(|ch| ch.is_whitespace() || ch.is_control()) {
                return Err(c.invalid(
                    p.name.span(),
                    format!("process[{i}].name"),
                    format!("{name:?} must be a non-empty word"),
                ));
            }
            if !names.insert(name.to_owned()) {
                return Err(c.invalid(
                    p.name.span(),
                    field("name"),
                    "the name is used by an earlier process".into(),
                ));
            }
            if p.binary.get_ref().trim().is_empty() {
                return Err(c.invalid(
                    p.binary.span(),
                    field("binary"),
                    "must not be empty".into(),
                ));
            }
            for (j, arg) in p.args.iter().enumerate() {
                if let Err(message) = check_placeholders(arg.get_ref()) {
                    return Err(c.invalid(arg.span(), field(&format!("args[{j}]")), message));
                }
            }
            for (list, key) in [(&p.publishes, "publishes"), (&p.subscribes, "subscribes")] {
                for (j, t) in list.iter().enumerate() {
                    if !topics.contains(&t.get_ref().as_str()) {
                        return Err(c.invalid(
                            t.span(),
                            field(&format!("{key}[{j}]")),
                            format!(
                                "unknown topic {:?} (known: {})",
                                t.get_ref(),
                                topics.join(", ")
                            ),
                        ));
                    }
                }
            }
            let ready = match &p.ready {
                Some(r) if r.get_ref().trim().is_empty() => {
                    return Err(c.invalid(r.span(), field("ready"), "must not be empty".into()));
                }
                Some(r) => r.get_ref().clone(),
                None => "ready".to_owned(),
            };
            let ready_timeout = match &p.ready_timeout_s {
                Some(v) => c.seconds(v, field("ready_timeout_s"))?,
                None => Duration::from_secs_f64(DEFAULT_READY_TIMEOUT_S),
            };
            let policy = p
                .restart
                .as_ref()
                .map_or(RestartFile::Never, |r| *r.get_ref());
            let restart = match policy {
                RestartFile::Never => {
                    for (given, key) in [
                        (p.max_restarts.as_ref().map(Spanned::span), "max_restarts"),
                        (p.backoff_s.as_ref().map(Spanned::span), "backoff_s"),
                        (
                            p.restart_window_s.as_ref().map(Spanned::span),
                            "restart_window_s",
                        ),
                    ] {
                        if let Some(span) = given {
                            return Err(c.invalid(
                                span,
                                field(key),
                                "only meaningful with restart = \"on-failure\"".into(),
                            ));
                        }
                    }
                    RestartPolicy::Never
                }
                RestartFile::OnFailure => {
                    let max_restarts = match &p.max_restarts {
                        Some(m) if *m.get_ref() == 0 => {
                            return Err(c.invalid(
                                m.span(),
                                field("max_restarts"),
                                "must be at least 1 (or use restart = \"never\")".into(),
                            ));
                        }
                        Some(m) => *m.get_ref(),
                        None => {
                            let span = p.restart.as_ref().map_or(0..0, Spanned::span);
                            return Err(c.invalid(
                                span,
                                field("max_restarts"),
                                "restart = \"on-failure\" needs max_restarts".into(),
                            ));
                        }
                    };
                    let backoff = match &p.backoff_s {
                        Some(v) => c.seconds(v, field("backoff_s"))?,
                        None => Duration::from_secs_f64(DEFAULT_BACKOFF_S),
                    };
                    let window = match &p.restart_window_s {
                        Some(v) => c.seconds(v, field("restart_window_s"))?,
                        None => Duration::from_secs_f64(DEFAULT_RESTART_WINDOW_S),
                    };
                    RestartPolicy::OnFailure {
                        max_restarts,
                        backoff,
                        window,
                    }
                }
            };
            let nice = match &p.nice {
                Some(n) if !(0..=19).contains(n.get_ref()) => {
                    return Err(c.invalid(
                        n.span(),
                        field("nice"),
                        format!(
                            "must lie in 0..=19 (a graph only lowers a process's priority), got {}",
                            n.get_ref()
                        ),
                    ));
                }
                Some(n) => *n.get_ref(),
                None => 0,
            };
            let strings = |v: &[Spanned<String>]| v.iter().map(|s| s.get_ref().clone()).collect();
            processes.push(ProcessSpec {
                name: name.to_owned(),
                binary: p.binary.get_ref().trim().to_owned(),
                args: strings(&p.args),
                publishes: strings(&p.publishes),
                subscribes: strings(&p.subscribes),
                ready,
                ready_timeout,
                restart,
                fails_run: p.fails_run,
                nice,
            });
        }
        Ok(Graph {
            path: path.to_path_buf(),
            description: file.description,
            stop_grace,
            processes,
        })
    }

    pub fn process(&self, name: &str) -> Option<&ProcessSpec> {
        self.processes.iter().find(|p| p.name == name)
    }

    /// The first process that starts `binary` (by file name, see
    /// [`ProcessSpec::binary_name`]), for a caller that passes it arguments of its own.
    pub fn process_of_binary_mut(&mut self, binary: &str) -> Option<&mut ProcessSpec> {
        self.processes
            .iter_mut()
            .find(|p| p.binary_name() == binary)
    }

    /// Topics some process subscribes to that no process of the graph publishes (the
    /// launcher's own, such as the heartbeat, are expected here).
    pub fn unpublished_subscriptions(&self) -> Vec<&str> {
        let published: HashSet<&str> = self
            .processes
            .iter()
            .flat_map(|p| p.publishes.iter().map(String::as_str))
            .collect();
        let mut missing: Vec<&str> = self
            .processes
            .iter()
            .flat_map(|p| p.subscribes.iter().map(String::as_str))
            .filter(|t| !published.contains(t))
            .collect();
        missing.sort_unstable();
        missing.dedup();
        missing
    }
}

/// Placeholders must be known and braces balanced; `{{` and `}}` are literal braces.
fn check_placeholders(arg: &str) -> Result<(), String> {
    let values: BTreeMap<String, String> = PLACEHOLDERS
        .iter()
        .map(|k| (k.to_string(), String::new()))
        .collect();
    expand(arg, &values).map(|_| ())
}

/// Replaces every `{key}` of `arg` by its value; `{{` and `}}` stand for literal braces.
pub fn expand(arg: &str, values: &BTreeMap<String, String>) -> Result<String, String> {
    let mut out = String::with_capacity(arg.len());
    let mut rest = arg;
    while let Some(i) = rest.find(['{', '}']) {
        out.push_str(&rest[..i]);
        let tail = &rest[i..];
        if tail.starts_with("{{") || tail.starts_with("}}") {
            out.push_str(&tail[..1]);
            rest = &tail[2..];
        } else if tail.starts_with('}') {
            return Err(format!(
                "unmatched `}}` in {arg:?} (write `}}}}` for a brace)"
            ));
        } else {
            let Some(end) = tail.find('}') else {
                return Err(format!("unclosed `{{` in {arg:?}"));
            };
            let key = &tail[1..end];
            match values.get(key) {
                Some(v) => out.push_str(v),
                None => {
                    let known: Vec<&str> = values.keys().map(String::as_str).collect();
                    return Err(format!(
                        "unknown placeholder {{{key}}} in {arg:?} (known: {})",
                        known.join(", ")
                    ));
                }
            }
            rest = &tail[end + 1..];
        }
    }
    out.push_str(rest);
    Ok(out)
}

/// Where a bare binary name is found: beside the running executable (a cargo target folder or
/// an install prefix holds the whole stack), then on PATH. A name with a `/` is taken as is.
pub fn resolve_binary(binary: &str) -> Option<PathBuf> {
    let is_file = |p: &Path| p.is_file();
    if binary.contains('/') {
        let p = PathBuf::from(binary);
        return is_file(&p).then_some(p);
    }
    let beside = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(|d| d.join(binary)));
    if let Some(p) = beside.filter(|p| is_file(p)) {
        return Some(p);
    }
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(binary))
            .find(|p| is_file(p))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
description = "test"
[[process]]
name = "a"
binary = "sleep"
args = ["{seed}", "x{{y}}"]
publishes = ["orl/plan"]
subscribes = ["orl/plan_request"]

[[process]]
name = "b"
binary = "sh"
restart = "on-failure"
max_restarts = 2
backoff_s = 0.1
fails_run = false
"#;

    #[test]
    fn a_good_graph_parses_with_defaults() {
        let g = Graph::parse(GOOD, "good.toml").unwrap();
        assert_eq!(g.processes.len(), 2);
        let a = &g.processes[0];
        assert_eq!(a.ready, "ready");
        assert_eq!(a.restart, RestartPolicy::Never);
        assert!(a.fails_run);
        assert_eq!(a.ready_timeout, Duration::from_secs(30));
        let b = g.process("b").unwrap();
        assert_eq!(
            b.restart,
            RestartPolicy::OnFailure {
                max_restarts: 2,
                backoff: Duration::from_millis(100),
                window: Duration::from_secs_f64(DEFAULT_RESTART_WINDOW_S),
            }
        );
        assert!(!b.fails_run);
        assert_eq!(g.unpublished_subscriptions(), ["orl/plan_request"]);
    }

    fn error(text: &str) -> String {
        Graph::parse(text, "g.toml").unwrap_err().to_string()
    }

    #[test]
    fn errors_name_file_line_and_field() {
        let e = error(&GOOD.replace("orl/plan\"", "orl/plans\""));
        assert!(
            e.starts_with("g.toml:7: process[0] (a).publishes[0]: unknown topic \"orl/plans\""),
            "{e}"
        );
        let e = error(&GOOD.replace("{seed}", "{sed}"));
        assert!(
            e.starts_with("g.toml:6: process[0] (a).args[0]: unknown placeholder {sed}"),
            "{e}"
        );
        let e = error(&GOOD.replace("max_restarts = 2", "max_restarts = 0"));
        assert!(
            e.starts_with("g.toml:14: process[1] (b).max_restarts: must be at least 1"),
            "{e}"
        );
        let e = error(&GOOD.replace("backoff_s = 0.1", "backoff_s = -1.0"));
        assert!(
            e.starts_with("g.toml:15: process[1] (b).backoff_s: must be a positive"),
            "{e}"
        );
        let e = error(&GOOD.replace("name = \"b\"", "name = \"a\""));
        assert!(
            e.starts_with("g.toml:11: process[1] (a).name: the name is used"),
            "{e}"
        );
        let e = error(&GOOD.replace("restart = \"on-failure\"", "restart = \"always\""));
        assert!(e.starts_with("g.toml:13:"), "{e}");
        assert!(e.contains("always"), "{e}");
        let e = error(&GOOD.replace("fails_run = false", "fails_run = false\nretries = 1"));
        assert!(e.starts_with("g.toml:17:"), "{e}");
        assert!(e.contains("retries"), "{e}");
        let e = error(&GOOD.replace("restart = \"on-failure\"\n", ""));
        assert!(
            e.contains("max_restarts: only meaningful with restart"),
            "{e}"
        );
        let e = error("description = \"empty\"\nprocess = []\n");
        assert!(
            e.starts_with("g.toml:2: process: a graph needs at least one"),
            "{e}"
        );
    }

    #[test]
    fn placeholders_expand_and_braces_escape() {
        let values: BTreeMap<String, String> = [("seed".to_string(), "7".to_string())]
            .into_iter()
            .collect();
        assert_eq!(expand("--seed={seed}", &values).unwrap(), "--seed=7");
        assert_eq!(expand("{{seed}}", &values).unwrap(), "{seed}");
        assert!(expand("{seed", &values).unwrap_err().contains("unclosed"));
        assert!(expand("a}b", &values).unwrap_err().contains("unmatched"));
    }

    #[test]
    fn shipped_graphs_are_valid() {
        for name in ["sim", "hardware"] {
            let path = format!("{}/../../processes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
            let g = Graph::load(&path).unwrap_or_else(|e| panic!("{e}"));
            // The launcher publishes the heartbeat and the plan request itself.
            for t in g.unpublished_subscriptions() {
                assert!(
                    ["orl/launcher/heartbeat", "orl/plan_request"].contains(&t),
                    "{name}: {t} is subscribed but never published"
                );
            }
        }
    }

    #[test]
    fn binaries_are_found_on_path_and_missing_ones_are_not() {
        assert!(resolve_binary("sh").is_some());
        assert!(resolve_binary("no-such-orl-binary").is_none());
        assert!(resolve_binary("/bin/sh").is_some());
    }
}
