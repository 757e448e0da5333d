//! Fault injection of `orl run --fault` (what `orl hil` suites ask for): each fault is either
//! given to the process that carries it out (orl-camera drops, delays or noises frames;
//! orl-sim knocks grasps) or fired by the run itself at the moment it names (a process killed
//! once the arm moves under a plan; an object displaced in orl-sim once a skill's step moves
//! the arm). Every fault is checked against the graph and the scene before anything starts.

use std::fmt;
use std::str::FromStr;

use orl_launcher::Graph;
use orl_scenario::SceneInstance;
use serde::{Deserialize, Serialize};

use super::Backend;

/// One fault to inject, as written after `--fault` (and in a suite's `faults`).
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// `camera-drop:P`: orl-camera drops each frame with probability P.
    CameraDrop { probability: f64 },
    /// `camera-delay:MS`: orl-camera publishes each frame MS ms late (a frame then older than
    /// orl-camera's frame age limit, 100 ms by default, is not published at all).
    CameraDelay { ms: u64 },
    /// `depth-noise:SIGMA,EVERY,FOR`: every EVERY s, for FOR s, orl-camera adds Gaussian
    /// noise of SIGMA m to every valid depth pixel.
    DepthNoise {
        sigma_m: f64,
        every_s: f64,
        for_s: f64,
    },
    /// `knock-grasp:N` (simulation): orl-sim knocks the object out of the first N grasps.
    KnockGrasps { count: u32 },
    /// `kill:PROCESS`: SIGKILL to the graph's process once the arm first moves under a plan.
    Kill { process: String },
    /// `displace:OBJECT,DX,DY` (simulation): orl-sim moves the object by (DX, DY) m on its
    /// table once the arm first moves under a skill's step.
    Displace { object: String, offset: [f64; 2] },
}

const FORMS: &str = "camera-drop:P, camera-delay:MS, depth-noise:SIGMA_M,EVERY_S,FOR_S, \
                     knock-grasp:N, kill:PROCESS, displace:OBJECT,DX_M,DY_M";

impl FromStr for Fault {
    type Err = String;

    fn from_str(spec: &str) -> Result<Self, String> {
        let (kind, args) = spec
            .split_once(':')
            .ok_or_else(|| format!("fault {spec:?}: expected KIND:ARGS, one of {FORMS}"))?;
        let parts: Vec<&str> = args.split(',').map(str::trim).collect();
        let arity = |n: usize| -> Result<(), String> {
            if parts.len() == n && parts.iter().all(|p| !p.is_empty()) {
                Ok(())
            } else {
                Err(format!(
                    "fault {spec:?}: {kind} takes {n} value(s), got {:?}",
                    args
                ))
            }
        };
        let number = |text: &str, what: &str| -> Result<f64, String> {
            text.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("fault {spec:?}: {what} {text:?} is not a number"))
        };
        let positive = |text: &str, what: &str| -> Result<f64, String> {
            let v = number(text, what)?;
            if v > 0.0 {
                Ok(v)
            } else {
                Err(format!("fault {spec:?}: {what} {v} must be positive"))
            }
        };
        match kind {
            "camera-drop" => {
                arity(1)?;
                let p = number(parts[0], "the probability")?;
                if !(0.0..1.0).contains(&p) {
                    return Err(format!(
                        "fault {spec:?}: the probability {p} must be in [0, 1)"
                    ));
                }
                Ok(Fault::CameraDrop { probability: p })
            }
            "camera-delay" => {
                arity(1)?;
                let ms = parts[0]
                    .parse::<u64>()
                    .ok()
                    .filter(|&ms| (1..=2000).contains(&ms))
                    .ok_or_else(|| {
                        format!(
                            "fault {spec:?}: the delay {:?} must be a whole number of ms, 1 to \
                             2000",
                            parts[0]
                        )
                    })?;
                Ok(Fault::CameraDelay { ms })
            }
            "depth-noise" => {
                arity(3)?;
                let sigma_m = positive(parts[0], "sigma")?;
                let every_s = positive(parts[1], "the period")?;
                let for_s = positive(parts[2], "the burst's length")?;
                if for_s > every_s {
                    return Err(format!(
                        "fault {spec:?}: a burst of {for_s} s does not fit in its period of \
                         {every_s} s"
                    ));
                }
                Ok(Fault::DepthNoise {
                    sigma_m,
                    every_s,
                    for_s,
                })
            }
            "knock-grasp" => {
                arity(1)?;
                let count = parts[0]
                    .parse::<u32>()
                    .ok()
                    .filter(|&n| n > 0)
                    .ok_or_else(|| {
                        format!(
                            "fault {spec:?}: the count {:?} must be a whole number above 0",
                            parts[0]
                        )
                    })?;
                Ok(Fault::KnockGrasps { count })
            }
            "kill" => {
                arity(1)?;
                Ok(Fault::Kill {
                    process: parts[0].to_owned(),
                })
            }
            "displace" => {
                arity(3)?;
                let dx = number(parts[1], "dx")?;
                let dy = number(parts[2], "dy")?;
                if dx.hypot(dy) > 0.5 {
                    return Err(format!(
                        "fault {spec:?}: a displacement of {:.2} m is more than a nudge (at \
                         most 0.5 m)",
                        dx.hypot(dy)
                    ));
                }
                Ok(Fault::Displace {
                    object: parts[0].to_owned(),
                    offset: [dx, dy],
                })
            }
            _ => Err(format!(
                "fault {spec:?}: unknown kind {kind:?}; one of {FORMS}"
            )),
        }
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fault::CameraDrop { probability } => write!(f, "camera-drop:{probability}"),
            Fault::CameraDelay { ms } => write!(f, "camera-delay:{ms}"),
            Fault::DepthNoise {
                sigma_m,
                every_s,
                for_s,
            } => write!(f, "depth-noise:{sigma_m},{every_s},{for_s}"),
            Fault::KnockGrasps { count } => write!(f, "knock-grasp:{count}"),
            Fault::Kill { process } => write!(f, "kill:{process}"),
            Fault::Displace { object, offset } => {
                write!(f, "displace:{object},{},{}", offset[0], offset[1])
            }
        }
    }
}

impl Fault {
    /// Whether the run fires it (rather than a process of the graph carrying it out).
    pub fn fired_by_the_run(&self) -> bool {
        matches!(self, Fault::Kill { .. } | Fault::Displace { .. })
    }
}

/// What became of one fault of the run, as its report says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultReport {
    pub fault: String,
    /// Since the run's start, when the run fired it; `None` for a fault a process carries
    /// out throughout, or one whose moment never came.
    pub fired_at_s: Option<f64>,
    /// What happened (the pid killed, the request orl-sim refused, ...).
    pub detail: String,
    /// orl-sim's reason, when it refused what the run asked of it (a displacement).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refused: Option<String>,
}

/// The graph's process that carries `fault` out, the one that starts `binary`.
fn carrier<'g>(
    graph: &'g mut Graph,
    binary: &str,
    fault: &Fault,
) -> anyhow::Result<&'g mut orl_launcher::ProcessSpec> {
    let path = graph.path.display().to_string();
    graph.process_of_binary_mut(binary).ok_or_else(|| {
        anyhow::anyhow!("--fault {fault}: the graph {path} runs no {binary} to carry it out")
    })
}

/// Checks every fault against the run (backend, graph, scene) and gives the graph's
/// processes the ones they carry out. Nothing has started yet: an error here moves nothing.
pub fn apply(
    faults: &[Fault],
    backend: Backend,
    graph: &mut Graph,
    scene: &SceneInstance,
    seed: u64,
) -> anyhow::Result<()> {
    let mut camera_seeded = false;
    for fault in faults {
        let same = faults
            .iter()
            .filter(|f| std::mem::discriminant(*f) == std::mem::discriminant(fault))
            .count();
        anyhow::ensure!(
            same == 1,
            "--fault {fault}: a run takes one fault of each kind"
        );
        let simulated = |what: &str| -> anyhow::Result<()> {
            anyhow::ensure!(
                backend.simulates_world(),
                "--fault {fault}: {what} exists in the simulation backends only"
            );
            Ok(())
        };
        let camera_args = match fault {
            Fault::CameraDrop { probability } => {
                Some(vec!["--drop-frames".to_owned(), probability.to_string()])
            }
            Fault::CameraDelay { ms } => Some(vec!["--delay-frames-ms".to_owned(), ms.to_string()]),
            Fault::DepthNoise {
                sigma_m,
                every_s,
                for_s,
            } => Some(vec![
                "--depth-noise-bursts".to_owned(),
                format!("{sigma_m},{every_s},{for_s}"),
            ]),
            _ => None,
        };
        if let Some(mut args) = camera_args {
            let camera = carrier(graph, "orl-camera", fault)?;
            if !camera_seeded {
                // The run's seed makes its frame drops and noise the same on a rerun.
                args.extend(["--fault-seed".to_owned(), seed.to_string()]);
                camera_seeded = true;
            }
            camera.args.extend(args);
            continue;
        }
        match fault {
            Fault::KnockGrasps { count } => {
                simulated("knocking a grasp")?;
                carrier(graph, "orl-sim", fault)?
                    .args
                    .extend(["--knock-grasps".to_owned(), count.to_string()]);
            }
            Fault::Kill { process } => {
                anyhow::ensure!(
                    graph.processes.iter().any(|p| &p.name == process),
                    "--fault {fault}: the graph {} has no process {process:?} (it has {})",
                    graph.path.display(),
                    graph
                        .processes
                        .iter()
                        .map(|p| p.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            Fault::Displace { object, .. } => {
                simulated("displacing an object")?;
                carrier(graph, "orl-sim", fault)?;
                anyhow::ensure!(
                    scene.objects.iter().any(|o| &o.name == object),
                    "--fault {fault}: the scenario {} has no object {object:?} (it has {})",
                    scene.scenario,
                    scene
                        .objects
                        .iter()
                        .map(|o| o.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            _ => unreachable!("camera faults are handled above"),
        }
    }
    Ok(())
}

/// The faults the run fires itself, and what became of each.
pub struct Triggers {
    /// The process to kill, and its report's index.
    kill: Option<(usize, String)>,
    /// The object to displace and by how much, and its report's index.
    displace: Option<(usize, String, [f64; 2])>,
    /// The displacement's report index and request id, until orl-sim's status answers it.
    awaiting: Option<(usize, u64)>,
    /// One per fault of the run, in the order given.
    pub reports: Vec<FaultReport>,
}

/// Faster than this the arm moves under a plan, rad/s (any joint).
pub const MOVING: f64 = 0.05;

impl Triggers {
    pub fn new(faults: &[Fault]) -> Self {
        let mut t = Triggers {
            kill: None,
            displace: None,
            awaiting: None,
            reports: Vec::new(),
        };
        for (i, f) in faults.iter().enumerate() {
            match f {
                Fault::Kill { process } => t.kill = Some((i, process.clone())),
                Fault::Displace { object, offset } => {
                    t.displace = Some((i, object.clone(), *offset))
                }
                _ => {}
            }
            t.reports.push(FaultReport {
                fault: f.to_string(),
                fired_at_s: None,
                detail: if f.fired_by_the_run() {
                    "its moment never came".to_owned()
                } else {
                    "carried out by its process throughout the run".to_owned()
                },
                refused: None,
            });
        }
        t
    }

    /// Whether a displacement is to be fired (the run then opens orl-sim's request port).
    pub fn displaces(&self) -> bool {
        self.displace.is_some()
    }

    /// The process to kill now (with its report's index), if the arm moves under a plan and
    /// one is due.
    pub fn kill_due(&mut self, moving: bool) -> Option<(usize, String)> {
        if moving { self.kill.take() } else { None }
    }

    /// The displacement to fire now (with its report's index), if the arm moves under a
    /// skill's step and one is due.
    pub fn displace_due(&mut self, moving_in_skill: bool) -> Option<(usize, String, [f64; 2])> {
        if moving_in_skill {
            self.displace.take()
        } else {
            None
        }
    }

    /// The fault of report `index` fired at `at_s`, with what happened.
    pub fn fired(&mut self, index: usize, at_s: f64, detail: String) {
        let r = &mut self.reports[index];
        r.fired_at_s = Some(at_s);
        r.detail = detail;
    }

    /// The fault of report `index` sent orl-sim request `id`; its status will answer it.
    pub fn await_request(&mut self, index: usize, id: u64) {
        self.awaiting = Some((index, id));
    }

    /// Takes one of orl-sim's statuses: the answer to the displacement, once it names its id.
    pub fn take_status(&mut self, last_request: u64, accepted: bool, error: &str) {
        let Some((index, id)) = self.awaiting else {
            return;
        };
        if id != last_request {
            return;
        }
        self.awaiting = None;
        let r = &mut self.reports[index];
        if accepted {
            r.detail.push_str("; orl-sim moved it");
        } else {
            tracing::warn!("fault {}: orl-sim refused it: {error}", r.fault);
            r.detail = format!("orl-sim refused it: {error}");
            r.refused = Some(error.to_owned());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_form_reads_back_as_written() {
        for spec in [
            "camera-drop:0.3",
            "camera-delay:150",
            "depth-noise:0.01,5,1",
            "knock-grasp:1",
            "kill:orl-perception",
            "displace:cup,0.05,-0.02",
        ] {
            let fault: Fault = spec.parse().unwrap();
            assert_eq!(fault.to_string(), spec);
        }
    }

    #[test]
    fn bad_faults_are_refused_with_the_value() {
        for (spec, says) in [
            ("camera-drop", "expected KIND:ARGS"),
            ("camera-drop:1.0", "must be in [0, 1)"),
            ("camera-drop:x", "\"x\" is not a number"),
            ("camera-delay:0", "1 to 2000"),
            ("camera-delay:2001", "1 to 2000"),
            ("depth-noise:0.01,1,5", "does not fit"),
            ("depth-noise:0.01,1", "takes 3 value(s)"),
            ("knock-grasp:-1", "above 0"),
            ("displace:cup,0.6,0", "more than a nudge"),
            ("kill:", "takes 1 value(s)"),
            ("wobble:1", "unknown kind \"wobble\""),
        ] {
            let e = spec.parse::<Fault>().unwrap_err();
            assert!(e.contains(says), "{spec}: {e}");
        }
    }

    #[test]
    fn a_run_fired_fault_fires_once_at_its_moment() {
        let faults: Vec<Fault> = ["kill:orl-camera", "displace:cup,0.05,0", "camera-drop:0.2"]
            .iter()
            .map(|s| s.parse().unwrap())
            .collect();
        let mut t = Triggers::new(&faults);
        assert!(t.displaces());
        assert_eq!(t.kill_due(false), None);
        assert_eq!(t.kill_due(true), Some((0, "orl-camera".to_owned())));
        assert_eq!(t.kill_due(true), None);
        assert_eq!(t.displace_due(false), None);
        assert_eq!(
            t.displace_due(true),
            Some((1, "cup".to_owned(), [0.05, 0.0]))
        );
        assert_eq!(t.displace_due(true), None);
        t.fired(0, 12.5, "killed pid 7".to_owned());
        t.await_request(1, 9);
        t.take_status(8, false, "earlier request");
        t.take_status(9, false, "cup is in the hand");
        assert_eq!(t.reports[0].fired_at_s, Some(12.5));
        assert_eq!(
            t.reports[1].detail,
            "orl-sim refused it: cup is in the hand"
        );
        assert_eq!(t.reports[1].refused.as_deref(), Some("cup is in the hand"));
        assert_eq!(
            t.reports[2].detail,
            "carried out by its process throughout the run"
        );
    }
}
