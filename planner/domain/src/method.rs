//! The planning methods the paper compares (section IV), as configurations of this one
//! planner rather than copies of it: how a skill's action is grounded, and whether execution
//! observes its effect and refines what follows.

use std::fmt;
use std::str::FromStr;

/// How a plan is made and carried out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The paper's: Θ verifies a skill's precondition, σ proposes sub-goals ranked by
    /// optimism, the effect is `Around` until observed, and what follows a skill is refined
    /// from what is seen after it.
    #[default]
    Orl,
    /// Heuristic-based TAMP: every action deterministic. EdgePush is a push along the
    /// outward normal of the plate's nearest table side, far enough for the rim to overhang
    /// by what an edge grasp needs, and its effect is assumed to be that translated pose.
    /// Retrieve has no heuristic, so no Retrieve is ever grounded. Execution carries the
    /// planned push out once, as planned, and the rest of the plan after it: no policy, no
    /// observation, no refinement, no re-plan.
    Hb,
    /// Sampling-based TAMP: every action deterministic, a skill's action grounded by a
    /// uniform sample of its action space (and of its goal space, for a steered skill) whose
    /// effect is found by simulating it in the cell from the state the plan reaches (the
    /// training environment's rapier cell, the hand within the Panda's reach); no Θ, no σ,
    /// no policy. Execution carries the sampled action out once and the rest of the plan
    /// after it, as HB does.
    Sb,
    /// Synergistic RL: TAMP over pick, place and motions alone. Where it finds no plan, the
    /// skills are tried without discrimination (every skill on every object it could take,
    /// in turn; no Θ, no σ), π run closed loop from what is seen until its effect is reached
    /// or its steps are spent, and the task planned again from what is seen after it.
    Srl,
}

impl Method {
    pub const ALL: [Method; 4] = [Method::Orl, Method::Hb, Method::Sb, Method::Srl];

    pub fn name(self) -> &'static str {
        match self {
            Method::Orl => "orl",
            Method::Hb => "hb",
            Method::Sb => "sb",
            Method::Srl => "srl",
        }
    }

    /// Whether execution looks at a skill's effect and plans what follows from what it saw
    /// (and plans again after a missed grasp).
    pub fn observes_effects(self) -> bool {
        match self {
            Method::Orl | Method::Srl => true,
            Method::Hb | Method::Sb => false,
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown method `{0}` (known: orl, hb, sb, srl)")]
pub struct UnknownMethod(pub String);

impl FromStr for Method {
    type Err = UnknownMethod;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| UnknownMethod(s.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_method_reads_back_from_its_name_and_others_are_refused() {
        for m in Method::ALL {
            assert_eq!(m.name().parse::<Method>(), Ok(m));
            assert_eq!(m.name().to_uppercase().parse::<Method>(), Ok(m));
        }
        let e = "srl2".parse::<Method>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown method `srl2` (known: orl, hb, sb, srl)"
        );
    }
}
