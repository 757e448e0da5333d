//! A scripted Retrieve demonstrator: the slides a person would choose for a straight bar,
//! from the observation alone. It seeds SAC's replay buffer (the exploration problem of a
//! 5 cm goal under a sparse reward: random slides almost never get the bar behind the
//! cup) and is the reference the learned policy is measured against; it is never the
//! skill itself.
//!
//! In the frame of the pull, `d` from the cup to the goal and `n` across it, the bar is
//! brought (1) beside the cup in front of it, aligned with `d`, `LATERAL` to the side of
//! the table's centre; (2) straight back past it, still beside; (3) across behind it,
//! turning square to `d` with its front end swinging outwards so that it never sweeps the
//! cup; (4) pulled to the goal. Each phase is recognised from where the bar is, so a
//! disturbed episode resumes at the right phase.

use std::f64::consts::FRAC_PI_2;

use nalgebra::Vector2;

use crate::retrieve::fold_half_turn;

/// Lateral distance of the bar's centre from the cup's line while it passes, m: the bar's
/// half-thickness (0.02), the largest cup's half-diagonal (0.07) and 4 cm of room.
const LATERAL: f64 = 0.13;
/// Distance behind the cup's centre where the bar turns square, m.
const BEHIND: f64 = 0.11;
/// Distance in front of the cup's centre where the bar comes alongside, m.
const FRONT: f64 = 0.22;
/// Half-depth of a cup assumed when pulling, m (the drawn ones are 0.02 to 0.05).
const CUP_HALF_DEPTH: f64 = 0.035;
/// Half-thickness of the bar, m.
const BAR_HALF_THICKNESS: f64 = 0.02;
/// Turn short of square at the end of phase 3, rad: it fixes the direction of the turn.
const TURN_MARGIN: f64 = 0.1;

/// The frame of the pull: origin at the cup, `d` towards the goal, `n` across it towards
/// the table's centre (so "beside the cup, on the side with room" is always `+n`: an
/// actor then need not learn which side that is, a discontinuous choice).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PullFrame {
    /// The cup's position.
    pub origin: Vector2<f64>,
    /// Unit vector from the cup to the goal.
    pub d: Vector2<f64>,
    /// `d` turned a quarter, to the side of the table's centre.
    pub n: Vector2<f64>,
}

impl PullFrame {
    /// The frame of a cup at `cup` with its goal at `goal` on a table centred at `centre`
    /// (a cup on its goal pulls towards the robot base at the origin).
    pub fn new(cup: Vector2<f64>, goal: Vector2<f64>, centre: Vector2<f64>) -> Self {
        let to_goal = goal - cup;
        let d = if to_goal.norm() > 1e-6 {
            to_goal.normalize()
        } else if cup.norm() > 1e-6 {
            -cup.normalize()
        } else {
            Vector2::x()
        };
        let left = Vector2::new(-d.y, d.x);
        let n = if (centre - cup).dot(&left) < 0.0 {
            -left
        } else {
            left
        };
        Self { origin: cup, d, n }
    }

    /// Of an observation `[bar x, y, yaw, cup x, y, yaw, goal x, y]`.
    pub fn of_observation(observation: &[f32], centre: Vector2<f64>) -> Self {
        let v = |i: usize| f64::from(observation[i]);
        Self::new(Vector2::new(v(3), v(4)), Vector2::new(v(6), v(7)), centre)
    }

    /// +1 when `n` is `d` turned counter-clockwise, else -1. Yaws in this frame are
    /// measured from `d` towards `n`, so that they too mean the same on either side.
    pub fn handedness(&self) -> f64 {
        if self.d.perp(&self.n) >= 0.0 {
            1.0
        } else {
            -1.0
        }
    }

    /// The yaw of `d`.
    pub fn yaw(&self) -> f64 {
        self.d.y.atan2(self.d.x)
    }

    /// World position and yaw of a pose `(along, lateral, yaw)` in this frame.
    pub fn to_world(&self, along: f64, lateral: f64, yaw: f64) -> (Vector2<f64>, f64) {
        (
            self.origin + self.d * along + self.n * lateral,
            self.yaw() + self.handedness() * yaw,
        )
    }

    /// `(along, lateral, yaw)` of a world position and yaw.
    pub fn to_local(&self, at: Vector2<f64>, yaw: f64) -> (f64, f64, f64) {
        let r = at - self.origin;
        (
            r.dot(&self.d),
            r.dot(&self.n),
            self.handedness() * (yaw - self.yaw()),
        )
    }
}

/// Writes elements 8..12 of a Retrieve observation from its first 8: the bar's
/// `(along, lateral, yaw)` in the pull frame (yaw folded to a half turn) and the cup's
/// distance from the goal.
pub(crate) fn write_pull_features(observation: &mut [f32], centre: Vector2<f64>) {
    let v = |i: usize| f64::from(observation[i]);
    let frame = PullFrame::of_observation(observation, centre);
    let (along, lateral, yaw) = frame.to_local(Vector2::new(v(0), v(1)), v(2));
    let distance = (Vector2::new(v(6), v(7)) - frame.origin).norm();
    observation[8] = along as f32;
    observation[9] = lateral as f32;
    observation[10] = fold_half_turn(yaw) as f32;
    observation[11] = distance as f32;
}

/// The bar's next pose in the pull frame, `(along, lateral, yaw)`, for the observation
/// `[bar x, y, yaw, cup x, y, yaw, goal x, y]` on a table centred at `table_xy` with
/// half-extents `table_half` (the bar passes on the side where its stops keep farthest
/// inside the table).
pub(crate) fn expert_bar_pose(
    observation: &[f32],
    table_xy: [f64; 2],
    table_half: [f64; 2],
) -> (f64, f64, f64) {
    let v = |i: usize| f64::from(observation[i]);
    let bar = Vector2::new(v(0), v(1));
    let bar_yaw = v(2);
    let goal = Vector2::new(v(6), v(7));
    let frame = PullFrame::of_observation(observation, Vector2::from(table_xy));
    let (cup, d, n) = (frame.origin, frame.d, frame.n);
    // How far a point lies out towards the table's border (1 = on it), axis-aligned
    // (the table's yaw is small).
    let outward = |p: Vector2<f64>| {
        let r = p - Vector2::from(table_xy);
        (r.x / table_half[0]).abs().max((r.y / table_half[1]).abs())
    };
    let stops = |side: f64| {
        outward(cup + d * FRONT + n * side * LATERAL)
            .max(outward(cup - d * BEHIND + n * side * LATERAL))
    };
    let side = if stops(1.0) <= stops(-1.0) { 1.0 } else { -1.0 };
    let (along, lat, yaw) = frame.to_local(bar, bar_yaw);
    let square = fold_half_turn(yaw - FRAC_PI_2).abs() < 0.25;
    if square && lat.abs() < 0.05 && (-BEHIND - 0.05..-0.03).contains(&along) {
        // Behind the cup: pull it to the goal.
        let pull = (goal - cup).norm() - (BAR_HALF_THICKNESS + CUP_HALF_DEPTH);
        return (pull, 0.0, FRAC_PI_2);
    }
    let beside = (lat - side * LATERAL).abs() < 0.04;
    if beside && (-BEHIND - 0.06..-BEHIND + 0.04).contains(&along) {
        // The front end swings out towards the side it came from.
        return (-BEHIND, 0.0, side * (FRAC_PI_2 - TURN_MARGIN));
    }
    if beside {
        return (-BEHIND, side * LATERAL, 0.0);
    }
    (FRONT, side * LATERAL, 0.0)
}
