//! Time parameterisation of joint paths with Ruckig, segment by segment.
//!
//! A planned path is a polyline in joint space whose straight segments were collision-checked.
//! Community Ruckig has no intermediate waypoints, so the path is cut at its real corners
//! (turns above [`TrajectoryConfig::max_blend_angle`]), where the arm comes to rest:
//! - a lone segment between two rests is a scalar Ruckig profile along the line (within the
//!   limits that direction allows), so it lies exactly on the segment;
//! - a chain of nearly collinear segments (dense Cartesian approach paths) gets one scalar
//!   rest-to-rest profile over its whole length, which gives the velocity and acceleration at
//!   each pass-through waypoint (along the bisector of its two segments); each segment is
//!   then one phase-synchronised Ruckig problem between those states (an exact straight line
//!   where they are collinear). The small bend at each pass-through is measured on the 1 kHz
//!   samples against the segment; a segment further than [`TrajectoryConfig::max_deviation`]
//!   (or one Ruckig cannot solve) turns the waypoints at its ends into rests and the shorter
//!   chains are planned again, down to rest-to-rest lines, which are exact.
//!
//! The result is sampled at 1 kHz before any motion (the control loop only indexes it), and
//! the samples are checked by finite differences against the limits once more, so a stream
//! that would break a limit is an error here, never a command.

use orl_robot_model::limits::{DOF, JointLimits};
use ruckig::{InputParameter, Ruckig, Synchronization, Trajectory};

use orl_drivers::CYCLE_S;

/// Fraction of the scaled limits Ruckig plans against: the rest absorbs Ruckig's own
/// numerical tolerance and leaves the braking law room above the planned motion.
pub const PLANNING_MARGIN: f64 = 0.98;

/// Cycles holding the end position after the motion (see [`JointTrajectory::samples`]).
pub const REST_CYCLES: usize = 3;

/// Fraction of the limits along a chain of segments its scalar profile uses: the joints
/// need some room to turn at pass-through waypoints within their own limits.
const CHAIN_HEADROOM: f64 = 0.95;

/// How paths are parameterised.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryConfig {
    /// The robot's limits (positions are checked on every sample).
    pub limits: JointLimits,
    /// Fraction of the velocity, acceleration and jerk limits used, in (0, 1].
    pub speed_scale: f64,
    /// Largest distance (Euclidean in joint space, rad) of a sample from its segment of the
    /// polyline.
    pub max_deviation: f64,
    /// Largest turn (rad, between the directions of two segments) passed without stopping.
    pub max_blend_angle: f64,
    /// Longest trajectory accepted, s.
    pub max_duration_s: f64,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            limits: JointLimits::panda(),
            speed_scale: 0.5,
            max_deviation: 1e-3,
            max_blend_angle: 0.1,
            max_duration_s: 600.0,
        }
    }
}

impl TrajectoryConfig {
    /// The velocity, acceleration and jerk limits Ruckig plans against.
    pub fn planning_limits(&self) -> ([f64; DOF], [f64; DOF], [f64; DOF]) {
        let k = self.speed_scale * PLANNING_MARGIN;
        let l = &self.limits;
        (
            l.velocity.map(|v| v * k),
            l.acceleration.map(|v| v * k),
            l.jerk.map(|v| v * k),
        )
    }

    /// Checks the configuration itself.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        let bad = |field: &'static str, value: f64| TrajectoryError::Config { field, value };
        if !(self.speed_scale > 0.0 && self.speed_scale <= 1.0) {
            return Err(bad("speed_scale", self.speed_scale));
        }
        if !(self.max_deviation > 0.0 && self.max_deviation.is_finite()) {
            return Err(bad("max_deviation", self.max_deviation));
        }
        if !(self.max_blend_angle >= 0.0 && self.max_blend_angle < std::f64::consts::FRAC_PI_2) {
            return Err(bad("max_blend_angle", self.max_blend_angle));
        }
        if !(self.max_duration_s > 0.0 && self.max_duration_s.is_finite()) {
            return Err(bad("max_duration_s", self.max_duration_s));
        }
        Ok(())
    }
}

/// Why a path could not be parameterised.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    #[error("trajectory config {field} = {value} is out of range")]
    Config { field: &'static str, value: f64 },
    #[error("path is empty")]
    Empty,
    #[error("waypoint {waypoint} joint {} = {value} is not finite", joint + 1)]
    NotFinite {
        waypoint: usize,
        joint: usize,
        value: f64,
    },
    #[error(
        "waypoint {waypoint} joint {} = {value:.6} rad is outside [{min}, {max}]",
        joint + 1
    )]
    OutOfLimits {
        waypoint: usize,
        joint: usize,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("ruckig failed on the segment from waypoint {segment} ({result})")]
    Ruckig { segment: usize, result: String },
    #[error("the trajectory would take {duration_s:.1} s, more than the {limit_s:.1} s allowed")]
    TooLong { duration_s: f64, limit_s: f64 },
    #[error(
        "sample {cycle} breaks joint {} {what} ({value:.6} against {limit:.6}); not executed",
        joint + 1
    )]
    SampleBreaksLimit {
        cycle: usize,
        joint: usize,
        what: &'static str,
        value: f64,
        limit: f64,
    },
}

/// A path timed at 1 kHz: `samples[i]` is the position command of cycle `i + 1` after the
/// start at rest at `start`; the last [`REST_CYCLES`] samples hold the end, so the commanded
/// motion is at rest (velocity, acceleration and jerk zero by differences) when it ends.
#[derive(Debug, Clone, PartialEq)]
pub struct JointTrajectory {
    pub start: [f64; DOF],
    pub samples: Vec<[f64; DOF]>,
    /// Largest distance of a sample from its segment of the polyline, rad.
    pub max_deviation: f64,
    /// Interior waypoints where the arm comes to rest.
    pub stops: usize,
    /// Interior waypoints passed in motion.
    pub pass_throughs: usize,
}

impl JointTrajectory {
    /// Duration of the motion, s.
    pub fn duration_s(&self) -> f64 {
        self.samples.len() as f64 * CYCLE_S
    }

    /// The same motion slowed uniformly to last `duration_s` (unchanged when it already
    /// lasts that long): the path is the same, and velocity, acceleration and jerk only
    /// shrink, so the limits checked on the original hold. Samples between the original's
    /// are interpolated linearly.
    pub fn stretched(&self, duration_s: f64) -> Self {
        let n = self.samples.len();
        let cycles = (duration_s / CYCLE_S).ceil();
        if n == 0 || !cycles.is_finite() || cycles as usize <= n {
            return self.clone();
        }
        let cycles = cycles as usize;
        let at = |i: usize| {
            if i == 0 {
                self.start
            } else {
                self.samples[i - 1]
            }
        };
        let k = n as f64 / cycles as f64;
        let samples = (1..=cycles)
            .map(|c| {
                let t = c as f64 * k;
                let i = (t.floor() as usize).min(n);
                let f = t - i as f64;
                let (a, b) = (at(i), at((i + 1).min(n)));
                core::array::from_fn(|j| a[j] + f * (b[j] - a[j]))
            })
            .collect();
        Self {
            samples,
            ..self.clone()
        }
    }

    /// The same motion run backwards, from its end at rest to its start at rest: every
    /// sample visited in reverse order, so velocity and acceleration keep their magnitudes
    /// (jerk flips sign) and the limits checked on the original hold. How a missed grasp
    /// backs out along the approach it came down.
    pub fn reversed(&self) -> Self {
        let moving = self.samples.len().saturating_sub(REST_CYCLES);
        let samples = self.samples[..moving]
            .iter()
            .rev()
            .copied()
            .chain(std::iter::repeat_n(self.start, REST_CYCLES + 1))
            .collect();
        Self {
            start: self.end(),
            samples,
            ..self.clone()
        }
    }

    /// The position command of cycle `cycle` (1-based, as the commands are sent; 0 is the
    /// start), holding the end after the last.
    pub fn at_cycle(&self, cycle: usize) -> [f64; DOF] {
        match cycle {
            0 => self.start,
            c => *self
                .samples
                .get(c - 1)
                .or(self.samples.last())
                .unwrap_or(&self.start),
        }
    }

    /// The position at which the trajectory ends.
    pub fn end(&self) -> [f64; DOF] {
        *self.samples.last().unwrap_or(&self.start)
    }
}

fn sub(a: &[f64; DOF], b: &[f64; DOF]) -> [f64; DOF] {
    std::array::from_fn(|i| a[i] - b[i])
}

fn dot(a: &[f64; DOF], b: &[f64; DOF]) -> f64 {
    (0..DOF).map(|i| a[i] * b[i]).sum()
}

fn norm(a: &[f64; DOF]) -> f64 {
    dot(a, a).sqrt()
}

/// Distance of `p` from the segment `a`-`b`.
pub fn distance_to_segment(p: &[f64; DOF], a: &[f64; DOF], b: &[f64; DOF]) -> f64 {
    let d = sub(b, a);
    let len2 = dot(&d, &d);
    let ap = sub(p, a);
    let s = if len2 > 0.0 {
        (dot(&ap, &d) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let closest: [f64; DOF] = std::array::from_fn(|i| a[i] + s * d[i]);
    norm(&sub(p, &closest))
}

/// Scalar limits of motion along the unit direction `u`.
fn limits_along(u: &[f64; DOF], v: &[f64; DOF], a: &[f64; DOF], j: &[f64; DOF]) -> (f64, f64, f64) {
    let along = |lim: &[f64; DOF]| {
        (0..DOF)
            .filter(|&i| u[i] != 0.0)
            .map(|i| lim[i] / u[i].abs())
            .fold(f64::INFINITY, f64::min)
    };
    (along(v), along(a), along(j))
}

/// Checks a path's waypoints (finite, inside the position limits).
pub fn check_waypoints(path: &[[f64; DOF]], limits: &JointLimits) -> Result<(), TrajectoryError> {
    if path.is_empty() {
        return Err(TrajectoryError::Empty);
    }
    for (waypoint, q) in path.iter().enumerate() {
        for (joint, &value) in q.iter().enumerate() {
            if !value.is_finite() {
                return Err(TrajectoryError::NotFinite {
                    waypoint,
                    joint,
                    value,
                });
            }
            let (min, max) = (limits.position_min[joint], limits.position_max[joint]);
            if !(value >= min && value <= max) {
                return Err(TrajectoryError::OutOfLimits {
                    waypoint,
                    joint,
                    value,
                    min,
                    max,
                });
            }
        }
    }
    Ok(())
}

/// Velocity and acceleration at a waypoint.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct ViaState {
    v: [f64; DOF],
    a: [f64; DOF],
}

/// A rest-to-rest scalar profile over `length` with the given limits.
fn scalar_profile(length: f64, v: f64, a: f64, j: f64) -> Option<Trajectory> {
    let mut input = InputParameter::new(1);
    input.target_position = vec![length];
    input.max_velocity = vec![v];
    input.max_acceleration = vec![a];
    input.max_jerk = vec![j];
    let mut ruckig = Ruckig::new_direct_and_offline(1);
    let mut t = Trajectory::new_direct(1);
    match ruckig.calculate(&mut input, &mut t) {
        ruckig::Result::Working | ruckig::Result::Finished => Some(t),
        _ => None,
    }
}

/// Speed and acceleration of the scalar profile where it passes `s`.
fn scalar_state_at(profile: &Trajectory, s: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0, profile.get_duration());
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if profile.at_time(mid).0[0] < s {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (_, v, a) = profile.at_time(0.5 * (lo + hi));
    (v[0], a[0])
}

/// One Ruckig solver and its input, reused for every segment.
struct SegmentPlanner {
    ruckig: Ruckig,
    input: InputParameter,
}

impl SegmentPlanner {
    fn new(config: &TrajectoryConfig) -> Self {
        let (v, a, j) = config.planning_limits();
        let mut input = InputParameter::new(DOF);
        input.synchronization = Synchronization::Phase;
        input.max_velocity = v.to_vec();
        input.max_acceleration = a.to_vec();
        input.max_jerk = j.to_vec();
        Self {
            ruckig: Ruckig::new_direct_and_offline(DOF),
            input,
        }
    }

    /// The segment from `from` in state `s0` to `to` in state `s1`.
    fn plan(
        &mut self,
        segment: usize,
        from: &[f64; DOF],
        s0: &ViaState,
        to: &[f64; DOF],
        s1: &ViaState,
    ) -> Result<Trajectory, TrajectoryError> {
        self.input.current_position = from.to_vec();
        self.input.current_velocity = s0.v.to_vec();
        self.input.current_acceleration = s0.a.to_vec();
        self.input.target_position = to.to_vec();
        self.input.target_velocity = s1.v.to_vec();
        self.input.target_acceleration = s1.a.to_vec();
        let mut trajectory = Trajectory::new_direct(DOF);
        match self.ruckig.calculate(&mut self.input, &mut trajectory) {
            ruckig::Result::Working | ruckig::Result::Finished => Ok(trajectory),
            other => Err(TrajectoryError::Ruckig {
                segment,
                result: format!("{other:?}"),
            }),
        }
    }
}

/// The timed motion over one segment.
enum Piece {
    /// A Ruckig profile of all joints (segments through pass-through waypoints).
    Joints(Trajectory),
    /// Rest to rest: a scalar profile along the straight line from `from` along the unit
    /// `direction`, within the limits that direction allows, so exactly on the segment.
    Line {
        profile: Trajectory,
        from: [f64; DOF],
        direction: [f64; DOF],
    },
}

impl Piece {
    fn duration(&self) -> f64 {
        match self {
            Piece::Joints(t) => t.get_duration(),
            Piece::Line { profile, .. } => profile.get_duration(),
        }
    }

    fn position(&self, time: f64) -> [f64; DOF] {
        match self {
            Piece::Joints(t) => {
                let (p, _, _) = t.at_time(time);
                std::array::from_fn(|i| p[i])
            }
            Piece::Line {
                profile,
                from,
                direction,
            } => {
                let s = profile.at_time(time).0[0];
                std::array::from_fn(|i| from[i] + s * direction[i])
            }
        }
    }
}

/// Largest distance of the 1 kHz samples of `piece` from the segment `a`-`b`.
fn segment_deviation(piece: &Piece, a: &[f64; DOF], b: &[f64; DOF]) -> f64 {
    let duration = piece.duration();
    let n = (duration / CYCLE_S).ceil() as usize;
    (0..=n)
        .map(|i| distance_to_segment(&piece.position((i as f64 * CYCLE_S).min(duration)), a, b))
        .fold(0.0, f64::max)
}

/// Times `path` from rest at `start` through every waypoint to rest at the last one.
///
/// `start` is the measured position; it is prepended to the path (a zero-length first
/// segment is dropped, as are repeated waypoints).
pub fn parameterise(
    start: &[f64; DOF],
    path: &[[f64; DOF]],
    config: &TrajectoryConfig,
) -> Result<JointTrajectory, TrajectoryError> {
    config.validate()?;
    check_waypoints(path, &config.limits)?;
    check_waypoints(std::slice::from_ref(start), &config.limits)?;
    // The polyline without repeated points.
    let mut points: Vec<[f64; DOF]> = Vec::with_capacity(path.len() + 1);
    points.push(*start);
    for q in path {
        if norm(&sub(q, points.last().unwrap_or(start))) > 1e-12 {
            points.push(*q);
        }
    }
    let segments = points.len() - 1;
    if segments == 0 {
        return Ok(JointTrajectory {
            start: *start,
            samples: Vec::new(),
            max_deviation: 0.0,
            stops: 0,
            pass_throughs: 0,
        });
    }
    let (vlim, alim, jlim) = config.planning_limits();
    let dirs: Vec<[f64; DOF]> = (0..segments)
        .map(|k| {
            let d = sub(&points[k + 1], &points[k]);
            let n = norm(&d);
            d.map(|x| x / n)
        })
        .collect();
    let lengths: Vec<f64> = (0..segments)
        .map(|k| norm(&sub(&points[k + 1], &points[k])))
        .collect();
    // Pass-through directions: the bisector at gentle turns, none (rest) at corners.
    let mut via_dir: Vec<Option<[f64; DOF]>> = vec![None; points.len()];
    for k in 1..segments {
        let cos = dot(&dirs[k - 1], &dirs[k]).clamp(-1.0, 1.0);
        if cos.acos() <= config.max_blend_angle {
            let b: [f64; DOF] = std::array::from_fn(|i| dirs[k - 1][i] + dirs[k][i]);
            let n = norm(&b);
            via_dir[k] = Some(b.map(|x| x / n));
        }
    }
    let mut planner = SegmentPlanner::new(config);
    let mut timed: Vec<Option<Piece>> = (0..segments).map(|_| None).collect();
    // Chains of segments between two rests: each gets one scalar rest-to-rest profile along
    // its length, which gives the velocity and acceleration at its pass-through waypoints;
    // every segment is then planned between those states. A segment that fails (no profile,
    // or beyond the deviation bound) turns the waypoints at its ends into rests, and the
    // shorter chains are planned again. Rest-to-rest segments are straight and always pass.
    loop {
        let mut failed = false;
        let mut first = 0;
        while first < segments {
            let mut last = first + 1;
            while last < segments && via_dir[last].is_some() {
                last += 1;
            }
            // Segments first..last (exclusive) form one chain from rest to rest.
            if timed[first].is_none() {
                let mut chain_failed = false;
                let mut states = vec![ViaState::default(); last - first + 1];
                if last - first > 1 {
                    let length: f64 = lengths[first..last].iter().sum();
                    let (mut sv, mut sa, mut sj) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
                    let directions = dirs[first..last]
                        .iter()
                        .chain(via_dir[first + 1..last].iter().flatten());
                    for u in directions {
                        let (v, a, j) = limits_along(u, &vlim, &alim, &jlim);
                        sv = sv.min(v);
                        sa = sa.min(a);
                        sj = sj.min(j);
                    }
                    // Headroom for each joint to follow the small turns at the waypoints.
                    let k = CHAIN_HEADROOM;
                    let Some(profile) = scalar_profile(length, sv * k, sa * k, sj * k) else {
                        return Err(TrajectoryError::Ruckig {
                            segment: first,
                            result: format!("no scalar profile over {length} rad"),
                        });
                    };
                    let mut s = 0.0;
                    for k in first + 1..last {
                        s += lengths[k - 1];
                        let (v, a) = scalar_state_at(&profile, s);
                        let u = via_dir[k].unwrap_or_default();
                        states[k - first] = ViaState {
                            v: u.map(|x| x * v),
                            a: u.map(|x| x * a),
                        };
                    }
                }
                for k in first..last {
                    if last - first == 1 {
                        let (v, a, j) = limits_along(&dirs[k], &vlim, &alim, &jlim);
                        let profile = scalar_profile(lengths[k], v, a, j).ok_or_else(|| {
                            TrajectoryError::Ruckig {
                                segment: k,
                                result: format!("no profile over {} rad", lengths[k]),
                            }
                        })?;
                        timed[k] = Some(Piece::Line {
                            profile,
                            from: points[k],
                            direction: dirs[k],
                        });
                        continue;
                    }
                    let (s0, s1) = (&states[k - first], &states[k + 1 - first]);
                    let piece = match planner.plan(k, &points[k], s0, &points[k + 1], s1) {
                        Ok(t) => Piece::Joints(t),
                        Err(_) => {
                            via_dir[k] = None;
                            via_dir[k + 1] = None;
                            chain_failed = true;
                            continue;
                        }
                    };
                    if segment_deviation(&piece, &points[k], &points[k + 1]) <= config.max_deviation
                    {
                        timed[k] = Some(piece);
                    } else {
                        via_dir[k] = None;
                        via_dir[k + 1] = None;
                        chain_failed = true;
                    }
                }
                if chain_failed {
                    failed = true;
                    // The chain is split: plan its pieces again.
                    for t in &mut timed[first..last] {
                        *t = None;
                    }
                }
            }
            first = last;
        }
        if !failed {
            break;
        }
    }
    let timed: Vec<Piece> = timed
        .into_iter()
        .enumerate()
        .map(|(k, t)| {
            t.ok_or_else(|| TrajectoryError::Ruckig {
                segment: k,
                result: "no profile within the deviation bound".into(),
            })
        })
        .collect::<Result<_, _>>()?;
    let durations: Vec<f64> = timed.iter().map(Piece::duration).collect();
    let total: f64 = durations.iter().sum();
    if total.is_nan() || total > config.max_duration_s {
        return Err(TrajectoryError::TooLong {
            duration_s: total,
            limit_s: config.max_duration_s,
        });
    }
    // Sample the concatenation at 1 kHz.
    let n = (total / CYCLE_S).ceil() as usize;
    let mut samples = Vec::with_capacity(n);
    let mut max_deviation: f64 = 0.0;
    let mut k = 0;
    let mut t0 = 0.0;
    for i in 1..=n {
        let t = i as f64 * CYCLE_S;
        while k + 1 < segments && t > t0 + durations[k] {
            t0 += durations[k];
            k += 1;
        }
        let q = if i == n {
            points[segments]
        } else {
            timed[k].position((t - t0).clamp(0.0, durations[k]))
        };
        // Against the nearest of the neighbouring segments: near a pass-through waypoint a
        // sample may already lie on the next one.
        let nearest = (k.saturating_sub(1)..(k + 2).min(segments))
            .map(|m| distance_to_segment(&q, &points[m], &points[m + 1]))
            .fold(f64::INFINITY, f64::min);
        max_deviation = max_deviation.max(nearest);
        samples.push(q);
    }
    // Three cycles holding the end bring the differences to rest: velocity, then
    // acceleration, then jerk.
    samples.extend([points[segments]; REST_CYCLES]);
    let interior = segments - 1;
    let pass_throughs = (1..segments).filter(|&k| via_dir[k].is_some()).count();
    let trajectory = JointTrajectory {
        start: *start,
        samples,
        max_deviation,
        stops: interior - pass_throughs,
        pass_throughs,
    };
    check_stream(&trajectory, config)?;
    Ok(trajectory)
}

/// Checks the samples by backward finite differences over the cycle, from rest at the start,
/// against the scaled limits (a last line of defence: Ruckig's profiles are continuous, the
/// samples are what the robot differentiates).
pub fn check_stream(t: &JointTrajectory, config: &TrajectoryConfig) -> Result<(), TrajectoryError> {
    let s = config.speed_scale;
    let l = &config.limits;
    let mut q = t.start;
    let mut v = [0.0; DOF];
    let mut a = [0.0; DOF];
    for (i, next) in t.samples.iter().enumerate() {
        for j in 0..DOF {
            let nv = (next[j] - q[j]) / CYCLE_S;
            let na = (nv - v[j]) / CYCLE_S;
            let jerk = (na - a[j]) / CYCLE_S;
            let checks = [
                ("position", next[j], l.position_min[j], l.position_max[j]),
                ("velocity", nv, -l.velocity[j] * s, l.velocity[j] * s),
                (
                    "acceleration",
                    na,
                    -l.acceleration[j] * s,
                    l.acceleration[j] * s,
                ),
                ("jerk", jerk, -l.jerk[j] * s, l.jerk[j] * s),
            ];
            for (what, value, lo, hi) in checks {
                if !(value >= lo && value <= hi) {
                    return Err(TrajectoryError::SampleBreaksLimit {
                        cycle: i + 1,
                        joint: j,
                        what,
                        value,
                        limit: if value < lo { lo } else { hi },
                    });
                }
            }
            v[j] = nv;
            a[j] = na;
        }
        q = *next;
    }
    Ok(())
}
