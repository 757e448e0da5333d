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

use orl_skills::retrieve::{BEHIND, FRONT, LATERAL, fold_half_turn};
pub use orl_skills::retrieve::{PullFrame, TableTop, write_pull_features};

/// Half-depth of a cup assumed when pulling, m (the drawn ones are 0.02 to 0.05).
const CUP_HALF_DEPTH: f64 = 0.035;
/// Half-thickness of the bar, m.
const BAR_HALF_THICKNESS: f64 = 0.02;
/// Turn short of square at the end of phase 3, rad: it fixes the direction of the turn.
const TURN_MARGIN: f64 = 0.1;

/// Where the square bar's centre ends its pull, along the pull frame, for a cup
/// `goal_distance` from its goal: the cup, pushed ahead of it, then on its goal.
fn square_pull(goal_distance: f64) -> f64 {
    goal_distance - (BAR_HALF_THICKNESS + CUP_HALF_DEPTH)
}

/// The bar's next pose in the pull frame, `(along, lateral, yaw)`, for the observation
/// `[bar x, y, yaw, cup x, y, yaw, goal x, y]` on `table`. The bar passes on the frame's
/// `+n` side, the one with room ([`PullFrame::new`]).
pub(crate) fn expert_bar_pose(observation: &[f32], table: &TableTop) -> (f64, f64, f64) {
    let v = |i: usize| f64::from(observation[i]);
    let bar = Vector2::new(v(0), v(1));
    let bar_yaw = v(2);
    let goal = Vector2::new(v(6), v(7));
    let frame = PullFrame::of_observation(observation, table);
    let cup = frame.origin;
    let (along, lat, yaw) = frame.to_local(bar, bar_yaw);
    let square = fold_half_turn(yaw - FRAC_PI_2).abs() < 0.25;
    if square && lat.abs() < 0.05 && (-BEHIND - 0.05..-0.03).contains(&along) {
        // Behind the cup: pull it to the goal.
        return (square_pull((goal - cup).norm()), 0.0, FRAC_PI_2);
    }
    let beside = (lat - LATERAL).abs() < 0.04;
    if beside && (-BEHIND - 0.06..-BEHIND + 0.04).contains(&along) {
        // The front end swings out towards the side it came from.
        return (-BEHIND, 0.0, FRAC_PI_2 - TURN_MARGIN);
    }
    // Straight back only from beside the cup, not from anywhere on that line ahead of it:
    // an actor fitted to these slides blends the two targets near the switch, and the
    // starts ahead of the cup (most of them) should lie far from it.
    if beside && along < FRONT + 0.04 {
        return (-BEHIND, LATERAL, 0.0);
    }
    (FRONT, LATERAL, 0.0)
}

/// Room between the cup's footprint circle and the oblique bar's contact line, and between
/// the bar's far end and the cup as it slides in, m (beyond the bar's half-thickness).
const HOOK_ROOM: f64 = 0.01;
/// Half-length of the bar, m.
const BAR_HALF_LENGTH: f64 = 0.15;
/// Longest and shortest oblique pull, m.
const HOOK_PULL: [f64; 2] = [0.05, 0.3];
/// Most sideways drift of the cup in one oblique pull, m.
const HOOK_DRIFT: f64 = 0.05;
/// How far out towards the table's border the pulled cup may end (1 = on it).
const HOOK_TABLE_MARGIN: f64 = 0.9;
/// Room kept from the border of the arm's reach, m.
const REACH_MARGIN: f64 = 0.01;
/// A bar within these of a planned pose is at it (m, rad).
const AT_POSITION: f64 = 0.03;
const AT_YAW: f64 = 0.15;

/// A planned oblique pull: the bar set down on the line it will pull along, short of the
/// cup (`pre`), slid along its own axis until its far part lies behind the cup (`hook`: the
/// line lies behind the cup all the while, so the slide never touches it), then pulled
/// along its normal (`pull`); poses `(along, lateral, yaw)` in the pull frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Hook {
    pre: (f64, f64, f64),
    hook: (f64, f64, f64),
    pull: (f64, f64, f64),
}

/// The oblique pulls for a cup of footprint radius `cup_radius`: the bar's axis turned
/// `psi` from square to the pull, its far end across to `-side n`, the cup's contact
/// `offset` from the bar's centre towards the far end; the pull as long as `pull_length`
/// allows for the cup's displacement per metre `(along, lateral)`. Squarest first.
fn hooks(
    cup_radius: f64,
    pull_length: impl Fn((f64, f64)) -> Option<f64>,
) -> impl Iterator<Item = Hook> {
    let behind = cup_radius + BAR_HALF_THICKNESS + HOOK_ROOM;
    let mut out = Vec::new();
    for deg in [15f64, 30.0, 45.0, 60.0, 70.0] {
        let psi = deg.to_radians();
        // -1 first: its pull drifts the cup towards `n`, the side with room.
        for side in [-1.0f64, 1.0] {
            let normal = (psi.cos(), -side * psi.sin());
            let Some(pull) = pull_length(normal) else {
                continue;
            };
            for offset in [0.06f64, 0.09, 0.12] {
                // From the near end to the far end: away from the goal, across to -side n.
                let axis = (-psi.sin(), -side * psi.cos());
                // The bar's line passes `behind` from the cup's centre; the contact, the
                // foot of the perpendicular, lies `offset` from the bar's centre.
                let contact = (-normal.0 * behind, -normal.1 * behind);
                let centre = (contact.0 - axis.0 * offset, contact.1 - axis.1 * offset);
                let yaw = fold_half_turn(axis.1.atan2(axis.0));
                // Drawn back along the axis until the far end is short of the cup: the
                // line misses the cup, so the slide in along it never touches it.
                let back = BAR_HALF_LENGTH - offset + cup_radius + 2.0 * HOOK_ROOM;
                out.push(Hook {
                    pre: (centre.0 - axis.0 * back, centre.1 - axis.1 * back, yaw),
                    hook: (centre.0, centre.1, yaw),
                    pull: (centre.0 + normal.0 * pull, centre.1 + normal.1 * pull, yaw),
                });
            }
        }
    }
    out.into_iter()
}

/// Whether the bar's pose `(along, lateral, yaw)` is at `target` (yaw modulo a half turn).
fn at(bar: (f64, f64, f64), target: (f64, f64, f64)) -> bool {
    (bar.0 - target.0).abs() < AT_POSITION
        && (bar.1 - target.1).abs() < AT_POSITION
        && fold_half_turn(bar.2 - target.2).abs() < AT_YAW
}

/// [`expert_bar_pose`] for a bar held by the Panda, with the cup's footprint radius
/// (privileged: the observation has no size): `can_slide(from, to)` says whether the hand
/// can slide the bar between two world poses `((x, y), yaw)` within the arm's reach. Where
/// the square pull behind the cup is in reach, the square demonstrator's slide; otherwise
/// an oblique pull ([`Hook`]): of those whose insertion and pull are in reach and keep the
/// cup and the bar on the table, the one that leaves the cup nearest its goal; the phase is
/// recognised from where the bar is. With none in reach, the square demonstrator's slide
/// (which is refused).
pub(crate) fn expert_bar_pose_in_reach(
    observation: &[f32],
    table: &TableTop,
    cup_radius: f64,
    can_slide: impl Fn((Vector2<f64>, f64), (Vector2<f64>, f64)) -> bool,
) -> (f64, f64, f64) {
    let v = |i: usize| f64::from(observation[i]);
    let frame = PullFrame::of_observation(observation, table);
    let world = |(a, l, y): (f64, f64, f64)| frame.to_world(a, l, y);
    let bar_world = (Vector2::new(v(0), v(1)), v(2));
    let bar = frame.to_local(bar_world.0, bar_world.1);
    let goal_distance = (Vector2::new(v(6), v(7)) - frame.origin).norm();
    let square = expert_bar_pose(observation, table);
    // The square demonstrator's stops, its pull last: all of them in reach, or none.
    let stops = [
        (FRONT, LATERAL, 0.0),
        (-BEHIND, LATERAL, 0.0),
        (-BEHIND, 0.0, FRAC_PI_2 - TURN_MARGIN),
        (-BEHIND, 0.0, FRAC_PI_2),
        (square_pull(goal_distance), 0.0, FRAC_PI_2),
    ];
    // The reach's border is sharp and the bar never stops exactly where planned: a slide
    // counts as in reach when it is so with both poses REACH_MARGIN farther out too.
    let robust = |a: (Vector2<f64>, f64), b: (Vector2<f64>, f64)| {
        let out = |(p, yaw): (Vector2<f64>, f64)| (p + p.normalize() * REACH_MARGIN, yaw);
        can_slide(a, b) && can_slide(out(a), out(b))
    };
    if robust(bar_world, world(square))
        && stops.windows(2).all(|w| robust(world(w[0]), world(w[1])))
    {
        return square;
    }
    // The cup rides the contact: the longest pull that keeps it inside the table's margin
    // and short of passing its goal.
    let pull_length = |(a, l): (f64, f64)| {
        let inside = |len: f64| {
            table.outward(frame.origin + frame.d * (a * len) + frame.n * (l * len))
                < HOOK_TABLE_MARGIN
        };
        // Along the normal no farther than the foot of the goal on it, and drifting the
        // cup sideways by no more than HOOK_DRIFT: steep pulls walk it back in short steps.
        let longest = HOOK_PULL[1]
            .min(goal_distance * a)
            .min(HOOK_DRIFT / l.abs().max(1e-6));
        let mut len = longest;
        while len >= HOOK_PULL[0] && !inside(len) {
            len -= 0.01;
        }
        (len >= HOOK_PULL[0]).then_some(len)
    };
    // The bar's centre stays well on the table too, or it tips over the border.
    let bar_on_table = |p: (f64, f64, f64)| table.outward(world(p).0) < HOOK_TABLE_MARGIN;
    // Of the hooks in reach, the one whose pull leaves the cup nearest its goal.
    let remaining = |h: &Hook| {
        let moved = (h.pull.0 - h.hook.0, h.pull.1 - h.hook.1);
        (goal_distance - moved.0).hypot(moved.1)
    };
    let plan = hooks(cup_radius, pull_length)
        .filter(|h| {
            [h.pre, h.hook, h.pull].into_iter().all(bar_on_table)
                && robust(world(h.pre), world(h.hook))
                && robust(world(h.hook), world(h.pull))
        })
        .min_by(|a, b| remaining(a).total_cmp(&remaining(b)));
    match plan {
        Some(h) if at(bar, h.hook) => h.pull,
        Some(h) if at(bar, h.pre) => h.hook,
        Some(h) => h.pre,
        None => square,
    }
}
