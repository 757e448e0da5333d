//! A regression suite as written (`hil/*.toml`) and checked before any run starts: every
//! case's scenario loads, its skills are bundles, its faults parse, its bounds are numbers.
//!
//! ```toml
//! name = "smoke"
//! description = "..."
//! [defaults]              # for every case (a case's own values win)
//! time_limit = 150.0      # the planner's budget, s
//! timeout = 600.0         # the whole run's, s
//! skills = []             # bundle folders
//! method = "orl"
//! [defaults.expect]
//! goal = true             # the goal is met (false: the run must fail, with `cause` if given)
//! planning_s = 10.0       # planning time of the run, at most, s
//! execution_s = 200.0     # execution time, at most, s
//! tracking_error_rad = 0.05  # largest |commanded - measured| of a joint, at most
//! speed_ratio = 1.0       # fastest joint / its velocity limit, at most
//! reflex = false          # whether a reflex is allowed
//! ticks_lost = 500        # simulation: 1 kHz ticks lost, at most
//! [[case]]
//! name = "pick-place, frames dropped"
//! scenario = "scenarios/pick-place.toml"
//! seeds = [1]
//! faults = ["camera-drop:0.3"]
//! ```

use std::path::{Path, PathBuf};

use orl_domain::method::Method;
use serde::Deserialize;

use crate::run_command::fault::Fault;
use crate::run_command::outcome::{FailureCause, RunReport};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SuiteFile {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    defaults: CaseFields,
    #[serde(rename = "case")]
    cases: Vec<CaseFile>,
}

/// What a case and the defaults may both say.
#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseFields {
    time_limit: Option<f64>,
    timeout: Option<f64>,
    skills: Option<Vec<PathBuf>>,
    method: Option<String>,
    expect: Option<ExpectFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseFile {
    name: String,
    scenario: PathBuf,
    seeds: Vec<u64>,
    #[serde(default)]
    faults: Vec<String>,
    #[serde(flatten)]
    fields: CaseFields,
}

#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ExpectFile {
    goal: Option<bool>,
    cause: Option<FailureCause>,
    planning_s: Option<f64>,
    execution_s: Option<f64>,
    tracking_error_rad: Option<f64>,
    speed_ratio: Option<f64>,
    reflex: Option<bool>,
    ticks_lost: Option<u64>,
}

impl ExpectFile {
    /// `self` over `base`, field by field.
    fn over(&self, base: &ExpectFile) -> ExpectFile {
        ExpectFile {
            goal: self.goal.or(base.goal),
            cause: self.cause.or(base.cause),
            planning_s: self.planning_s.or(base.planning_s),
            execution_s: self.execution_s.or(base.execution_s),
            tracking_error_rad: self.tracking_error_rad.or(base.tracking_error_rad),
            speed_ratio: self.speed_ratio.or(base.speed_ratio),
            reflex: self.reflex.or(base.reflex),
            ticks_lost: self.ticks_lost.or(base.ticks_lost),
        }
    }
}

/// What a run of a case must show.
#[derive(Debug, Clone, PartialEq)]
pub struct Expect {
    /// The goal is met; `false`: the run must fail (with `cause`, when given).
    pub goal: bool,
    pub cause: Option<FailureCause>,
    pub planning_s: Option<f64>,
    pub execution_s: Option<f64>,
    pub tracking_error_rad: Option<f64>,
    /// Default 1: no joint beyond its velocity limit.
    pub speed_ratio: f64,
    /// Default false: a reflex is a regression.
    pub reflex: bool,
    pub ticks_lost: Option<u64>,
}

#[derive(Debug, Clone)]
pub struct Case {
    pub name: String,
    pub scenario: PathBuf,
    pub seeds: Vec<u64>,
    pub skills: Vec<PathBuf>,
    pub method: Method,
    pub faults: Vec<Fault>,
    pub time_limit: f64,
    pub timeout: f64,
    pub expect: Expect,
}

#[derive(Debug, Clone)]
pub struct Suite {
    pub name: String,
    pub description: String,
    pub cases: Vec<Case>,
}

impl Suite {
    /// Reads and checks `path`; every error names the file, the case and the field.
    pub fn load(path: &Path) -> anyhow::Result<Suite> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("{}: cannot read the suite: {e}", path.display()))?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> anyhow::Result<Suite> {
        let file: SuiteFile = toml::from_str(text)
            .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.to_string().trim_end()))?;
        let at = |case: &str, field: &str| format!("{}: case {case:?}: {field}", path.display());
        anyhow::ensure!(
            !file.name.is_empty() && !file.name.contains('/'),
            "{}: name {:?} must be a non-empty file name",
            path.display(),
            file.name
        );
        anyhow::ensure!(!file.cases.is_empty(), "{}: no [[case]]", path.display());
        let base_expect = file.defaults.expect.clone().unwrap_or_default();
        let mut cases = Vec::new();
        for c in file.cases {
            anyhow::ensure!(
                !cases.iter().any(|k: &Case| k.name == c.name),
                "{}: two cases are named {:?}",
                path.display(),
                c.name
            );
            anyhow::ensure!(!c.seeds.is_empty(), "{}: no seed", at(&c.name, "seeds"));
            orl_scenario::Scenario::load(&c.scenario)
                .map_err(|e| anyhow::anyhow!("{}: {e:#}", at(&c.name, "scenario")))?;
            let skills = c
                .fields
                .skills
                .clone()
                .or_else(|| file.defaults.skills.clone())
                .unwrap_or_default();
            for s in &skills {
                anyhow::ensure!(
                    s.join("skill.toml").is_file(),
                    "{}: {} has no skill.toml",
                    at(&c.name, "skills"),
                    s.display()
                );
            }
            let method = match c.fields.method.as_ref().or(file.defaults.method.as_ref()) {
                None => Method::Orl,
                Some(m) => m
                    .parse::<Method>()
                    .map_err(|e| anyhow::anyhow!("{}: {e}", at(&c.name, "method")))?,
            };
            let faults = c
                .faults
                .iter()
                .map(|f| f.parse::<Fault>())
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| anyhow::anyhow!("{}: {e}", at(&c.name, "faults")))?;
            let seconds = |v: Option<f64>, base: Option<f64>, default: f64, field: &str| {
                let v = v.or(base).unwrap_or(default);
                anyhow::ensure!(
                    v.is_finite() && v > 0.0,
                    "{}: {v} must be a positive number of seconds",
                    at(&c.name, field)
                );
                Ok(v)
            };
            let time_limit = seconds(
                c.fields.time_limit,
                file.defaults.time_limit,
                150.0,
                "time_limit",
            )?;
            let timeout = seconds(c.fields.timeout, file.defaults.timeout, 900.0, "timeout")?;
            let e = c
                .fields
                .expect
                .clone()
                .unwrap_or_default()
                .over(&base_expect);
            for (field, v) in [
                ("expect.planning_s", e.planning_s),
                ("expect.execution_s", e.execution_s),
                ("expect.tracking_error_rad", e.tracking_error_rad),
                ("expect.speed_ratio", e.speed_ratio),
            ] {
                if let Some(v) = v {
                    anyhow::ensure!(
                        v.is_finite() && v > 0.0,
                        "{}: {v} must be a positive number",
                        at(&c.name, field)
                    );
                }
            }
            let goal = e.goal.unwrap_or(true);
            anyhow::ensure!(
                !(goal && e.cause.is_some()),
                "{}: a cause of failure is expected of a run whose goal is expected met",
                at(&c.name, "expect.cause")
            );
            cases.push(Case {
                name: c.name,
                scenario: c.scenario,
                seeds: c.seeds,
                skills,
                method,
                faults,
                time_limit,
                timeout,
                expect: Expect {
                    goal,
                    cause: e.cause,
                    planning_s: e.planning_s,
                    execution_s: e.execution_s,
                    tracking_error_rad: e.tracking_error_rad,
                    speed_ratio: e.speed_ratio.unwrap_or(1.0),
                    reflex: e.reflex.unwrap_or(false),
                    ticks_lost: e.ticks_lost,
                },
            });
        }
        Ok(Suite {
            name: file.name,
            description: file.description,
            cases,
        })
    }
}

impl Expect {
    /// Every way `r` falls short of what is expected; empty when it does not.
    pub fn judge(&self, r: &RunReport) -> Vec<String> {
        let mut out = Vec::new();
        match (&r.failure, self.goal) {
            (Some(f), true) => out.push(format!(
                "goal not met ({}): {}",
                f.cause.name(),
                f.message.lines().next().unwrap_or_default()
            )),
            (None, false) => out.push("the goal was met, and a failure was expected".to_owned()),
            (Some(f), false) => {
                if let Some(cause) = self.cause
                    && f.cause != cause
                {
                    out.push(format!(
                        "failed by {}, and {} was expected: {}",
                        f.cause.name(),
                        cause.name(),
                        f.message.lines().next().unwrap_or_default()
                    ));
                }
            }
            (None, true) => {}
        }
        let bound = |out: &mut Vec<String>, what: &str, v: Option<f64>, max: Option<f64>| {
            if let (Some(v), Some(max)) = (v, max)
                && v > max
            {
                out.push(format!("{what} {v:.3} over its bound {max}"));
            }
        };
        bound(
            &mut out,
            "planning time, s,",
            r.planning_time_s,
            self.planning_s,
        );
        bound(
            &mut out,
            "execution time, s,",
            r.execution_s,
            self.execution_s,
        );
        match &r.arm {
            Some(arm) => {
                bound(
                    &mut out,
                    &format!("tracking error of joint {}, rad,", arm.peak_tracking_joint),
                    Some(arm.peak_tracking_error_rad),
                    self.tracking_error_rad,
                );
                bound(
                    &mut out,
                    "peak joint speed / limit",
                    Some(arm.peak_speed_ratio),
                    Some(self.speed_ratio),
                );
                if let Some(v) = &arm.position_violation {
                    out.push(format!("a joint left its range: {v}"));
                }
                if arm.states == 0 {
                    out.push("no arm state was measured".to_owned());
                }
            }
            None => out.push("the run measured nothing of the arm".to_owned()),
        }
        if !self.reflex
            && let Some(reflex) = &r.reflex
        {
            out.push(format!("reflex: {reflex}"));
        }
        if let (Some(lost), Some(max)) = (r.ticks_lost, self.ticks_lost)
            && lost > max
        {
            out.push(format!("{lost} ticks lost, over its bound {max}"));
        }
        // A fault the run was to fire and never did leaves the case untested.
        for f in &r.faults {
            let fired_by_run = f
                .fault
                .parse::<Fault>()
                .is_ok_and(|fault| fault.fired_by_the_run());
            if fired_by_run && f.fired_at_s.is_none() {
                out.push(format!("the fault {} never fired: {}", f.fault, f.detail));
            } else if f.refused.is_some() {
                out.push(format!("the fault {}: {}", f.fault, f.detail));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_command::outcome::{ArmFigures, FaultReport, RunFailure};

    fn root() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    fn parse(text: &str) -> anyhow::Result<Suite> {
        let text = text.replace(
            "SCENARIO",
            &root()
                .join("scenarios/pick-place.toml")
                .display()
                .to_string(),
        );
        Suite::parse(&text, Path::new("hil/test.toml"))
    }

    const GOOD: &str = r#"
name = "t"
[defaults]
time_limit = 30.0
[defaults.expect]
planning_s = 10.0
tracking_error_rad = 0.05
[[case]]
name = "plain"
scenario = "SCENARIO"
seeds = [1, 2]
[[case]]
name = "killed"
scenario = "SCENARIO"
seeds = [1]
faults = ["kill:orl-executive"]
time_limit = 20.0
[case.expect]
goal = false
cause = "process-died"
"#;

    #[test]
    fn a_suite_takes_its_defaults_where_a_case_is_silent() {
        let s = parse(GOOD).unwrap();
        assert_eq!(s.cases.len(), 2);
        let (plain, killed) = (&s.cases[0], &s.cases[1]);
        assert_eq!(plain.time_limit, 30.0);
        assert_eq!(killed.time_limit, 20.0);
        assert_eq!(plain.timeout, 900.0);
        assert!(plain.expect.goal && !killed.expect.goal);
        assert_eq!(killed.expect.cause, Some(FailureCause::ProcessDied));
        assert_eq!(killed.expect.planning_s, Some(10.0));
        assert_eq!(plain.expect.speed_ratio, 1.0);
        assert!(!plain.expect.reflex);
        assert_eq!(killed.faults[0].to_string(), "kill:orl-executive");
    }

    #[test]
    fn bad_suites_are_refused_naming_the_case_and_field() {
        for (change, says) in [
            (
                ("seeds = [1, 2]", "seeds = []"),
                "case \"plain\": seeds: no seed",
            ),
            (
                ("seeds = [1, 2]", "seeds = [1]\nspeed = 3"),
                "unknown field `speed`",
            ),
            (
                ("faults = [\"kill:orl-executive\"]", "faults = [\"kill\"]"),
                "case \"killed\": faults: fault \"kill\"",
            ),
            (
                ("time_limit = 20.0", "time_limit = -1.0"),
                "time_limit: -1 must be a positive",
            ),
            (
                ("cause = \"process-died\"", "cause = \"boredom\""),
                "unknown variant `boredom`",
            ),
            (
                ("goal = false", "goal = true"),
                "expect.cause: a cause of failure",
            ),
            (
                ("name = \"killed\"", "name = \"plain\""),
                "two cases are named \"plain\"",
            ),
            (
                ("tracking_error_rad = 0.05", "tracking_error_rad = 0.0"),
                "expect.tracking_error_rad: 0 must be a positive",
            ),
        ] {
            let text = GOOD.replacen(change.0, change.1, 1);
            let e = format!("{:#}", parse(&text).unwrap_err());
            assert!(e.contains("hil/test.toml"), "{e}");
            assert!(e.contains(says), "{change:?}: {e}");
        }
        let e = format!(
            "{:#}",
            Suite::parse(
                &GOOD.replace("SCENARIO", "nowhere.toml"),
                Path::new("s.toml")
            )
            .unwrap_err()
        );
        assert!(
            e.contains("case \"plain\": scenario") && e.contains("nowhere.toml"),
            "{e}"
        );
    }

    fn report(failure: Option<RunFailure>) -> RunReport {
        let mut r = RunReport::new("pick-place", 1, "sim");
        r.failure = failure;
        r.planning_time_s = Some(2.0);
        r.arm = Some(ArmFigures {
            states: 1000,
            paired: 990,
            peak_tracking_error_rad: 0.01,
            peak_tracking_joint: 2,
            peak_speed_ratio: 0.5,
            ..Default::default()
        });
        r
    }

    #[test]
    fn a_run_is_judged_by_every_expectation() {
        let s = parse(GOOD).unwrap();
        let (plain, killed) = (&s.cases[0].expect, &s.cases[1].expect);
        assert!(plain.judge(&report(None)).is_empty());
        let died = RunFailure::new(FailureCause::ProcessDied, "orl-executive died");
        assert!(killed.judge(&report(Some(died.clone()))).is_empty());
        assert_eq!(plain.judge(&report(Some(died))).len(), 1);
        let grasp = RunFailure::new(FailureCause::Grasp, "held nothing");
        assert!(killed.judge(&report(Some(grasp)))[0].contains("process died was expected"));
        assert!(killed.judge(&report(None))[0].contains("a failure was expected"));

        let mut r = report(None);
        r.planning_time_s = Some(12.0);
        r.reflex = Some("joint 4 velocity".into());
        if let Some(arm) = &mut r.arm {
            arm.peak_tracking_error_rad = 0.2;
            arm.peak_speed_ratio = 1.1;
            arm.position_violation = Some("joint 4 at -0.05 rad".into());
        }
        r.faults.push(FaultReport {
            fault: "kill:orl-camera".into(),
            fired_at_s: None,
            detail: "its moment never came".into(),
            refused: None,
        });
        r.faults.push(FaultReport {
            fault: "displace:cup,0.03,0".into(),
            fired_at_s: Some(20.0),
            detail: "orl-sim refused it: cup is held".into(),
            refused: Some("cup is held".into()),
        });
        let found = plain.judge(&r).join("\n");
        for says in [
            "planning time, s, 12.000 over its bound 10",
            "tracking error of joint 2, rad, 0.200 over its bound 0.05",
            "peak joint speed / limit 1.100 over its bound 1",
            "a joint left its range",
            "reflex: joint 4 velocity",
            "the fault kill:orl-camera never fired",
            "the fault displace:cup,0.03,0: orl-sim refused it: cup is held",
        ] {
            assert!(found.contains(says), "{says}:\n{found}");
        }
        let mut r = report(None);
        r.arm = None;
        assert_eq!(plain.judge(&r), vec!["the run measured nothing of the arm"]);
    }
}
