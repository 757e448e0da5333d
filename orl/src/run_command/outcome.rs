//! What a run did, as `orl run --report` writes it and `orl bench` tallies it: the outcome and
//! its cause, the time of each phase, and the simulation backend's lost ticks.

use orl_domain::method::Method;
use orl_drivers::sim_client::protocol::SimStatus;
use orl_messages::ExecFault;
use serde::{Deserialize, Serialize};

pub use super::arm_watch::ArmFigures;
pub use super::fault::FaultReport;
use super::goal_check::FactCheck;

/// Why a run ended without its goal: the classes a tally of runs counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailureCause {
    /// A process died for good, did not start or did not get ready.
    ProcessDied,
    /// The planner found no plan (infeasible, or out of its time).
    NoPlan,
    /// A learned skill found no step to take (out of its steps, or no motion for π's action).
    Skill,
    /// The executive refused the plan before any motion.
    PlanRefused,
    /// SafeArm refused a command, the arm's driver failed (a reflex among them) or the arm
    /// was not where the plan starts.
    Arm,
    /// A grasp held nothing, or the hand failed.
    Grasp,
    /// The launcher's heartbeat or another periodic input missed its deadline.
    Watchdog,
    /// The final scene estimate did not come, or did not show a goal object.
    Perception,
    /// A goal object was seen, off its goal.
    GoalMissed,
    /// The run's own time limit.
    Timeout,
    /// SIGINT or SIGTERM.
    Interrupted,
}

impl FailureCause {
    /// Every cause, in the order a tally lists them.
    pub const ALL: [FailureCause; 11] = [
        FailureCause::ProcessDied,
        FailureCause::NoPlan,
        FailureCause::Skill,
        FailureCause::PlanRefused,
        FailureCause::Arm,
        FailureCause::Grasp,
        FailureCause::Watchdog,
        FailureCause::Perception,
        FailureCause::GoalMissed,
        FailureCause::Timeout,
        FailureCause::Interrupted,
    ];

    /// The class of a fault the executive reported.
    pub fn of_fault(fault: ExecFault) -> Self {
        match fault {
            ExecFault::Refused
            | ExecFault::Arm
            | ExecFault::StartMismatch
            | ExecFault::NotAtRest => FailureCause::Arm,
            ExecFault::Gripper | ExecFault::GraspMissed => FailureCause::Grasp,
            ExecFault::Heartbeat => FailureCause::Watchdog,
            ExecFault::PlanRefused => FailureCause::PlanRefused,
            ExecFault::Requested => FailureCause::Interrupted,
            // An event without a class is still a failure of the execution.
            ExecFault::None => FailureCause::Arm,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            FailureCause::ProcessDied => "process died",
            FailureCause::NoPlan => "no plan",
            FailureCause::Skill => "skill step",
            FailureCause::PlanRefused => "plan refused",
            FailureCause::Arm => "arm (refusal, reflex, driver)",
            FailureCause::Grasp => "grasp",
            FailureCause::Watchdog => "watchdog",
            FailureCause::Perception => "perception",
            FailureCause::GoalMissed => "goal missed",
            FailureCause::Timeout => "run timed out",
            FailureCause::Interrupted => "interrupted",
        }
    }
}

/// A run that did not reach its goal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunFailure {
    pub cause: FailureCause,
    pub message: String,
    /// The process concerned, when one is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub process: Option<String>,
    /// The plan action it happened in, when it did in one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action: Option<u32>,
}

impl RunFailure {
    pub fn new(cause: FailureCause, message: impl Into<String>) -> Self {
        Self {
            cause,
            message: message.into(),
            process: None,
            action: None,
        }
    }

    pub fn in_process(mut self, process: &str) -> Self {
        self.process = Some(process.to_owned());
        self
    }

    /// `u32::MAX` (an event about no action) leaves it unset.
    pub fn at_action(mut self, action: u32) -> Self {
        self.action = (action != u32::MAX).then_some(action);
        self
    }
}

/// One goal fact as the final check judged it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalFact {
    pub fact: String,
    pub satisfied: bool,
    /// How far from satisfied, m; `None` when the object was not seen.
    pub miss_m: Option<f64>,
    pub detail: String,
}

impl From<&FactCheck> for GoalFact {
    fn from(c: &FactCheck) -> Self {
        Self {
            fact: c.fact.clone(),
            satisfied: c.satisfied,
            miss_m: c.miss_m,
            detail: c.detail.clone(),
        }
    }
}

/// What one run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    pub scenario: String,
    pub seed: u64,
    pub backend: String,
    /// The planning method (`orl bench --method`).
    #[serde(default)]
    pub method: Method,
    /// The planner's time budget per request (`--time-limit`), s.
    #[serde(default)]
    pub time_limit_s: Option<f64>,
    /// `None`: the goal was reached.
    pub failure: Option<RunFailure>,
    /// Whole run, start-up to the stopped graph, s.
    pub wall_s: f64,
    /// Until every process was ready, s.
    pub start_up_s: Option<f64>,
    /// The planner's own time, every request of the run together (task, skill steps,
    /// refinements), s.
    pub planning_time_s: Option<f64>,
    /// The planner's time for the first task plan, s; `None` when none was found (what
    /// `orl bench` counts as plan success).
    #[serde(default)]
    pub first_plan_s: Option<f64>,
    /// Where the first task plan's time went.
    #[serde(default)]
    pub first_plan_split: Option<TimeSplit>,
    /// The execution success the first task plan predicts (the product of its skill calls'
    /// η; 1 with none), set when one was found.
    #[serde(default)]
    pub predicted_success: Option<f64>,
    pub plan_actions: Option<usize>,
    /// From the plan's arrival to the executive's Finished, roughly, s.
    pub execution_s: Option<f64>,
    /// Simulation backend: ticks its 1 kHz loop lost to overruns, and its longest period.
    pub ticks_lost: Option<u64>,
    pub longest_period_us: Option<u64>,
    pub goal: Vec<GoalFact>,
    /// Skill steps the arm carried out.
    #[serde(default)]
    pub skill_steps: u32,
    /// Refinements after a skill (paper, III-E).
    #[serde(default)]
    pub refinements: u32,
    /// Grasps that held nothing and were planned again from what perception saw next.
    #[serde(default)]
    pub grasp_replans: u32,
    /// Views the camera was moved to because an object the planner needed was not in the
    /// scene estimate.
    #[serde(default)]
    pub surveys: u32,
    /// Views the camera was moved to after the plan because the goal check's view did not
    /// show every object of the goal (the views are merged for the check).
    #[serde(default)]
    pub goal_looks: u32,
    /// Times the task was planned again with its goal facts re-ordered, a skill's step having
    /// been refused where it stood.
    #[serde(default)]
    pub task_reorders: u32,
    /// What `--record` wrote.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<RecordingReport>,
    /// The arm over the run, from the executive's mirrored states and commands.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm: Option<ArmFigures>,
    /// Simulation backend: the first reflex orl-sim's arm tripped (on hardware a reflex is the
    /// executive's arm fault).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reflex: Option<String>,
    /// The faults injected (`--fault`) and what became of each.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<FaultReport>,
}

/// A plan's solver time by where it went, s.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TimeSplit {
    /// Optimistic instantiation, grounding and search.
    pub search_s: f64,
    /// Every stream (samplers and tests).
    pub streams_s: f64,
    /// Of the streams: the skills' (Θ and σ; HB's heuristic; SB's simulations).
    pub skill_streams_s: f64,
}

/// The recording of a run: its file and, per topic, what was written and what was lost.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RecordingReport {
    pub path: String,
    pub file_bytes: u64,
    /// Between the first and last message, s.
    pub span_s: f64,
    pub topics: Vec<RecordedTopic>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RecordedTopic {
    pub topic: String,
    pub recorded: u64,
    /// Dropped because the writer's queue was full.
    pub dropped: u64,
    /// Publication counters skipped: samples the recorder never received.
    pub sequence_gaps: u64,
}

impl From<&orl_recording::RecordingSummary> for RecordingReport {
    fn from(s: &orl_recording::RecordingSummary) -> Self {
        Self {
            path: s.path.display().to_string(),
            file_bytes: s.file_bytes,
            span_s: s.span_s,
            topics: s
                .topics
                .iter()
                .map(|t| RecordedTopic {
                    topic: t.topic.to_owned(),
                    recorded: t.recorded,
                    dropped: t.dropped,
                    sequence_gaps: t.sequence_gaps,
                })
                .collect(),
        }
    }
}

impl RunReport {
    /// The run in one line: what was planned and executed, and whether the goal was met.
    pub fn summary_line(&self) -> String {
        let secs = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |s| format!("{s:.2} s"));
        let outcome = match &self.failure {
            None => "goal met".to_owned(),
            Some(f) => format!("goal not met ({}): {}", f.cause.name(), f.message),
        };
        format!(
            "{} seed {}: planned in {}, executed in {}, {} skill step(s), {} refinement(s), \
             {} survey view(s), {} grasp re-plan(s){}: {outcome}",
            self.scenario,
            self.seed,
            secs(self.planning_time_s),
            secs(self.execution_s),
            self.skill_steps,
            self.refinements,
            self.surveys,
            self.grasp_replans,
            [
                (self.goal_looks, "goal look(s)"),
                (self.task_reorders, "task re-order(s)")
            ]
            .iter()
            .filter(|(n, _)| *n > 0)
            .map(|(n, what)| format!(", {n} {what}"))
            .collect::<String>(),
        )
    }

    pub fn new(scenario: &str, seed: u64, backend: &str) -> Self {
        Self {
            scenario: scenario.to_owned(),
            seed,
            backend: backend.to_owned(),
            method: Method::Orl,
            time_limit_s: None,
            failure: None,
            wall_s: 0.0,
            start_up_s: None,
            planning_time_s: None,
            first_plan_s: None,
            first_plan_split: None,
            predicted_success: None,
            plan_actions: None,
            execution_s: None,
            ticks_lost: None,
            longest_period_us: None,
            goal: Vec::new(),
            skill_steps: 0,
            refinements: 0,
            grasp_replans: 0,
            surveys: 0,
            goal_looks: 0,
            task_reorders: 0,
            recording: None,
            arm: None,
            reflex: None,
            faults: Vec::new(),
        }
    }

    /// Reads a report of `orl run --report`.
    pub fn read(path: &std::path::Path) -> anyhow::Result<RunReport> {
        use anyhow::Context;
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read the run report", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{}: not a run report", path.display()))
    }

    pub fn succeeded(&self) -> bool {
        self.failure.is_none()
    }

    /// Takes the cumulative counters of orl-sim's latest status.
    pub fn take_sim_status(&mut self, status: &SimStatus) {
        if status.reflex.active && self.reflex.is_none() {
            self.reflex = Some(status.reflex.to_string());
        }
        if status.lockstep {
            return;
        }
        self.ticks_lost = Some(status.ticks_lost);
        self.longest_period_us = Some(status.longest_period_us);
    }

    /// The largest distance from a goal among the facts checked, m.
    pub fn worst_miss_m(&self) -> Option<f64> {
        self.goal
            .iter()
            .filter_map(|g| g.miss_m)
            .max_by(f64::total_cmp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_reads_back_as_written() {
        let mut r = RunReport::new("pick-place", 7, "sim");
        r.failure = Some(
            RunFailure::new(FailureCause::Grasp, "grasp held nothing (opening 0.0400 m)")
                .at_action(1),
        );
        r.goal.push(GoalFact {
            fact: "(on cup high_table)".into(),
            satisfied: false,
            miss_m: Some(0.31),
            detail: "far".into(),
        });
        let text = serde_json::to_string(&r).unwrap();
        assert!(text.contains("\"cause\":\"grasp\""), "{text}");
        let back: RunReport = serde_json::from_str(&text).unwrap();
        assert_eq!(back, r);
        assert_eq!(back.worst_miss_m(), Some(0.31));
        assert_eq!(
            RunFailure::new(FailureCause::Arm, "x")
                .at_action(u32::MAX)
                .action,
            None
        );
    }

    #[test]
    fn every_executive_fault_has_a_cause() {
        assert_eq!(
            FailureCause::of_fault(ExecFault::GraspMissed),
            FailureCause::Grasp
        );
        assert_eq!(FailureCause::of_fault(ExecFault::Arm), FailureCause::Arm);
        assert_eq!(
            FailureCause::of_fault(ExecFault::Heartbeat),
            FailureCause::Watchdog
        );
        for c in FailureCause::ALL {
            assert!(!c.name().is_empty());
        }
    }
}
