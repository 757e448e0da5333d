//! Retrieve's geometry at run time, the same for its training environment and for the stack:
//! the pull frame its observation and actions are written in, the observation built from the
//! bar's and the cup's poses, and the sweep an action asks of the bar (`[motion] kind =
//! "sweep"`).

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// Folds a yaw into `[-pi/2, pi/2)` (bodies that look the same turned half a turn).
pub fn fold_half_turn(yaw: f64) -> f64 {
    (yaw + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2
}

/// The value in `[lo, hi]` an action element `v` in `[-1, 1]` stands for.
pub fn span([lo, hi]: [f64; 2], v: f64) -> f64 {
    lo + (v + 1.0) * 0.5 * (hi - lo)
}

/// The action element in `[-1, 1]` that asks for `v` in `[lo, hi]` (clamped; the low end
/// when the range is a point).
pub fn unspan([lo, hi]: [f64; 2], v: f64) -> f64 {
    (2.0 * (v - lo) / (hi - lo).max(1e-12) - 1.0).clamp(-1.0, 1.0)
}

/// Lateral distance of the slid bar's centre from the cup's line while it passes, m: the bar's
/// half-thickness (0.02), the largest cup's half-diagonal (0.07) and 4 cm of room. The pull
/// frame's side is chosen where the bar's stops at this distance keep inside the table.
pub const LATERAL: f64 = 0.13;
/// Distance behind the cup's centre where the slid bar turns square, m.
pub const BEHIND: f64 = 0.11;
/// Distance in front of the cup's centre where the slid bar comes alongside, m.
pub const FRONT: f64 = 0.22;

/// The table top the pull frame keeps the bar on: the nominal table's centre and
/// half-extents (axis-aligned; a drawn table's small yaw is not observed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableTop {
    /// Centre, world `(x, y)`.
    pub centre: Vector2<f64>,
    /// Half-extents along world x and y.
    pub half: Vector2<f64>,
}

impl TableTop {
    /// How far `p` lies out towards the border (1 = on it), axis-aligned.
    pub fn outward(&self, p: Vector2<f64>) -> f64 {
        let r = p - self.centre;
        (r.x / self.half.x).abs().max((r.y / self.half.y).abs())
    }
}

/// The frame of the pull: origin at the cup, `d` towards the goal, `n` across it to the
/// side where the bar's stops beside the cup keep farthest inside the table (towards the
/// table's centre on a tie). "Beside the cup, on the side with room" is therefore always
/// `+n`, and the demonstrator's actions in this frame do not jump from side to side: an
/// actor fitted to them need not learn that discontinuous choice (with the side chosen
/// outside the frame, 11 % of drawn episodes passed on `-n`, and cloning stopped near 0.70).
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
    /// The frame of a cup at `cup` with its goal at `goal` on `table` (a cup on its goal
    /// pulls towards the robot base at the origin).
    pub fn new(cup: Vector2<f64>, goal: Vector2<f64>, table: &TableTop) -> Self {
        let to_goal = goal - cup;
        let d = if to_goal.norm() > 1e-6 {
            to_goal.normalize()
        } else if cup.norm() > 1e-6 {
            -cup.normalize()
        } else {
            Vector2::x()
        };
        let left = Vector2::new(-d.y, d.x);
        let towards_centre = if (table.centre - cup).dot(&left) < 0.0 {
            -left
        } else {
            left
        };
        let stops = |n: Vector2<f64>| {
            table
                .outward(cup + d * FRONT + n * LATERAL)
                .max(table.outward(cup - d * BEHIND + n * LATERAL))
        };
        let n = if stops(-towards_centre) < stops(towards_centre) {
            -towards_centre
        } else {
            towards_centre
        };
        Self { origin: cup, d, n }
    }

    /// Of an observation `[bar x, y, yaw, cup x, y, yaw, goal x, y]`.
    pub fn of_observation(observation: &[f32], table: &TableTop) -> Self {
        let v = |i: usize| f64::from(observation[i]);
        Self::new(Vector2::new(v(3), v(4)), Vector2::new(v(6), v(7)), table)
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

/// Elements of Retrieve's observation: the state `[bar x, y, yaw, cup x, y, yaw]`, the goal
/// `[x, y]`, and the pull features ([`write_pull_features`]).
pub const OBSERVATION_LEN: usize = 12;

/// Writes elements 8..12 of a Retrieve observation from its first 8: the bar's
/// `(along, lateral, yaw)` in the pull frame (yaw folded to a half turn) and the cup's
/// distance from the goal.
pub fn write_pull_features(observation: &mut [f32], table: &TableTop) {
    let v = |i: usize| f64::from(observation[i]);
    let frame = PullFrame::of_observation(observation, table);
    let (along, lateral, yaw) = frame.to_local(Vector2::new(v(0), v(1)), v(2));
    let distance = (Vector2::new(v(6), v(7)) - frame.origin).norm();
    observation[8] = along as f32;
    observation[9] = lateral as f32;
    observation[10] = fold_half_turn(yaw) as f32;
    observation[11] = distance as f32;
}

/// Retrieve's observation for a state `[bar x, y, yaw, cup x, y, yaw]` and a goal on
/// `table`: `clamp` (into the observation space) is applied before the pull features are
/// derived and after, as the policy was trained.
pub fn pull_observation(
    state: &[f32; 6],
    goal: [f32; 2],
    table: &TableTop,
    clamp: impl Fn(&mut [f32]),
) -> Vec<f32> {
    let mut observation = state.to_vec();
    observation.extend(goal);
    observation.resize(OBSERVATION_LEN, 0.0);
    clamp(&mut observation);
    write_pull_features(&mut observation, table);
    clamp(&mut observation);
    observation
}

/// How far a circle (`point`, `radius`) keeps from a box's footprint (`half` extents, centre
/// `at`, turned by `yaw`), m; negative: they overlap. What a sweep checks before it sets the
/// bar down beside the cup.
pub fn box_clearance(
    half: Vector2<f64>,
    at: Vector2<f64>,
    yaw: f64,
    point: Vector2<f64>,
    radius: f64,
) -> f64 {
    let r = point - at;
    let (sin, cos) = yaw.sin_cos();
    let local = Vector2::new(cos * r.x + sin * r.y, -sin * r.x + cos * r.y);
    let outside = Vector2::new(
        (local.x.abs() - half.x).max(0.0),
        (local.y.abs() - half.y).max(0.0),
    );
    outside.norm() - radius
}

/// Ranges of a sweep's action (each element in `[-1, 1]` spans its range): held at `grip`,
/// the bar is set down beside the cup on the pull frame's `-n` side (away from the room the
/// frame found) pointing away from the goal (`-d`), then turned about the hand towards the
/// cup, whose position stays in the arm's reach while the bar's far part comes round behind
/// the cup and carries it along an arc.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepSpace {
    /// The grip on the bar, m along its axis from its centre (negative: the end nearer the
    /// goal once set down).
    pub grip: f64,
    /// `a0`: distance of the grip from the cup towards the goal, m.
    pub short: [f64; 2],
    /// `a1`: gap between the bar's side and the cup's footprint circle, m.
    pub gap: [f64; 2],
    /// `a2`: the turn about the hand, rad (under a half turn: the hand turns the shorter way).
    pub turn: [f64; 2],
}

impl Default for SweepSpace {
    fn default() -> Self {
        Self {
            grip: -0.12,
            short: [0.05, 0.25],
            gap: [0.005, 0.06],
            turn: [0.0, 2.6],
        }
    }
}

/// A sweep of the bar in world terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sweep {
    /// Where the bar is held, m along its axis from its centre.
    pub grip: f64,
    /// The bar's centre where it is set down.
    pub set_down: [f64; 2],
    /// Its yaw there.
    pub set_down_yaw: f64,
    /// Its yaw after the turn about the grip.
    pub turn_to: f64,
}

impl SweepSpace {
    /// Where across the pull frame a sweep sets the bar's grip down, `gap` beside the
    /// footprint circle (`cup_radius`) of the cup, for a bar `bar_half_width` wide each side:
    /// on the `-n` side, so that turned towards the cup the bar carries it round towards
    /// `+n`, the side with room.
    pub fn lateral(cup_radius: f64, bar_half_width: f64, gap: f64) -> f64 {
        -(cup_radius + bar_half_width + gap)
    }

    /// The sweep `action` asks for, in `frame`.
    pub fn sweep(
        &self,
        action: &[f32],
        frame: &PullFrame,
        cup_radius: f64,
        bar_half_width: f64,
    ) -> Sweep {
        let a = |i: usize| f64::from(action[i]);
        let short = span(self.short, a(0));
        let lateral = Self::lateral(cup_radius, bar_half_width, span(self.gap, a(1)));
        let turn = span(self.turn, a(2));
        // The bar points along -d (a half turn from d), the grip towards the goal; turning
        // it towards the cup (from -n towards +n) is a negative turn in the frame.
        let (grip_xy, set_down_yaw) = frame.to_world(short, lateral, PI);
        let (_, turn_to) = frame.to_world(short, lateral, PI - turn);
        let axis = Vector2::new(set_down_yaw.cos(), set_down_yaw.sin());
        let centre = grip_xy - axis * self.grip;
        Sweep {
            grip: self.grip,
            set_down: [centre.x, centre.y],
            set_down_yaw,
            turn_to,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> TableTop {
        TableTop {
            centre: Vector2::new(0.75, 0.0),
            half: Vector2::new(0.5, 0.25),
        }
    }

    #[test]
    fn a_sweep_sets_the_grip_down_short_of_the_cup_and_turns_about_it() {
        let frame = PullFrame::new(Vector2::new(0.9, 0.0), Vector2::new(0.5, 0.0), &table());
        let space = SweepSpace::default();
        // a0 = 0: the grip 0.15 m short of the cup; a1 = -1: the smallest gap; a2 = 0: 1.3 rad.
        let s = space.sweep(&[0.0, -1.0, 0.0], &frame, 0.03, 0.02);
        let axis = Vector2::new(s.set_down_yaw.cos(), s.set_down_yaw.sin());
        let grip = Vector2::from(s.set_down) + axis * s.grip;
        assert!((grip.x - 0.75).abs() < 1e-12, "{grip}");
        assert!((grip.y.abs() - 0.055).abs() < 1e-12, "{grip}");
        // Pointing away from the goal: the bar's +x axis towards +x (world).
        assert!(axis.x > 0.999, "{axis}");
        let turned = (s.turn_to - s.set_down_yaw + PI).rem_euclid(2.0 * PI) - PI;
        assert!((turned.abs() - 1.3).abs() < 1e-12, "{turned}");
        // Turned towards the cup: the far end comes round to the side the grip is not on.
        let far = grip - Vector2::new(s.turn_to.cos(), s.turn_to.sin()) * (s.grip - 0.15);
        assert!(far.y * grip.y < 0.0, "far end {far}, grip {grip}");
    }

    #[test]
    fn span_and_unspan_are_inverse_inside_the_range() {
        for v in [-1.0, -0.3, 0.0, 0.7, 1.0] {
            assert!((unspan([0.05, 0.25], span([0.05, 0.25], v)) - v).abs() < 1e-12);
        }
        assert_eq!(unspan([0.0, 1.0], 3.0), 1.0);
    }

    #[test]
    fn half_turns_fold_into_a_quarter_turn_either_side() {
        for (yaw, want) in [
            (0.0, 0.0),
            (PI, 0.0),
            (-PI, 0.0),
            (1.0, 1.0),
            (1.0 + PI, 1.0),
            (-1.0, -1.0),
            (2.0, 2.0 - PI),
            (-2.0, PI - 2.0),
            (FRAC_PI_2, -FRAC_PI_2),
        ] {
            assert!((fold_half_turn(yaw) - want).abs() < 1e-12, "{yaw}");
        }
    }
}
