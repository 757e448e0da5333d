//! Planner requests and the plans it answers with.

use iceoryx2::prelude::{PlacementDefault, ZeroCopySend};

use crate::bounded::{CapacityError, clamp_count};
use crate::fixed_string::{FixedString, FixedStringError};
use crate::placement::placement_from_default;
use crate::robot::{GripperCommand, JOINTS};

/// Most goal facts in one request.
pub const REQUEST_MAX_GOALS: usize = 16;
/// Most actions in one plan.
pub const PLAN_MAX_ACTIONS: usize = 64;
/// Most arguments of one action.
pub const ACTION_MAX_ARGS: usize = 8;
/// Size of the joint waypoint pool shared by all actions of a plan.
pub const PLAN_MAX_WAYPOINTS: usize = 16384;
/// Most objects a skill call names.
pub const SKILL_MAX_OBJECTS: usize = 4;
/// Longest sub-goal x_g of a skill call.
pub const SKILL_MAX_GOAL: usize = 8;

/// Scenario names, e.g. "serving".
pub type ScenarioName = FixedString<64>;
/// Goal facts in PDDL syntax, e.g. "(on cup1 tray)".
pub type GoalFact = FixedString<128>;
/// Action names and arguments, e.g. "pick", "cup1".
pub type Symbol = FixedString<32>;
/// Why a request got no plan, for people.
pub type Reason = FixedString<256>;

/// Why a payload could not be filled.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanBuildError {
    #[error(transparent)]
    Capacity(#[from] CapacityError),
    #[error("{field}: {source}")]
    Text {
        field: &'static str,
        source: FixedStringError,
    },
}

/// What a request asks of the planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub enum RequestKind {
    /// Plan the task from the scene perception sees.
    #[default]
    Task = 0,
    /// The next step of the skill named in [`PlanRequest::skill`], closed loop: the policy's
    /// action on what perception sees now, as joint paths; [`PlanOutcome::Done`] once the
    /// skill's effect is reached.
    SkillStep = 1,
    /// After a skill: observe, and ground what the last task plan had after it again from
    /// what is seen (paper, III-E); the task from the observed scene where that fails.
    Refine = 2,
    /// After the plan, for the goal check: the camera to a viewpoint of an object named in
    /// the request's goal facts that the views since the arm came to rest do not show
    /// ([`PlanOutcome::Survey`]), or [`PlanOutcome::Done`] once they show every one. Nothing
    /// is planned and no object moves, so the caller may check the goal on those views
    /// together.
    Look = 3,
}

/// A learned skill's call: the bundle, its objects and the sub-goal x_g the policy pursues.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct SkillCall {
    /// The bundle's name; empty for none.
    pub skill: Symbol,
    object_count: u32,
    objects: [Symbol; SKILL_MAX_OBJECTS],
    goal_len: u32,
    goal: [f64; SKILL_MAX_GOAL],
    /// Policy steps taken so far in this call (a request's count; the planner refuses more
    /// than the skill allows).
    pub step: u32,
    /// η(x_g | x_0) the plan expected of it.
    pub optimism: f64,
}

impl SkillCall {
    /// A call of `skill` on `objects` towards `goal`.
    pub fn new(skill: &str, objects: &[&str], goal: &[f64]) -> Result<Self, PlanBuildError> {
        let text = |field, s: &str| {
            Symbol::from_text(s).map_err(|source| PlanBuildError::Text { field, source })
        };
        let too_many = |list, capacity, requested| {
            PlanBuildError::from(CapacityError {
                list,
                capacity,
                requested,
            })
        };
        if objects.len() > SKILL_MAX_OBJECTS {
            return Err(too_many(
                "SkillCall.objects",
                SKILL_MAX_OBJECTS,
                objects.len(),
            ));
        }
        if goal.len() > SKILL_MAX_GOAL {
            return Err(too_many("SkillCall.goal", SKILL_MAX_GOAL, goal.len()));
        }
        let mut call = Self {
            skill: text("SkillCall.skill", skill)?,
            object_count: objects.len() as u32,
            goal_len: goal.len() as u32,
            ..Self::default()
        };
        for (slot, o) in call.objects.iter_mut().zip(objects) {
            *slot = text("SkillCall.objects", o)?;
        }
        call.goal[..goal.len()].copy_from_slice(goal);
        Ok(call)
    }

    /// True when a skill is named.
    pub fn is_some(&self) -> bool {
        !self.skill.as_str().is_empty()
    }

    pub fn objects(&self) -> impl Iterator<Item = &str> {
        self.objects[..clamp_count(self.object_count, SKILL_MAX_OBJECTS)]
            .iter()
            .map(FixedString::as_str)
    }

    pub fn goal(&self) -> &[f64] {
        &self.goal[..clamp_count(self.goal_len, SKILL_MAX_GOAL)]
    }
}

/// Ask the planner to solve one scenario.
#[derive(Debug, Clone, PartialEq, ZeroCopySend, PlacementDefault)]
#[repr(C)]
pub struct PlanRequest {
    pub sequence: u64,
    /// Seed of every random draw of the planner.
    pub seed: u64,
    /// Wall-clock budget of the solver, s.
    pub time_limit_s: f64,
    pub scenario: ScenarioName,
    goal_count: u32,
    goals: [GoalFact; REQUEST_MAX_GOALS],
    pub kind: RequestKind,
    /// The skill of a [`RequestKind::SkillStep`].
    pub skill: SkillCall,
    /// CLOCK_MONOTONIC time, ns, before which no scene estimate may be planned from: the
    /// moment the arm came to rest after what was executed (0: any estimate young enough).
    pub observed_after_ns: u64,
    has_start: u32,
    start: [f64; JOINTS],
}

impl PlanRequest {
    /// A request with no goals yet.
    pub fn new(scenario: &str, seed: u64, time_limit_s: f64) -> Result<Self, PlanBuildError> {
        Ok(Self {
            sequence: 0,
            seed,
            time_limit_s,
            scenario: ScenarioName::from_text(scenario).map_err(|source| PlanBuildError::Text {
                field: "PlanRequest.scenario",
                source,
            })?,
            goal_count: 0,
            goals: [GoalFact::new(); REQUEST_MAX_GOALS],
            kind: RequestKind::Task,
            skill: SkillCall::default(),
            observed_after_ns: 0,
            has_start: 0,
            start: [0.0; JOINTS],
        })
    }

    /// The arm's measured configuration the plan starts from; `None`: the scenario's home.
    pub fn start(&self) -> Option<[f64; JOINTS]> {
        (self.has_start != 0).then_some(self.start)
    }

    pub fn set_start(&mut self, q: Option<[f64; JOINTS]>) {
        self.has_start = u32::from(q.is_some());
        self.start = q.unwrap_or([0.0; JOINTS]);
    }

    pub fn goals(&self) -> &[GoalFact] {
        &self.goals[..clamp_count(self.goal_count, REQUEST_MAX_GOALS)]
    }

    /// The goal facts, to put in another order (the planner plans them in this one).
    pub fn goals_mut(&mut self) -> &mut [GoalFact] {
        &mut self.goals[..clamp_count(self.goal_count, REQUEST_MAX_GOALS)]
    }

    /// Drops every goal fact (the planner then plans the scenario's goal).
    pub fn clear_goals(&mut self) {
        self.goal_count = 0;
    }

    pub fn push_goal(&mut self, fact: &str) -> Result<(), PlanBuildError> {
        let n = self.goals().len();
        if n == REQUEST_MAX_GOALS {
            return Err(CapacityError {
                list: "PlanRequest.goals",
                capacity: REQUEST_MAX_GOALS,
                requested: n + 1,
            }
            .into());
        }
        self.goals[n]
            .set(fact)
            .map_err(|source| PlanBuildError::Text {
                field: "PlanRequest.goals",
                source,
            })?;
        self.goal_count = n as u32 + 1;
        Ok(())
    }
}

/// How a planning attempt ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub enum PlanOutcome {
    /// No result yet (a freshly initialised payload).
    #[default]
    Empty = 0,
    Solved = 1,
    /// The search space was exhausted.
    Infeasible = 2,
    TimedOut = 3,
    /// A skill step found the skill's effect reached: nothing to execute.
    Done = 4,
    /// The scene estimate lacks an object of the task: the actions move the camera to a
    /// viewpoint of where it may be, after which the task is asked for again.
    Survey = 5,
}

/// One grounded action with its slice of the waypoint pool.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct PlannedAction {
    pub name: Symbol,
    arg_count: u32,
    waypoint_start: u32,
    waypoint_count: u32,
    args: [Symbol; ACTION_MAX_ARGS],
    /// Hand command issued once the joint path is done.
    pub gripper: GripperCommand,
    /// Shortest duration of the motion, s (0: as fast as the executive's limits allow): a
    /// skill's contact motion runs at the speed it was trained at.
    pub min_duration_s: f64,
}

impl PlannedAction {
    pub fn args(&self) -> impl Iterator<Item = &str> {
        self.args[..clamp_count(self.arg_count, ACTION_MAX_ARGS)]
            .iter()
            .map(FixedString::as_str)
    }

    /// Range of this action's path in [`Plan::waypoints`].
    pub fn waypoint_range(&self) -> core::ops::Range<usize> {
        let start = (self.waypoint_start as usize).min(PLAN_MAX_WAYPOINTS);
        let end = start
            .saturating_add(self.waypoint_count as usize)
            .min(PLAN_MAX_WAYPOINTS);
        start..end
    }
}

/// A task plan: actions in order, each with a geometric joint path (the executive
/// time-parameterises it) and a hand command.
#[derive(Clone, PartialEq, ZeroCopySend, PlacementDefault)]
#[repr(C)]
pub struct Plan {
    /// The [`PlanRequest::sequence`] this answers.
    pub request_sequence: u64,
    pub sequence: u64,
    /// CLOCK_MONOTONIC time the plan was finished, ns.
    pub time_ns: u64,
    /// [`crate::SceneEstimate::capture_time_ns`] of the estimate the request was answered
    /// from (0: none, a scene drawn from the scenario): what `orl replay --into planner`
    /// gives the request again.
    pub estimate_capture_ns: u64,
    /// Solver time, s.
    pub planning_time_s: f64,
    /// Of a task plan's solver time: the symbolic side (optimistic instantiation, grounding,
    /// search), s.
    pub search_s: f64,
    /// ... the streams (samplers and tests), s.
    pub streams_s: f64,
    /// ... of which the skills' streams (Θ and σ; HB's heuristic; SB's simulations), s.
    pub skill_streams_s: f64,
    /// The product of the η of every skill call of the whole task plan (1 with none): the
    /// execution success the plan predicts; 0 where no plan was found.
    pub predicted_success: f64,
    pub outcome: PlanOutcome,
    /// The skill the plan hands over to once its actions are done (none when empty): what
    /// follows it is planned again from what is seen after it.
    pub skill: SkillCall,
    /// Why there is no plan (outcome `Infeasible` or `TimedOut`), as the planner says it.
    pub reason: Reason,
    action_count: u32,
    waypoint_count: u32,
    actions: [PlannedAction; PLAN_MAX_ACTIONS],
    waypoints: [[f64; JOINTS]; PLAN_MAX_WAYPOINTS],
}

impl Plan {
    pub fn actions(&self) -> &[PlannedAction] {
        &self.actions[..clamp_count(self.action_count, PLAN_MAX_ACTIONS)]
    }

    /// All used waypoints of the pool.
    pub fn waypoints(&self) -> &[[f64; JOINTS]] {
        &self.waypoints[..clamp_count(self.waypoint_count, PLAN_MAX_WAYPOINTS)]
    }

    /// Joint path of action `index` (empty for an unknown index).
    pub fn path(&self, index: usize) -> &[[f64; JOINTS]] {
        match self.actions().get(index) {
            Some(a) => {
                let r = a.waypoint_range();
                let used = self.waypoints().len();
                &self.waypoints[r.start.min(used)..r.end.min(used)]
            }
            None => &[],
        }
    }

    /// Sets the shortest duration of action `index`'s motion (ignored for an unknown index).
    pub fn set_min_duration(&mut self, index: usize, seconds: f64) {
        if index < self.actions().len() {
            self.actions[index].min_duration_s = seconds;
        }
    }

    /// Drops all actions and waypoints.
    pub fn clear(&mut self) {
        self.action_count = 0;
        self.waypoint_count = 0;
        self.outcome = PlanOutcome::Empty;
        self.skill = SkillCall::default();
        self.reason = Reason::new();
        self.search_s = 0.0;
        self.streams_s = 0.0;
        self.skill_streams_s = 0.0;
        self.predicted_success = 0.0;
    }

    /// Sets [`Self::reason`], cut at a character boundary to what it holds.
    pub fn set_reason(&mut self, text: &str) {
        let mut end = text.len().min(Reason::CAPACITY);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let _ = self.reason.set(&text[..end]);
    }

    /// True when the executive has nothing to run: a skill step that found the effect
    /// reached, or a solved plan whose first step is a skill.
    pub fn hands_over_at_once(&self) -> bool {
        self.outcome == PlanOutcome::Done
            || (self.outcome == PlanOutcome::Solved
                && self.actions().is_empty()
                && self.skill.is_some())
    }

    /// Appends an action with its path; returns its index. Nothing changes on error.
    pub fn push_action(
        &mut self,
        name: &str,
        args: &[&str],
        path: &[[f64; JOINTS]],
        gripper: GripperCommand,
    ) -> Result<usize, PlanBuildError> {
        let index = self.actions().len();
        if index == PLAN_MAX_ACTIONS {
            return Err(CapacityError {
                list: "Plan.actions",
                capacity: PLAN_MAX_ACTIONS,
                requested: index + 1,
            }
            .into());
        }
        if args.len() > ACTION_MAX_ARGS {
            return Err(CapacityError {
                list: "PlannedAction.args",
                capacity: ACTION_MAX_ARGS,
                requested: args.len(),
            }
            .into());
        }
        let start = self.waypoints().len();
        if start + path.len() > PLAN_MAX_WAYPOINTS {
            return Err(CapacityError {
                list: "Plan.waypoints",
                capacity: PLAN_MAX_WAYPOINTS,
                requested: start + path.len(),
            }
            .into());
        }
        let text = |field, s: &str| {
            Symbol::from_text(s).map_err(|source| PlanBuildError::Text { field, source })
        };
        let mut action = PlannedAction {
            name: text("PlannedAction.name", name)?,
            arg_count: args.len() as u32,
            waypoint_start: start as u32,
            waypoint_count: path.len() as u32,
            args: [Symbol::new(); ACTION_MAX_ARGS],
            gripper,
            min_duration_s: 0.0,
        };
        for (slot, arg) in action.args.iter_mut().zip(args) {
            *slot = text("PlannedAction.args", arg)?;
        }
        self.waypoints[start..start + path.len()].copy_from_slice(path);
        self.actions[index] = action;
        self.waypoint_count = (start + path.len()) as u32;
        self.action_count = index as u32 + 1;
        Ok(index)
    }
}

impl core::fmt::Debug for Plan {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Plan")
            .field("request_sequence", &self.request_sequence)
            .field("sequence", &self.sequence)
            .field("outcome", &self.outcome)
            .field("planning_time_s", &self.planning_time_s)
            .field("skill", &self.skill)
            .field("actions", &self.actions())
            .field("waypoints", &self.waypoints().len())
            .finish()
    }
}

placement_from_default!(PlanOutcome, PlannedAction, RequestKind, SkillCall);

crate::layout::payload_enum!(
    RequestKind => [
        RequestKind::Task,
        RequestKind::SkillStep,
        RequestKind::Refine,
        RequestKind::Look,
    ],
    PlanOutcome => [
        PlanOutcome::Empty,
        PlanOutcome::Solved,
        PlanOutcome::Infeasible,
        PlanOutcome::TimedOut,
        PlanOutcome::Done,
        PlanOutcome::Survey,
    ],
);

impl crate::layout::RawPayload for PlanRequest {
    fn check_enums(bytes: &[u8]) -> Result<(), crate::layout::LayoutError> {
        crate::layout::check_enum::<Self, RequestKind>(
            bytes,
            core::mem::offset_of!(Self, kind),
            "kind",
        )
    }
}

impl crate::layout::RawPayload for Plan {
    fn check_enums(bytes: &[u8]) -> Result<(), crate::layout::LayoutError> {
        use crate::layout::check_enum;
        use crate::robot::GripperAction;
        use core::mem::{offset_of, size_of};
        check_enum::<Self, PlanOutcome>(bytes, offset_of!(Self, outcome), "outcome")?;
        for i in 0..PLAN_MAX_ACTIONS {
            check_enum::<Self, GripperAction>(
                bytes,
                offset_of!(Self, actions)
                    + i * size_of::<PlannedAction>()
                    + offset_of!(PlannedAction, gripper)
                    + offset_of!(GripperCommand, action),
                "actions[].gripper.action",
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::placement::boxed_default;
    use crate::robot::GripperAction;

    #[test]
    fn actions_own_disjoint_slices_of_the_waypoint_pool() {
        let mut plan = boxed_default::<Plan>();
        let a = [[0.1; JOINTS], [0.2; JOINTS]];
        let b = [[0.3; JOINTS]; 3];
        plan.push_action("move", &["q0", "q1"], &a, GripperCommand::default())
            .unwrap();
        let grasp = GripperCommand {
            action: GripperAction::Grasp,
            width: 0.03,
            speed: 0.1,
            force: 20.0,
        };
        plan.push_action("pick", &["cup1"], &b, grasp).unwrap();
        assert_eq!(plan.actions().len(), 2);
        assert_eq!(plan.path(0), &a);
        assert_eq!(plan.path(1), &b);
        assert_eq!(plan.path(2).len(), 0);
        assert_eq!(plan.actions()[1].args().collect::<Vec<_>>(), ["cup1"]);
        assert_eq!(plan.actions()[1].gripper, grasp);
        assert_eq!(plan.waypoints().len(), 5);
    }

    #[test]
    fn overflowing_the_pool_or_a_name_changes_nothing() {
        let mut plan = boxed_default::<Plan>();
        let big = vec![[0.0; JOINTS]; PLAN_MAX_WAYPOINTS];
        plan.push_action("move", &[], &big, GripperCommand::default())
            .unwrap();
        let err = plan
            .push_action("move", &[], &[[0.0; JOINTS]], GripperCommand::default())
            .unwrap_err();
        assert!(
            err.to_string()
                .contains("Plan.waypoints holds at most 16384")
        );
        let long = "x".repeat(40);
        plan.clear();
        let err = plan
            .push_action(&long, &[], &[], GripperCommand::default())
            .unwrap_err();
        assert!(matches!(
            err,
            PlanBuildError::Text {
                field: "PlannedAction.name",
                ..
            }
        ));
        assert!(plan.actions().is_empty());
    }

    #[test]
    fn request_goals_are_bounded() {
        let mut req = PlanRequest::new("serving", 7, 150.0).unwrap();
        req.push_goal("(on cup1 tray)").unwrap();
        assert_eq!(req.goals()[0], "(on cup1 tray)");
        for _ in 1..REQUEST_MAX_GOALS {
            req.push_goal("(clear tray)").unwrap();
        }
        assert!(req.push_goal("(one more)").is_err());
        assert!(PlanRequest::new(&"s".repeat(65), 0, 1.0).is_err());
    }

    #[test]
    fn a_plan_with_nothing_to_run_hands_over_and_its_reason_is_cut_to_fit() {
        let mut plan = boxed_default::<Plan>();
        plan.outcome = PlanOutcome::Solved;
        assert!(
            !plan.hands_over_at_once(),
            "no skill named: nothing to hand over to"
        );
        plan.skill = SkillCall::new("edgepush", &["plate"], &[]).unwrap();
        assert!(plan.hands_over_at_once());
        plan.push_action("move", &[], &[[0.0; JOINTS]], GripperCommand::default())
            .unwrap();
        assert!(!plan.hands_over_at_once(), "a motion runs before the skill");
        plan.clear();
        assert!(!plan.skill.is_some());
        plan.outcome = PlanOutcome::Done;
        assert!(plan.hands_over_at_once());
        plan.set_reason(&"é".repeat(200));
        assert!(plan.reason.len() <= Reason::CAPACITY && plan.reason.as_str().starts_with('é'));
        plan.clear();
        assert!(plan.reason.is_empty());
    }

    #[test]
    fn a_skill_call_keeps_its_objects_and_goal_within_bounds() {
        let call = SkillCall::new("edgepush", &["plate"], &[0.5, 0.23]).unwrap();
        assert!(call.is_some());
        assert_eq!(call.objects().collect::<Vec<_>>(), ["plate"]);
        assert_eq!(call.goal(), &[0.5, 0.23]);
        assert!(!SkillCall::default().is_some());
        let err = SkillCall::new("retrieve", &["a"; 5], &[]).unwrap_err();
        assert!(err.to_string().contains("SkillCall.objects"), "{err}");
        assert!(SkillCall::new("x", &[], &[0.0; 9]).is_err());
        let mut req = PlanRequest::new("edge-push", 1, 10.0).unwrap();
        assert_eq!(req.start(), None);
        req.set_start(Some([0.1; JOINTS]));
        assert_eq!(req.start(), Some([0.1; JOINTS]));
    }
}
