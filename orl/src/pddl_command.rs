//! `orl pddl`: solves a plain PDDL domain and problem with orl-pddlstream's symbolic planner
//! and writes the plan in the IPC format, as Fast Downward's `sas_plan`.
//!
//! The outcome is the exit code, as planners report it; the planner's own codes are Fast
//! Downward's, so that scripts written for it read them:
//!
//! | code | meaning |
//! |---|---|
//! | 0  | solved: the plan was validated and written |
//! | 1  | internal error: the plan found does not validate, or the plan file cannot be written |
//! | 2  | bad input: a bad command line (clap), a file that cannot be read, parsed or grounded |
//! | 11 | unsolvable: the whole reachable state space was searched (or the goal is not even relaxed-reachable) |
//! | 22 | out of memory: `--memory-limit` was reached |
//! | 23 | out of time: `--time-limit` was reached |

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use orl_pddlstream::ground::{GroundError, GroundTask};
use orl_pddlstream::pddl::{parse_domain, parse_problem};
use orl_pddlstream::search::{SearchConfig, SearchStatus, search};
use orl_pddlstream::validate::validate_plan;

/// Exit codes of `orl pddl` (see the module's table).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PddlExit {
    Solved = 0,
    InternalError = 1,
    BadInput = 2,
    Unsolvable = 11,
    OutOfMemory = 22,
    OutOfTime = 23,
}

#[derive(clap::Args)]
#[command(
    after_help = "Exit codes: 0 solved (plan validated and written), 1 internal error, \
    2 bad input (command line, a file that cannot be read, parsed or grounded), 11 unsolvable, \
    22 out of memory (--memory-limit), 23 out of time (--time-limit); 11, 22 and 23 are Fast \
    Downward's."
)]
pub struct PddlArgs {
    /// Domain file.
    domain: PathBuf,
    /// Problem file.
    problem: PathBuf,
    /// Search: lama-first, ff-lazy-gbfs, ff-gbfs, ff-astar, ff-wastarN, ff-lazy-wastarN,
    /// hmax-astar, blind-astar.
    #[arg(long, default_value = "lama-first")]
    search: String,
    /// Where the plan is written (a plan file there from an earlier run is removed first).
    #[arg(long, default_value = "sas_plan")]
    plan_file: PathBuf,
    /// Wall-clock limit on parsing, grounding and search, s.
    #[arg(long)]
    time_limit: Option<f64>,
    /// Limit on the process's address space, MB (RLIMIT_AS, as Fast Downward's driver sets
    /// it): an allocation past it ends the run with exit code 22.
    #[arg(long)]
    memory_limit: Option<u64>,
}

pub fn run(args: PddlArgs) -> ExitCode {
    // A reader that stops early (`orl pddl ... | head`) ends the command quietly, as a Unix
    // filter ends, instead of a panic in the summary's print.
    // SAFETY: restores the default disposition of one signal before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let (code, message) = match solve(&args) {
        Ok(()) => (PddlExit::Solved, None),
        Err((code, message)) => (code, Some(message)),
    };
    if let Some(m) = message {
        eprintln!("error: {m}");
    }
    ExitCode::from(code as u8)
}

type Failure = (PddlExit, String);

fn bad_input(message: impl std::fmt::Display) -> Failure {
    (PddlExit::BadInput, message.to_string())
}

fn solve(args: &PddlArgs) -> Result<(), Failure> {
    let start = Instant::now();
    let deadline = match args.time_limit {
        Some(t) if t.is_finite() && t > 0.0 => Some(start + Duration::from_secs_f64(t)),
        Some(t) => {
            return Err(bad_input(format!(
                "--time-limit {t} must be a positive number of seconds"
            )));
        }
        None => None,
    };
    let mut config = SearchConfig::from_name(&args.search)
        .map_err(|e| bad_input(format!("--search {}: {e}", args.search)))?;
    // No stale plan may be read as this run's.
    match std::fs::remove_file(&args.plan_file) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => {
            return Err((
                PddlExit::InternalError,
                format!(
                    "cannot remove the old plan {}: {e}",
                    args.plan_file.display()
                ),
            ));
        }
    }
    if let Some(mb) = args.memory_limit {
        limit_memory(mb).map_err(bad_input)?;
    }
    let out_of_time = |phase: &str| {
        (
            PddlExit::OutOfTime,
            format!(
                "out of time: --time-limit {} s reached while {phase} ({:.3} s)",
                args.time_limit.unwrap_or(f64::INFINITY),
                start.elapsed().as_secs_f64()
            ),
        )
    };

    set_phase(Phase::Parsing);
    let read = |p: &Path| {
        std::fs::read_to_string(p)
            .map_err(|e| bad_input(format!("{}: cannot read: {e}", p.display())))
    };
    let domain_text = read(&args.domain)?;
    let problem_text = read(&args.problem)?;
    let domain =
        parse_domain(&domain_text, &args.domain.display().to_string()).map_err(bad_input)?;
    let problem =
        parse_problem(&problem_text, &args.problem.display().to_string()).map_err(bad_input)?;
    let parsed = start.elapsed();

    set_phase(Phase::Grounding);
    let task = GroundTask::from_pddl_until(&domain, &problem, deadline).map_err(|e| match e {
        GroundError::Deadline => out_of_time("grounding"),
        e => bad_input(format!("{}: {e}", args.problem.display())),
    })?;
    let grounded = start.elapsed();
    println!(
        "parsed in {:.3} s; grounded in {:.3} s: {} facts, {} actions, {} axioms",
        parsed.as_secs_f64(),
        (grounded - parsed).as_secs_f64(),
        task.num_facts(),
        task.actions.len(),
        task.axioms.len()
    );

    set_phase(Phase::Searching);
    if let Some(d) = deadline {
        config.max_time = Some(d.saturating_duration_since(Instant::now()));
    }
    let outcome = search(&task, &config);
    let stats = &outcome.stats;
    println!(
        "search {}: {:?} in {:.3} s, {} expanded, {} evaluated, {} generated",
        args.search,
        outcome.status,
        stats.seconds,
        stats.expanded,
        stats.evaluated,
        stats.generated
    );
    let plan = match (outcome.status, outcome.plan) {
        (SearchStatus::Solved, Some(plan)) => plan,
        (SearchStatus::LimitReached, _) => return Err(out_of_time("searching")),
        (SearchStatus::Unsolvable, _) | (SearchStatus::Solved, None) => {
            return Err((
                PddlExit::Unsolvable,
                format!(
                    "unsolvable: no plan reaches the goal of {} ({} states expanded)",
                    args.problem.display(),
                    stats.expanded
                ),
            ));
        }
    };

    set_phase(Phase::Writing);
    let steps = task.plan_steps(&plan.actions);
    let cost = validate_plan(&domain, &problem, &steps).map_err(|e| {
        (
            PddlExit::InternalError,
            format!("the plan found does not validate: {e}"),
        )
    })?;
    if (cost - plan.cost).abs() > 1e-9 {
        return Err((
            PddlExit::InternalError,
            format!(
                "the search reported cost {} for a plan that replays to {cost}",
                plan.cost
            ),
        ));
    }
    let unit = task.actions.iter().all(|a| a.cost == 1.0);
    let text = ipc_plan(&steps, cost, unit);
    std::fs::write(&args.plan_file, text).map_err(|e| {
        (
            PddlExit::InternalError,
            format!("cannot write the plan to {}: {e}", args.plan_file.display()),
        )
    })?;
    println!(
        "plan: {} steps, cost {} ({}), validated; written to {}",
        steps.len(),
        format_cost(cost),
        if unit { "unit cost" } else { "general cost" },
        args.plan_file.display()
    );
    println!(
        "total {:.3} s{}",
        start.elapsed().as_secs_f64(),
        peak_memory_mb().map_or(String::new(), |mb| format!(", peak memory {mb:.1} MB"))
    );
    Ok(())
}

/// The plan as Fast Downward writes it: one `(action arg ..)` a line, then `; cost = N (unit
/// cost)` or `(general cost)`.
fn ipc_plan(steps: &[(String, Vec<String>)], cost: f64, unit: bool) -> String {
    let mut text = String::new();
    for (name, args) in steps {
        text.push('(');
        text.push_str(name);
        for a in args {
            text.push(' ');
            text.push_str(a);
        }
        text.push_str(")\n");
    }
    text.push_str(&format!(
        "; cost = {} ({})\n",
        format_cost(cost),
        if unit { "unit cost" } else { "general cost" }
    ));
    text
}

/// An integral cost without a fraction (IPC costs are integers), any other as it is.
fn format_cost(cost: f64) -> String {
    if cost.fract() == 0.0 && cost.abs() < 1e15 {
        format!("{}", cost as i64)
    } else {
        format!("{cost}")
    }
}

/// The peak resident memory of this process (`VmHWM`), MB.
fn peak_memory_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

/// What the run was doing, for the out-of-memory message (written where nothing may be
/// allocated).
#[derive(Clone, Copy)]
enum Phase {
    Starting = 0,
    Parsing,
    Grounding,
    Searching,
    Writing,
}

const PHASES: [&str; 5] = [
    "starting",
    "parsing",
    "grounding",
    "searching",
    "validating and writing the plan",
];

static PHASE: AtomicU8 = AtomicU8::new(Phase::Starting as u8);
/// The memory limit in MB; 0 while none is set (then a failed allocation is left to Rust's
/// own handler).
static MEMORY_LIMIT_MB: AtomicU64 = AtomicU64::new(0);

fn set_phase(p: Phase) {
    PHASE.store(p as u8, Ordering::Relaxed);
}

/// Caps the address space at `mb` MB (the soft limit; the hard one stays as it is).
fn limit_memory(mb: u64) -> Result<(), String> {
    if mb == 0 {
        return Err("--memory-limit 0 must be a positive number of MB".into());
    }
    let bytes = mb.saturating_mul(1 << 20);
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes one rlimit into the struct it is given, which lives here.
    if unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut limit) } != 0 {
        return Err(format!(
            "--memory-limit: getrlimit: {}",
            std::io::Error::last_os_error()
        ));
    }
    if limit.rlim_max != libc::RLIM_INFINITY && bytes > limit.rlim_max {
        return Err(format!(
            "--memory-limit {mb} MB exceeds this process's hard limit ({} MB)",
            limit.rlim_max >> 20
        ));
    }
    limit.rlim_cur = bytes;
    MEMORY_LIMIT_MB.store(mb, Ordering::Relaxed);
    // SAFETY: setrlimit reads one rlimit from the struct it is given, which lives here.
    if unsafe { libc::setrlimit(libc::RLIMIT_AS, &limit) } != 0 {
        MEMORY_LIMIT_MB.store(0, Ordering::Relaxed);
        return Err(format!(
            "--memory-limit: setrlimit: {}",
            std::io::Error::last_os_error()
        ));
    }
    Ok(())
}

/// The system allocator, which ends the process with [`PddlExit::OutOfMemory`] and a message
/// once an allocation fails under `--memory-limit` (Rust's own handler would abort with
/// SIGABRT, which a planner's caller cannot tell from a crash). Without a limit it only
/// passes calls through.
pub struct LimitedAllocator;

impl LimitedAllocator {
    #[cold]
    fn out_of_memory(size: usize) {
        let mb = MEMORY_LIMIT_MB.load(Ordering::Relaxed);
        if mb == 0 {
            return;
        }
        // Nothing here may allocate: the message is written from the stack.
        let mut buf = [0u8; 256];
        let mut len = 0;
        let mut put = |bytes: &[u8]| {
            let n = bytes.len().min(buf.len() - len);
            buf[len..len + n].copy_from_slice(&bytes[..n]);
            len += n;
        };
        put(b"error: out of memory: --memory-limit ");
        put(decimal(mb, &mut [0u8; 20]));
        put(b" MB reached while ");
        put(PHASES[usize::from(PHASE.load(Ordering::Relaxed)).min(PHASES.len() - 1)].as_bytes());
        put(b" (an allocation of ");
        put(decimal(size as u64, &mut [0u8; 20]));
        put(b" bytes failed)\n");
        // SAFETY: writes `len` initialised bytes of `buf` to stderr, then ends the process
        // without unwinding or running destructors, which could allocate.
        unsafe {
            libc::write(2, buf.as_ptr().cast(), len);
            libc::_exit(PddlExit::OutOfMemory as i32);
        }
    }
}

/// `n` in decimal, in `buf`.
fn decimal(mut n: u64, buf: &mut [u8; 20]) -> &[u8] {
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            return &buf[i..];
        }
    }
}

// SAFETY: every call goes to the system allocator with the same arguments; a null result is
// returned as it is unless the process ends first.
unsafe impl GlobalAlloc for LimitedAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract is passed on unchanged.
        let p = unsafe { System.alloc(layout) };
        if p.is_null() {
            Self::out_of_memory(layout.size());
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as in `alloc`.
        let p = unsafe { System.alloc_zeroed(layout) };
        if p.is_null() {
            Self::out_of_memory(layout.size());
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as in `alloc`.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: as in `alloc`.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if p.is_null() {
            Self::out_of_memory(new_size);
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_are_written_as_fast_downward_writes_them() {
        let steps = vec![
            ("pick-up".to_string(), vec!["b".to_string()]),
            ("stack".to_string(), vec!["b".to_string(), "a".to_string()]),
        ];
        assert_eq!(
            ipc_plan(&steps, 2.0, true),
            "(pick-up b)\n(stack b a)\n; cost = 2 (unit cost)\n"
        );
        assert_eq!(
            ipc_plan(&steps[..1], 7.5, false),
            "(pick-up b)\n; cost = 7.5 (general cost)\n"
        );
    }

    #[test]
    fn decimals_are_written_without_allocating() {
        assert_eq!(decimal(0, &mut [0; 20]), b"0");
        assert_eq!(decimal(4096, &mut [0; 20]), b"4096");
        assert_eq!(decimal(u64::MAX, &mut [0; 20]), b"18446744073709551615");
    }
}
