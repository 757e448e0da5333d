//! What the arm did over a run, measured from the stack's own topics (the executive mirrors
//! every cycle's measured state and the command it sent, whatever the backend): how far the
//! measured joints trailed the commanded ones, the fastest joint against its limit, and any
//! joint outside its range. A thread of its own drains the recorder-sized buffers (a quarter
//! second at 1 kHz) every few milliseconds, so the run's 20 Hz loop never stalls it.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use orl_messages::services::{JOINT_COMMAND, ROBOT_STATE};
use orl_messages::{CommandMode, Ipc, JOINTS, JointCommand, RobotState};
use orl_robot_model::limits::JointLimits;
use serde::{Deserialize, Serialize};

/// How often the thread drains its subscribers (well inside the 256 ms their buffers hold).
const POLL: Duration = Duration::from_millis(10);
/// One point of the tracking-error series per this much time, s.
const SERIES_STEP_S: f64 = 0.1;
/// A command further than this before a state is not the one it followed, ns.
const PAIR_WINDOW_NS: u64 = 5_000_000;

/// The arm over a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ArmFigures {
    /// Measured states received.
    pub states: u64,
    /// States paired with the position command that preceded them.
    pub paired: u64,
    /// States the executive published that never arrived (sequence gaps).
    pub states_missed: u64,
    /// Largest |commanded - measured| of any joint, rad, and that joint (from 1).
    pub peak_tracking_error_rad: f64,
    pub peak_tracking_joint: usize,
    /// Root mean square over paired states of the largest joint error, rad.
    pub rms_tracking_error_rad: f64,
    /// Highest |dq| / velocity limit over all joints and states.
    pub peak_speed_ratio: f64,
    /// First state outside a joint's range: "joint J at Q rad".
    pub position_violation: Option<String>,
    /// (s since the first state, largest joint error in that step, rad), one point per
    /// 0.1 s with a paired state: what `orl hil` plots.
    pub tracking_series: Vec<[f64; 2]>,
}

pub struct ArmWatch {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<ArmFigures>,
}

impl ArmWatch {
    /// Opens the watch's node in `namespace` and starts draining; the ports exist when this
    /// returns, so nothing the executive publishes afterwards is missed.
    pub fn start(namespace: &str) -> anyhow::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let namespace = namespace.to_owned();
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("arm-watch".into())
            .spawn(move || {
                let ports = (|| -> Result<_, orl_messages::IpcError> {
                    let ipc = Ipc::builder("orl-run-arm").namespace(&namespace).open()?;
                    let states = ipc.recording_subscriber(&ROBOT_STATE)?;
                    let commands = ipc.recording_subscriber(&JOINT_COMMAND)?;
                    Ok((ipc, states, commands))
                })();
                let (_ipc, states, commands) = match ports {
                    Ok(p) => {
                        let _ = ready_tx.send(Ok(()));
                        p
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return ArmFigures::default();
                    }
                };
                let mut tally = Tally::new(JointLimits::panda());
                while !flag.load(Ordering::Relaxed) {
                    while let Ok(Some(c)) = commands.receive() {
                        tally.command(c.payload());
                    }
                    while let Ok(Some(s)) = states.receive() {
                        tally.state(s.payload());
                    }
                    std::thread::sleep(POLL);
                }
                tally.finish()
            })?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self { stop, thread }),
            Ok(Err(e)) => Err(anyhow::anyhow!("the arm watch's ports: {e}")),
            Err(_) => Err(anyhow::anyhow!("the arm watch's thread ended at start")),
        }
    }

    /// Stops the thread after its last drain and gives what it measured.
    pub fn finish(self) -> ArmFigures {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_default()
    }
}

/// The figures, sample by sample (no IPC: tested alone).
struct Tally {
    limits: JointLimits,
    figures: ArmFigures,
    /// Position commands not yet older than every state still to come.
    commands: VecDeque<(u64, [f64; JOINTS])>,
    square_sum: f64,
    first_ns: Option<u64>,
    last_sequence: Option<u64>,
    /// The series point being gathered: its step index and largest error.
    bucket: Option<(u64, f64)>,
}

impl Tally {
    fn new(limits: JointLimits) -> Self {
        Self {
            limits,
            figures: ArmFigures::default(),
            commands: VecDeque::new(),
            square_sum: 0.0,
            first_ns: None,
            last_sequence: None,
            bucket: None,
        }
    }

    fn command(&mut self, c: &JointCommand) {
        if c.mode != CommandMode::Position {
            return;
        }
        self.commands.push_back((c.time_ns, c.values));
        // Half a second of commands is far more than any state waits for.
        while self.commands.len() > 512 {
            self.commands.pop_front();
        }
    }

    fn state(&mut self, s: &RobotState) {
        let f = &mut self.figures;
        f.states += 1;
        if let Some(last) = self.last_sequence
            && s.sequence > last + 1
        {
            f.states_missed += s.sequence - last - 1;
        }
        self.last_sequence = Some(s.sequence);
        for j in 0..JOINTS {
            f.peak_speed_ratio = f
                .peak_speed_ratio
                .max(s.dq[j].abs() / self.limits.velocity[j]);
        }
        if f.position_violation.is_none()
            && let Some((j, q)) = self.limits.first_violation(&s.q)
        {
            f.position_violation = Some(format!("joint {} at {q:.4} rad", j + 1));
        }
        let first = *self.first_ns.get_or_insert(s.time_ns);
        // The newest command meant for a time at or before this state's: the one the arm
        // was following when it was measured.
        while self.commands.len() > 1 && self.commands[1].0 <= s.time_ns {
            self.commands.pop_front();
        }
        let Some(&(t, q_d)) = self.commands.front() else {
            return;
        };
        if t > s.time_ns || s.time_ns - t > PAIR_WINDOW_NS {
            return;
        }
        let (joint, error) = (0..JOINTS)
            .map(|j| (j, (q_d[j] - s.q[j]).abs()))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        f.paired += 1;
        self.square_sum += error * error;
        if error > f.peak_tracking_error_rad {
            f.peak_tracking_error_rad = error;
            f.peak_tracking_joint = joint + 1;
        }
        let step = ((s.time_ns - first) as f64 * 1e-9 / SERIES_STEP_S) as u64;
        match &mut self.bucket {
            Some((k, e)) if *k == step => *e = e.max(error),
            bucket => {
                if let Some((k, e)) = bucket.take() {
                    f.tracking_series.push([k as f64 * SERIES_STEP_S, e]);
                }
                *bucket = Some((step, error));
            }
        }
    }

    fn finish(mut self) -> ArmFigures {
        if let Some((k, e)) = self.bucket.take() {
            self.figures
                .tracking_series
                .push([k as f64 * SERIES_STEP_S, e]);
        }
        if self.figures.paired > 0 {
            self.figures.rms_tracking_error_rad =
                (self.square_sum / self.figures.paired as f64).sqrt();
        }
        self.figures
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(sequence: u64, time_ns: u64, q0: f64, dq0: f64) -> RobotState {
        let mut s = RobotState {
            time_ns,
            sequence,
            ..Default::default()
        };
        s.q = [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0];
        s.q[0] = q0;
        s.dq[0] = dq0;
        s
    }

    fn command(time_ns: u64, q0: f64) -> JointCommand {
        let mut c = JointCommand {
            time_ns,
            mode: CommandMode::Position,
            ..Default::default()
        };
        c.values = [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0];
        c.values[0] = q0;
        c
    }

    #[test]
    fn each_state_is_held_against_the_command_it_followed() {
        let mut t = Tally::new(JointLimits::panda());
        // Commands every ms lead the arm by 0.002 rad; one state lags 0.010 rad.
        for k in 0..300u64 {
            let time = k * 1_000_000;
            let q = k as f64 * 0.001;
            t.command(&command(time, q));
            let lag = if k == 150 { 0.010 } else { 0.002 };
            t.state(&state(k, time + 200_000, q - lag, 1.0));
        }
        let f = t.finish();
        assert_eq!(f.states, 300);
        assert_eq!(f.paired, 300);
        assert_eq!(f.states_missed, 0);
        assert!((f.peak_tracking_error_rad - 0.010).abs() < 1e-9, "{f:?}");
        assert_eq!(f.peak_tracking_joint, 1);
        assert!(f.rms_tracking_error_rad > 0.002 && f.rms_tracking_error_rad < 0.0025);
        // 0.3 s: three points of the series, the second holding the lagging state.
        assert_eq!(f.tracking_series.len(), 3, "{:?}", f.tracking_series);
        assert!((f.tracking_series[1][1] - 0.010).abs() < 1e-9);
        assert!((f.peak_speed_ratio - 1.0 / 2.175).abs() < 1e-9);
        assert_eq!(f.position_violation, None);
    }

    #[test]
    fn gaps_violations_and_unpaired_states_are_counted() {
        let mut t = Tally::new(JointLimits::panda());
        // No command yet: measured, not paired.
        t.state(&state(1, 1_000_000, 0.0, 0.0));
        t.command(&command(1_000_000, 0.0));
        // Two states lost in between; joint 1 beyond its range.
        t.state(&state(4, 1_500_000, 3.0, 0.0));
        // A command too old to be the one followed.
        t.state(&state(5, 20_000_000, 0.0, 0.0));
        let f = t.finish();
        assert_eq!(f.states, 3);
        assert_eq!(f.paired, 1);
        assert_eq!(f.states_missed, 2);
        assert_eq!(
            f.position_violation.as_deref(),
            Some("joint 1 at 3.0000 rad")
        );
    }
}
