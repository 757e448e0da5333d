//! The scene to plan in, from what perception saw: the scenario file says which tables, objects,
//! roles and goal there are; the estimate says where each object is and how big it is.
//!
//! Each scenario object is matched to one estimated object of a compatible shape (the file's
//! shape, or any shape its randomisation may draw, of a size it may have), cheapest pair first,
//! where the cost is the distance in the table plane from where the object was last known to be
//! (seen, or put down by a plan of the run; the file's place before either) plus the difference
//! in size, weighted (so that a bar and a cup, both boxes, do not swap when the run has moved
//! them, and two cups of one size do not swap once one has left the view). The matched object is
//! then set down upright on the table under it: the planner's support test wants objects
//! resting exactly on a surface, and every object of a scenario rests on a table.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use orl_messages::{ObjectEstimate, SceneEstimate, ShapeClass};
use orl_scenario::{Scenario, SceneInstance, Shape, ShapeKind, ShapeSpec};

/// Largest gap between an estimated object's bottom and the top of the table under it, m.
pub const SUPPORT_TOLERANCE: f64 = 0.03;

/// Why an estimate does not give a scene.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneEstimateError {
    #[error(
        "scenario object `{object}` ({shape}) is not in the scene estimate (sequence {sequence}): \
         none of its {available} unmatched objects has a compatible shape{unmatched}"
    )]
    MissingObject {
        object: String,
        /// The shapes and sizes the file allows it, as people read them.
        shape: String,
        sequence: u64,
        available: usize,
        /// What those unmatched objects are (": a box ... at (...); ..."), empty when none.
        unmatched: String,
    },
    #[error("scene estimate object {index}: {reason}")]
    InvalidObject { index: usize, reason: String },
    #[error(
        "estimated `{object}` at ({x:.3}, {y:.3}, {z:.3}) with its bottom at z = {bottom:.3} \
         rests on no table of the scenario (tolerance {SUPPORT_TOLERANCE} m)"
    )]
    NoSupport {
        object: String,
        x: f64,
        y: f64,
        z: f64,
        bottom: f64,
    },
    #[error(
        "scene estimate (sequence {sequence}) is {age_s:.3} s old, older than the {max_age_s:.3} s \
         accepted"
    )]
    Stale {
        sequence: u64,
        age_s: f64,
        max_age_s: f64,
    },
}

/// Refuses an estimate captured more than `max_age_s` before `now_ns` (both CLOCK_MONOTONIC).
pub fn check_estimate_age(
    estimate: &SceneEstimate,
    now_ns: u64,
    max_age_s: f64,
) -> Result<(), SceneEstimateError> {
    let age_s = now_ns.saturating_sub(estimate.capture_time_ns) as f64 * 1e-9;
    if age_s > max_age_s {
        return Err(SceneEstimateError::Stale {
            sequence: estimate.sequence,
            age_s,
            max_age_s,
        });
    }
    Ok(())
}

fn kind_of(spec: &ShapeSpec) -> ShapeKind {
    match spec {
        ShapeSpec::Box { .. } => ShapeKind::Box,
        ShapeSpec::Cylinder { .. } => ShapeKind::Cylinder,
    }
}

fn kind_name(kind: ShapeKind) -> &'static str {
    match kind {
        ShapeKind::Box => "box",
        ShapeKind::Cylinder => "cylinder",
    }
}

fn class_kind(class: ShapeClass) -> Option<ShapeKind> {
    match class {
        ShapeClass::Box => Some(ShapeKind::Box),
        ShapeClass::Cylinder => Some(ShapeKind::Cylinder),
        ShapeClass::Sphere | ShapeClass::Unknown => None,
    }
}

/// The shapes object `name` may have in a scene of `scenario`.
fn compatible_kinds(scenario: &Scenario, name: &str, spec: &ShapeSpec) -> Vec<ShapeKind> {
    let mut kinds = vec![kind_of(spec)];
    for r in &scenario.randomize {
        if r.object.as_deref() == Some(name) {
            kinds.extend(r.shape.iter().flatten().copied());
        }
    }
    kinds
}

/// Sizes object `name` may have in a scene of `scenario`: each sorted footprint half extent
/// (smaller, larger) and the half height lie in these ranges, m.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SizeRange {
    footprint: [f64; 2],
    half_height: f64,
}

impl SizeRange {
    fn of(scenario: &Scenario, name: &str, shape: &Shape) -> Self {
        let [a, b, h] = size_signature(shape);
        let mut footprint = [a, b];
        let mut widen = |v: f64| {
            footprint[0] = footprint[0].min(v);
            footprint[1] = footprint[1].max(v);
        };
        for r in scenario
            .randomize
            .iter()
            .filter(|r| r.object.as_deref() == Some(name))
        {
            if r.shape.is_some() {
                // A drawn kind keeps the footprint radius (a box's half extents r / sqrt 2).
                let planar = shape.footprint_radius();
                widen(planar);
                widen(planar / 2f64.sqrt());
            }
            if let Some([lo, hi]) = r.half_extent_xy {
                widen(lo);
                widen(hi);
            }
        }
        Self {
            footprint,
            half_height: h,
        }
    }

    /// True when `shape` is of a size this range allows, within [`SIZE_TOLERANCE`]: a piece
    /// of another object (a bar's end seen apart) is not taken for a plate 3 times wider.
    fn admits(&self, shape: &Shape) -> bool {
        let [a, b, h] = size_signature(shape);
        let within = |v: f64, lo: f64, hi: f64| {
            v >= lo * (1.0 - SIZE_TOLERANCE.0) - SIZE_TOLERANCE.1
                && v <= hi * (1.0 + SIZE_TOLERANCE.0) + SIZE_TOLERANCE.1
        };
        let [lo, hi] = self.footprint;
        within(a, lo, hi) && within(b, lo, hi) && within(h, self.half_height, self.half_height)
    }
}

/// How far an estimated size may stray from the sizes the file allows: a share and an absolute
/// margin, m. Perception measures a fully seen object to a few millimetres (docs/figures.md);
/// the share leaves room for an object seen in part at the border of a view.
const SIZE_TOLERANCE: (f64, f64) = (0.25, 0.005);

/// An estimated object as people read it: "a box 0.300 x 0.040 x 0.040 m at (x, y, z)".
fn describe(u: &Upright) -> String {
    let size = match u.shape {
        Shape::Cuboid { half_extents: h } => format!(
            "a box {:.3} x {:.3} x {:.3} m",
            2.0 * h.x,
            2.0 * h.y,
            2.0 * h.z
        ),
        Shape::Cylinder {
            radius,
            half_height,
        } => format!(
            "a cylinder {:.3} m across, {:.3} m high",
            2.0 * radius,
            2.0 * half_height
        ),
    };
    let p = u.position;
    format!("{size} at ({:.3}, {:.3}, {:.3})", p.x, p.y, p.z)
}

/// Every object of `estimate` as people read it, with its confidence ("a box ... at (...),
/// 0.93; ..."): what a view (or views merged) gave the matching.
pub fn describe_estimate(estimate: &SceneEstimate) -> String {
    let objects: Vec<String> = estimate
        .objects()
        .iter()
        .enumerate()
        .map(|(i, o)| match upright(i, o) {
            Ok(Some(u)) => format!("{}, {:.2}", describe(&u), o.confidence),
            Ok(None) => format!(
                "a {:?} at {:?}, {:.2}",
                o.shape, o.pose.position, o.confidence
            ),
            Err(e) => e.to_string(),
        })
        .collect();
    match objects.is_empty() {
        true => "no object".into(),
        false => objects.join("; "),
    }
}

/// An estimated object in the planner's terms: upright frame, shape in that frame.
#[derive(Debug, Clone, Copy)]
struct Upright {
    position: Vector3<f64>,
    yaw: f64,
    shape: Shape,
}

/// Re-expresses an estimate in a frame whose z is the object axis nearest the world's z (a box
/// may be reported with its axes in any order), keeping the frame right-handed.
fn upright(index: usize, o: &ObjectEstimate) -> Result<Option<Upright>, SceneEstimateError> {
    let invalid = |reason: String| SceneEstimateError::InvalidObject { index, reason };
    let Some(kind) = class_kind(o.shape) else {
        return Ok(None);
    };
    let finite = o
        .pose
        .position
        .iter()
        .chain(&o.pose.orientation_xyzw)
        .chain(&o.half_extents)
        .all(|v| v.is_finite());
    if !finite {
        return Err(invalid(format!("non-finite pose or size {o:?}")));
    }
    if o.half_extents.iter().any(|&h| h <= 0.0) {
        return Err(invalid(format!(
            "half extents {:?} must be positive",
            o.half_extents
        )));
    }
    let [x, y, z, w] = o.pose.orientation_xyzw;
    let q = Quaternion::new(w, x, y, z);
    if (q.norm() - 1.0).abs() > 1e-3 {
        return Err(invalid(format!(
            "orientation {:?} is not a unit quaternion",
            o.pose.orientation_xyzw
        )));
    }
    let r: Matrix3<f64> = UnitQuaternion::from_quaternion(q)
        .to_rotation_matrix()
        .into_inner();
    let up = (0..3)
        .max_by(|&a, &b| r[(2, a)].abs().total_cmp(&r[(2, b)].abs()))
        .unwrap_or(2);
    let (ix, iy) = ((up + 1) % 3, (up + 2) % 3);
    // Cyclic order keeps the frame right-handed; a z pointing down flips x with it.
    let sign = r[(2, up)].signum();
    let x_axis = r.column(ix) * sign;
    let yaw = x_axis.y.atan2(x_axis.x);
    let he = o.half_extents;
    let shape = match kind {
        ShapeKind::Box => Shape::Cuboid {
            half_extents: Vector3::new(he[ix], he[iy], he[up]),
        },
        ShapeKind::Cylinder => Shape::Cylinder {
            radius: 0.5 * (he[ix] + he[iy]),
            half_height: he[up],
        },
    };
    Ok(Some(Upright {
        position: Vector3::from(o.pose.position),
        yaw,
        shape,
    }))
}

fn kind_of_shape(shape: &Shape) -> ShapeKind {
    match shape {
        Shape::Cuboid { .. } => ShapeKind::Box,
        Shape::Cylinder { .. } => ShapeKind::Cylinder,
    }
}

/// Sorted footprint half extents and the half height: a size that ignores yaw and axis order.
fn size_signature(shape: &Shape) -> [f64; 3] {
    match *shape {
        Shape::Cuboid { half_extents: h } => [h.x.min(h.y), h.x.max(h.y), h.z],
        Shape::Cylinder {
            radius,
            half_height,
        } => [radius, radius, half_height],
    }
}

/// True when `seen` has the three extents of `upright` (to [`SIZE_TOLERANCE`]) but another
/// height: the object lies on its side. A sweep that tips a cup over leaves it so (multi-
/// retrieve seed 4 through the stack), and the run names the cause instead of a cup not found.
fn lying_down(upright: &Shape, seen: &Shape) -> bool {
    let extents = |shape: &Shape| {
        let [a, b, h] = size_signature(shape);
        let mut e = [a, b, h];
        e.sort_by(f64::total_cmp);
        (e, h)
    };
    let ((want, height), (got, seen_height)) = (extents(upright), extents(seen));
    let close =
        |p: f64, q: f64| (p - q).abs() <= SIZE_TOLERANCE.0 * p.max(q) * 0.5 + SIZE_TOLERANCE.1;
    want.iter().zip(&got).all(|(&p, &q)| close(p, q)) && !close(height, seen_height)
}

/// True when `p` lies over the footprint of `u` (within a centimetre) in the table plane.
fn covers(u: &Upright, p: &Vector3<f64>) -> bool {
    let d = p.xy() - u.position.xy();
    let (c, s) = (u.yaw.cos(), u.yaw.sin());
    let local = nalgebra::Vector2::new(c * d.x + s * d.y, -s * d.x + c * d.y);
    match u.shape {
        Shape::Cuboid { half_extents: h } => {
            local.x.abs() <= h.x + 0.01 && local.y.abs() <= h.y + 0.01
        }
        Shape::Cylinder { radius, .. } => local.norm() <= radius + 0.01,
    }
}

/// Metres of distance one metre of size difference counts as in [`match_cost`]. Objects move
/// during a run (a swept cup lands where the file has the bar) but keep their size, which
/// perception measures to a few millimetres: a centimetre of size outweighs 10 cm of place.
const SIZE_WEIGHT: f64 = 10.0;

fn match_cost(known_pose: &Isometry3<f64>, file_shape: &Shape, estimate: &Upright) -> f64 {
    let t = known_pose.translation.vector;
    let dxy = (t.xy() - estimate.position.xy()).norm();
    let (a, b) = (size_signature(file_shape), size_signature(&estimate.shape));
    dxy + SIZE_WEIGHT * a.iter().zip(&b).map(|(p, q)| (p - q).abs()).sum::<f64>()
}

/// Largest angle between a seen edge and the side of a table it is taken for, rad: above the
/// ±5° a scenario may turn a table by.
const EDGE_ANGLE: f64 = 0.17;
/// Largest distance of a seen edge's midpoint from that side's line, m: what a 5° turn moves
/// the end of a 1 m side, with room.
const EDGE_OFFSET: f64 = 0.08;
/// Edges at most this far from a table's top height belong to it, m.
const EDGE_HEIGHT: f64 = 0.02;

/// Moves each table of `scene` (the file's nominal pose) to where perception sees its
/// edges: the file gives a table's size, the edges its yaw and where its sides are. Each seen
/// edge is taken for the side it runs along (within [`EDGE_ANGLE`] and [`EDGE_OFFSET`]);
/// the yaw is corrected by the length-weighted mean turn of the matched edges, then the
/// centre by the least-squares shift that puts each matched side on its edge. A table with no
/// matched edge keeps the file's pose; one seen along parallel sides only keeps its position
/// along them. This matters most where a skill works at a table's edge (EdgePush).
pub fn fit_tables(scene: &mut SceneInstance, edges: &[orl_messages::TableEdge]) {
    let base = scene.robot.base;
    for table in &mut scene.tables {
        let top = table.top_z();
        let yaw0 = table.pose.rotation.euler_angles().2;
        let centre = table.pose.translation.vector.xy();
        let (hx, hy) = (table.half_extents.x, table.half_extents.y);
        // (side's outward normal angle, half extent along it), in the table's frame.
        let sides = [(0.0, hx), (FRAC_PI_2, hy), (PI, hx), (-FRAC_PI_2, hy)];
        let mut matched = Vec::new();
        for e in edges {
            let a = base * nalgebra::Point3::from(e.start);
            let b = base * nalgebra::Point3::from(e.end);
            if (0.5 * (a.z + b.z) - top).abs() > EDGE_HEIGHT {
                continue;
            }
            let d = (b - a).xy();
            let length = d.norm();
            if length < 1e-3 {
                continue;
            }
            let mid = (0.5 * (a.coords + b.coords)).xy();
            for &(normal_angle, half) in &sides {
                let n_angle = yaw0 + normal_angle;
                let n = nalgebra::Vector2::new(n_angle.cos(), n_angle.sin());
                // The side runs across its normal; the edge's turn from it, folded.
                let turn = wrap_half_turn(d.y.atan2(d.x) - (n_angle + FRAC_PI_2));
                let offset = (mid - centre).dot(&n) - half;
                if turn.abs() <= EDGE_ANGLE && offset.abs() <= EDGE_OFFSET {
                    matched.push((normal_angle, half, turn, mid, length));
                }
            }
        }
        if matched.is_empty() {
            continue;
        }
        let weight: f64 = matched.iter().map(|m| m.4).sum();
        let turn = matched.iter().map(|m| m.2 * m.4).sum::<f64>() / weight;
        let yaw = yaw0 + turn;
        // Least squares for the centre's shift c: n_i . (mid_i - centre - c) = half_i.
        let mut ata = nalgebra::Matrix2::<f64>::zeros();
        let mut atb = nalgebra::Vector2::<f64>::zeros();
        for &(normal_angle, half, _, mid, length) in &matched {
            let n_angle = yaw + normal_angle;
            let n = nalgebra::Vector2::new(n_angle.cos(), n_angle.sin());
            let r = (mid - centre).dot(&n) - half;
            ata += length * n * n.transpose();
            atb += length * r * n;
        }
        // Unseen directions stay where the file has them (a small ridge).
        let shift = (ata + nalgebra::Matrix2::identity() * 1e-6 * weight)
            .try_inverse()
            .map_or(nalgebra::Vector2::zeros(), |inv| inv * atb);
        tracing::debug!(
            table = %table.name,
            edges = matched.len(),
            turn_rad = turn,
            shift_x = shift.x,
            shift_y = shift.y,
            "table fitted to the seen edges"
        );
        let z = table.pose.translation.z;
        table.pose = Isometry3::from_parts(
            Translation3::new(centre.x + shift.x, centre.y + shift.y, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        );
    }
}

/// `angle` in [-pi/2, pi/2): a line's direction has no sign.
fn wrap_half_turn(angle: f64) -> f64 {
    (angle + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2
}

/// The scene of `scenario` with its objects where `estimate` saw them.
///
/// Tables, regions, robot, camera, goal, roles, masses and frictions come from the file (its
/// nominal scene); each object's pose and size from its matched estimate, set down on the
/// table under it. An object of the file that no estimate matches is an error naming it;
/// estimated objects that match nothing (clutter, the robot's own fingers) are left out.
pub fn scene_from_estimate(
    scenario: &Scenario,
    estimate: &SceneEstimate,
) -> Result<SceneInstance, SceneEstimateError> {
    scene_from_estimate_knowing(scenario, estimate, &[])
}

/// Where a run last knew objects to be, by name: seen, or put down by one of its plans since.
pub type KnownPlaces = [(String, Isometry3<f64>)];

/// [`scene_from_estimate`], each object matched near where `known` has it rather than near
/// its place in the file. Two cups of one size are told apart only by place: in
/// multi-retrieve seeds 1 and 2 the first cup, placed on the back table out of the view, took
/// the second cup's sweep-moved estimate (nearer its place in the file), and the second was
/// looked for in vain.
pub fn scene_from_estimate_knowing(
    scenario: &Scenario,
    estimate: &SceneEstimate,
    known: &KnownPlaces,
) -> Result<SceneInstance, SceneEstimateError> {
    let (scene, mut missing) = partial_scene(scenario, estimate, known)?;
    match missing.is_empty() {
        true => Ok(scene),
        false => Err(missing.swap_remove(0)),
    }
}

/// [`scene_from_estimate`] for what was seen: the scene holds the file's objects the estimate
/// matched, and each one it did not is returned as its [`SceneEstimateError::MissingObject`]
/// (the scene keeps the object's table from the file in `support` of the nominal scene).
pub fn partial_scene(
    scenario: &Scenario,
    estimate: &SceneEstimate,
    known: &KnownPlaces,
) -> Result<(SceneInstance, Vec<SceneEstimateError>), SceneEstimateError> {
    let mut scene = scenario.nominal();
    fit_tables(&mut scene, estimate.edges());
    let mut seen = Vec::new();
    // An estimate resting on no table is no object of the task: a low table's corner, seen
    // from a survey view behind the base, was taken for the bar in serving seed 3 and the
    // scene refused. It is left out of the matching, so the object it would have matched
    // is missing and looked for, and named beside the unmatched ones.
    let mut floating = Vec::new();
    for (i, o) in estimate.objects().iter().enumerate() {
        if let Some(u) = upright(i, o)? {
            let rests = scene
                .table_under(&u.position, &u.shape)
                .is_some_and(|(_, gap)| gap <= SUPPORT_TOLERANCE);
            match rests {
                true => seen.push(u),
                false => floating.push(format!(
                    "{} (on no table, bottom at z = {:.3})",
                    describe(&u),
                    u.position.z - u.shape.half_height()
                )),
            }
        }
    }
    // The shapes and sizes the file allows each of its objects.
    let allowed: Vec<(Vec<ShapeKind>, SizeRange)> = scene
        .objects
        .iter()
        .zip(&scenario.objects)
        .map(|(object, spec)| {
            (
                compatible_kinds(scenario, &spec.name, &spec.shape),
                SizeRange::of(scenario, &spec.name, &object.shape),
            )
        })
        .collect();
    // Every compatible (file object, estimate) pair, cheapest first; each side used once.
    let mut pairs = Vec::new();
    for (oi, (object, (kinds, sizes))) in scene.objects.iter().zip(&allowed).enumerate() {
        let last_known = known
            .iter()
            .find(|(name, _)| *name == object.name)
            .map_or(&object.pose, |(_, pose)| pose);
        for (ei, e) in seen.iter().enumerate() {
            if kinds.contains(&kind_of_shape(&e.shape)) && sizes.admits(&e.shape) {
                pairs.push((match_cost(last_known, &object.shape, e), oi, ei));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut object_match = vec![None; scene.objects.len()];
    let mut used = vec![false; seen.len()];
    for (_, oi, ei) in pairs {
        if object_match[oi].is_none() && !used[ei] {
            object_match[oi] = Some(ei);
            used[ei] = true;
        }
    }
    let mut missing = Vec::new();
    for (oi, matched) in object_match.iter().enumerate() {
        let object = &scene.objects[oi];
        let Some(ei) = *matched else {
            let (kinds, sizes) = &allowed[oi];
            let kinds: Vec<&str> = kinds.iter().copied().map(kind_name).collect();
            let unmatched: Vec<String> = seen
                .iter()
                .zip(&used)
                .filter(|(_, u)| !**u)
                .map(|(e, _)| {
                    // A piece of a matched object seen apart (the bar's end at a view's
                    // border, serving seed 4) is no object lying down, whatever its size.
                    let piece = seen
                        .iter()
                        .zip(&used)
                        .any(|(m, u)| *u && covers(m, &e.position));
                    (e, !piece && lying_down(&object.shape, &e.shape))
                })
                .map(|(e, lying)| match lying {
                    true => format!(
                        "{} (the size of `{}` lying on its side: knocked over?)",
                        describe(e),
                        object.name
                    ),
                    false => describe(e),
                })
                .chain(floating.iter().cloned())
                .collect();
            missing.push(SceneEstimateError::MissingObject {
                object: object.name.clone(),
                shape: format!(
                    "{}, half extents {:.3}-{:.3} m, {:.3} m high",
                    kinds.join(" or "),
                    sizes.footprint[0],
                    sizes.footprint[1],
                    2.0 * sizes.half_height
                ),
                sequence: estimate.sequence,
                available: estimate.objects().len() - used.iter().filter(|u| **u).count(),
                unmatched: match unmatched.is_empty() {
                    true => String::new(),
                    false => format!(": {}", unmatched.join("; ")),
                },
            });
            continue;
        };
        let e = seen[ei];
        let bottom = e.position.z - e.shape.half_height();
        let support = scene
            .table_under(&e.position, &e.shape)
            .filter(|(_, gap)| *gap <= SUPPORT_TOLERANCE)
            .map(|(t, _)| (t.name.clone(), t.top_z()));
        let Some((support, top)) = support else {
            return Err(SceneEstimateError::NoSupport {
                object: object.name.clone(),
                x: e.position.x,
                y: e.position.y,
                z: e.position.z,
                bottom,
            });
        };
        let pose = Isometry3::from_parts(
            Translation3::new(e.position.x, e.position.y, top + e.shape.half_height()),
            Rotation3::from_axis_angle(&Vector3::z_axis(), e.yaw).into(),
        );
        let object = &mut scene.objects[oi];
        object.shape = e.shape;
        object.support = support;
        object.pose = pose;
    }
    let seen: Vec<bool> = object_match.iter().map(Option::is_some).collect();
    let mut index = 0;
    scene.objects.retain(|_| {
        index += 1;
        seen[index - 1]
    });
    scene.seed = None;
    Ok((scene, missing))
}

#[cfg(test)]
mod tests {
    use super::*;
    use orl_messages::Pose;

    fn load(name: &str) -> Scenario {
        let path = format!("{}/../../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        Scenario::load(path).unwrap()
    }

    fn pose_message(p: &Isometry3<f64>) -> Pose {
        let q = p.rotation.quaternion();
        Pose {
            position: p.translation.vector.into(),
            orientation_xyzw: [q.i, q.j, q.k, q.w],
        }
    }

    /// The estimate a perfect perception would report for `scene`, objects in reverse order.
    fn ground_truth(scene: &SceneInstance) -> Box<SceneEstimate> {
        let mut estimate = orl_messages::boxed_default::<SceneEstimate>();
        estimate.sequence = 42;
        for o in scene.objects.iter().rev() {
            let (shape, half_extents) = match o.shape {
                Shape::Cuboid { half_extents } => (ShapeClass::Box, half_extents.into()),
                Shape::Cylinder {
                    radius,
                    half_height,
                } => (ShapeClass::Cylinder, [radius, radius, half_height]),
            };
            let mut e = ObjectEstimate::default();
            e.shape = shape;
            e.pose = pose_message(&o.pose);
            e.half_extents = half_extents;
            e.confidence = 1.0;
            estimate.push_object(e).unwrap();
        }
        estimate
    }

    fn assert_same_objects(got: &SceneInstance, want: &SceneInstance, tolerance: f64) {
        assert_eq!(got.objects.len(), want.objects.len());
        for (g, w) in got.objects.iter().zip(&want.objects) {
            assert_eq!(g.name, w.name);
            assert_eq!(g.role, w.role);
            assert_eq!(g.support, w.support, "{}", g.name);
            let dp = (g.pose.translation.vector - w.pose.translation.vector).norm();
            assert!(dp < tolerance, "{}: {dp} m off", g.name);
            // Symmetric shapes: compare the footprint, not the yaw of a cylinder.
            let (gs, ws) = (size_signature(&g.shape), size_signature(&w.shape));
            assert!(
                gs.iter().zip(&ws).all(|(a, b)| (a - b).abs() < tolerance),
                "{}: {gs:?} vs {ws:?}",
                g.name
            );
            // A box may come back with its axes renamed: compare the box in the world.
            if let (Shape::Cuboid { half_extents: gh }, Shape::Cuboid { half_extents: wh }) =
                (g.shape, w.shape)
            {
                let world = |p: &Isometry3<f64>, h: Vector3<f64>| {
                    p.rotation.to_rotation_matrix().matrix().abs() * h
                };
                let d = (world(&g.pose, gh) - world(&w.pose, wh)).norm();
                assert!(d < tolerance, "{}: box {d} m off", g.name);
            }
        }
        assert_eq!(got.tables, want.tables);
        assert_eq!(got.goal, want.goal);
    }

    #[test]
    fn the_tables_are_turned_and_moved_to_the_edges_perception_sees() {
        let scenario = load("edge-push");
        for seed in 1..=5 {
            let truth = scenario.instantiate(seed).unwrap();
            let table = truth.table("low_table").unwrap().clone();
            let top = table.top_z();
            let (hx, hy) = (table.half_extents.x, table.half_extents.y);
            let at = |x: f64, y: f64| {
                let p = table.pose * nalgebra::Point3::new(x, y, 0.0);
                [p.x, p.y, top]
            };
            // Parts of the near side and of the +y side, as a view from home shows them, and
            // an edge of another surface (the floor's) that matches no side.
            let mut estimate = ground_truth(&truth);
            for (a, b) in [(at(-hx, -0.2), at(-hx, 0.15)), (at(-0.3, hy), at(0.1, hy))] {
                estimate
                    .push_edge(orl_messages::TableEdge { start: a, end: b })
                    .unwrap();
            }
            estimate
                .push_edge(orl_messages::TableEdge {
                    start: [0.3, 0.9, 0.0],
                    end: [0.9, 0.9, 0.0],
                })
                .unwrap();
            let mut scene = scenario.nominal();
            fit_tables(&mut scene, estimate.edges());
            let fitted = scene.table("low_table").unwrap();
            let yaw = |t: &orl_scenario::Table| t.pose.rotation.euler_angles().2;
            assert!((yaw(fitted) - yaw(&table)).abs() < 1e-9, "seed {seed}");
            let d = (fitted.pose.translation.vector - table.pose.translation.vector).norm();
            assert!(d < 1e-9, "seed {seed}: {d} m off");
            // The high table, seen nowhere, keeps the file's pose.
            assert_eq!(
                scene.table("high_table"),
                scenario.nominal().table("high_table")
            );
        }
    }

    #[test]
    fn a_ground_truth_estimate_gives_back_the_scene() {
        let scenario = load("pick-place");
        for seed in 0..5 {
            let scene = scenario.instantiate(seed).unwrap();
            let back = scene_from_estimate(&scenario, &ground_truth(&scene)).unwrap();
            assert_same_objects(&back, &scene, 1e-9);
            // Exactly on its table, as the planner's support test wants.
            let cup = back.object("cup").unwrap();
            let top = back.table("low_table").unwrap().top_z();
            assert!((cup.pose.translation.z - top - 0.03).abs() < 1e-12);
        }
        // Three objects, two of them boxes: each finds its own estimate.
        let serving = load("serving");
        let scene = serving.nominal();
        let back = scene_from_estimate(&serving, &ground_truth(&scene)).unwrap();
        assert_same_objects(&back, &scene, 1e-9);
    }

    #[test]
    fn a_noisy_tilted_estimate_with_permuted_axes_is_set_down_upright() {
        let scenario = load("serving");
        let scene = scenario.nominal();
        let mut estimate = ground_truth(&scene);
        // The bar reported with its long axis as the frame's z, tilted 2 degrees, 4 mm high.
        let bar = scene.object("bar").unwrap();
        let Shape::Cuboid { half_extents: h } = bar.shape else {
            panic!("the bar is a box")
        };
        let permute =
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2);
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.035);
        let mut pose = bar.pose;
        pose.rotation = tilt * bar.pose.rotation * permute;
        pose.translation.vector.z += 0.004;
        let index = scene.objects.len() - 1 - 1; // reverse order: bar is second
        let mut objects: Vec<ObjectEstimate> = estimate.objects().to_vec();
        objects[index].pose = pose_message(&pose);
        objects[index].half_extents = [h.z, h.y, h.x];
        estimate.clear();
        for o in objects {
            estimate.push_object(o).unwrap();
        }
        let back = scene_from_estimate(&scenario, &estimate).unwrap();
        assert_same_objects(&back, &scene, 2e-3);
        let up = back.object("bar").unwrap().pose.rotation * Vector3::z();
        assert!((up.z - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_missing_object_is_named() {
        let scenario = load("serving");
        let scene = scenario.nominal();
        let mut estimate = ground_truth(&scene);
        // Drop the plate (first in the file, last in the estimate) and add a sphere.
        let objects: Vec<ObjectEstimate> = estimate.objects()[..2].to_vec();
        estimate.clear();
        for o in objects {
            estimate.push_object(o).unwrap();
        }
        let mut sphere = ObjectEstimate::default();
        sphere.shape = ShapeClass::Sphere;
        sphere.half_extents = [0.05; 3];
        estimate.push_object(sphere).unwrap();
        let err = scene_from_estimate(&scenario, &estimate).unwrap_err();
        assert_eq!(
            err,
            SceneEstimateError::MissingObject {
                object: "plate".into(),
                shape: "cylinder, half extents 0.080-0.080 m, 0.030 m high".into(),
                sequence: 42,
                available: 1,
                unmatched: String::new(),
            }
        );
        assert!(err.to_string().contains("`plate`"), "{err}");
    }

    #[test]
    fn a_small_cylinder_is_not_taken_for_the_plate_and_is_described() {
        // Seen during serving's EdgePush: the bar's end apart from the bar, 2.3 cm in radius,
        // had been matched to the 8 cm plate, which was out of view.
        let scenario = load("serving");
        let scene = scenario.nominal();
        let mut estimate = ground_truth(&scene);
        let mut objects: Vec<ObjectEstimate> = estimate.objects()[..2].to_vec();
        let mut piece = ObjectEstimate::default();
        piece.shape = ShapeClass::Cylinder;
        piece.pose.position = [0.579, -0.123, 0.17];
        piece.pose.orientation_xyzw = [0.0, 0.0, 0.0, 1.0];
        piece.half_extents = [0.023, 0.023, 0.02];
        objects.push(piece);
        estimate.clear();
        for o in objects {
            estimate.push_object(o).unwrap();
        }
        let err = scene_from_estimate(&scenario, &estimate).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("`plate`"), "{text}");
        assert!(
            text.contains("a cylinder 0.046 m across, 0.040 m high at (0.579, -0.123, 0.170)"),
            "{text}"
        );
        // The plate itself, seen a little small at the border of a view, still matches.
        piece.pose.position = [0.55, 0.1, 0.165];
        piece.half_extents = [0.065, 0.065, 0.015];
        let mut objects: Vec<ObjectEstimate> = estimate.objects()[..2].to_vec();
        objects.push(piece);
        estimate.clear();
        for o in objects {
            estimate.push_object(o).unwrap();
        }
        let back = scene_from_estimate(&scenario, &estimate).unwrap();
        assert!(back.object("plate").is_some());
    }

    #[test]
    fn a_randomised_size_widens_what_an_object_may_measure() {
        // The edge-push plate: a cylinder or a box, 6 to 10 cm half extent.
        let scenario = load("edge-push");
        let plate = scenario.nominal();
        let plate = plate.object("plate").unwrap();
        let range = SizeRange::of(&scenario, "plate", &plate.shape);
        let box_of = |x: f64, y: f64| Shape::Cuboid {
            half_extents: Vector3::new(x, y, 0.015),
        };
        assert!(range.admits(&box_of(0.06, 0.10)));
        assert!(range.admits(&box_of(0.1, 0.1)));
        assert!(!range.admits(&box_of(0.02, 0.02)), "{range:?}");
        assert!(!range.admits(&box_of(0.2, 0.1)), "{range:?}");
        assert!(!range.admits(&Shape::Cuboid {
            half_extents: Vector3::new(0.08, 0.08, 0.05)
        }));
    }

    #[test]
    fn two_views_that_each_miss_an_object_give_the_scene_together() {
        let scenario = load("serving");
        let scene = scenario.instantiate(3).unwrap();
        let all = ground_truth(&scene);
        let view = |keep: &[usize]| {
            let mut e = orl_messages::boxed_default::<SceneEstimate>();
            e.sequence = 7;
            for &i in keep {
                e.push_object(all.objects()[i]).unwrap();
            }
            e
        };
        // The estimate lists the file's objects (plate, bar, cup) in reverse.
        let (first, second) = (view(&[1, 2]), view(&[0, 1]));
        let (partial, missing) = partial_scene(&scenario, &first, &[]).unwrap();
        assert_eq!(missing.len(), 1);
        assert!(missing[0].to_string().contains("`cup`"), "{}", missing[0]);
        assert_eq!(partial.objects.len(), 2);
        assert!(partial.object("cup").is_none());
        // The object both saw counts once; together they give the scene.
        let merged = SceneEstimate::merge_views(&first, &second);
        assert_eq!(merged.objects().len(), 3);
        let together = scene_from_estimate(&scenario, &merged).unwrap();
        assert_same_objects(&together, &scene, 1e-6);
        assert!(scene_from_estimate(&scenario, &first).is_err());
    }

    #[test]
    fn an_object_seen_twice_is_taken_from_the_surer_view() {
        // Serving seed 9 through the stack: the survey's last view cut the cup at the image
        // border and saw a cylinder 5 cm across (confidence 0.07); the view before had the
        // whole box. The merged scene had only the cylinder, and the cup went unmatched.
        let scenario = load("serving");
        let scene = scenario.instantiate(9).unwrap();
        let whole = ground_truth(&scene);
        let mut cut = whole.clone();
        cut.clear();
        for o in whole.objects() {
            let mut o = *o;
            if o.shape == ShapeClass::Box && o.half_extents[0] < 0.03 {
                o.shape = ShapeClass::Cylinder;
                o.half_extents = [0.025, 0.025, 0.03];
                o.pose.position[0] += 0.004;
                o.confidence = 0.07;
            }
            cut.push_object(o).unwrap();
        }
        for (before, now) in [(&whole, &cut), (&cut, &whole)] {
            let merged = SceneEstimate::merge_views(before, now);
            assert_eq!(merged.objects().len(), 3);
            assert_same_objects(
                &scene_from_estimate(&scenario, &merged).unwrap(),
                &scene,
                1e-6,
            );
        }
        assert!(scene_from_estimate(&scenario, &cut).is_err());
    }

    #[test]
    fn a_bar_and_a_cup_that_swapped_places_keep_their_names() {
        // After a sweep the cup may rest where the file has the bar, and the bar near the
        // cup's place in the file: size, not place, tells them apart.
        let scenario = load("retrieve");
        let mut scene = scenario.nominal();
        let (bar, cup) = (
            scene.object("bar").unwrap().pose,
            scene.object("cup").unwrap().pose,
        );
        for o in &mut scene.objects {
            let other = if o.name == "bar" { cup } else { bar };
            o.pose.translation.vector.x = other.translation.vector.x;
            o.pose.translation.vector.y = other.translation.vector.y;
        }
        let got = scene_from_estimate(&scenario, &ground_truth(&scene)).unwrap();
        assert_same_objects(&got, &scene, 1e-6);
    }

    #[test]
    fn a_cup_out_of_view_does_not_take_the_other_cups_estimate() {
        // Multi-retrieve seed 2 through the stack: cup1 placed on the back table, out of the
        // view; cup2 swept to (0.565, 0.103), nearer cup1's place in the file than its own.
        let scenario = load("multi-retrieve");
        let mut scene = scenario.nominal();
        let cup2 = scene.objects.iter_mut().find(|o| o.name == "cup2").unwrap();
        cup2.pose.translation.vector.x = 0.565;
        cup2.pose.translation.vector.y = 0.103;
        let mut in_view = scene.clone();
        in_view.objects.retain(|o| o.name != "cup1");
        let estimate = ground_truth(&in_view);
        // With the file's places alone, cup1 takes it.
        let (taken, _) = partial_scene(&scenario, &estimate, &[]).unwrap();
        assert!(taken.object("cup2").is_none());
        // Knowing where the run left cup1 (and saw cup2 before its sweep), cup2 keeps it.
        let known = [
            (
                "cup1".to_owned(),
                Isometry3::translation(-0.354, -0.096, 0.18),
            ),
            (
                "cup2".to_owned(),
                Isometry3::translation(0.852, -0.219, 0.18),
            ),
        ];
        let (partial, missing) = partial_scene(&scenario, &estimate, &known).unwrap();
        let got = partial.object("cup2").unwrap().pose.translation.vector;
        assert!((got.xy() - Vector3::new(0.565, 0.103, 0.0).xy()).norm() < 1e-6);
        assert_eq!(missing.len(), 1);
        assert!(
            matches!(&missing[0], SceneEstimateError::MissingObject { object, .. } if object == "cup1"),
            "{missing:?}"
        );
    }

    #[test]
    fn a_cup_on_its_side_is_named_as_knocked_over_and_a_piece_of_the_bar_is_not() {
        // Multi-retrieve seed 4 through the stack: a sweep tipped cup1 over; perception saw
        // a box 0.061 x 0.042 x 0.040 m, and the bar.
        let scenario = load("multi-retrieve");
        let mut scene = scenario.nominal();
        let cup1 = scene.objects.iter_mut().find(|o| o.name == "cup1").unwrap();
        cup1.shape = Shape::Cuboid {
            half_extents: Vector3::new(0.0305, 0.021, 0.02),
        };
        cup1.pose = Isometry3::translation(0.752, -0.071, 0.17);
        let err = scene_from_estimate(&scenario, &ground_truth(&scene)).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("scenario object `cup1`"), "{text}");
        assert!(
            text.contains("(the size of `cup1` lying on its side: knocked over?)"),
            "{text}"
        );
        // A piece of the bar seen apart, over the bar, is not named so (serving seed 4:
        // the cup had fallen off the table, and the bar's end was taken for it).
        let mut scene = scenario.nominal();
        let bar = scene.object("bar").unwrap().pose;
        let cup1 = scene.objects.iter_mut().find(|o| o.name == "cup1").unwrap();
        cup1.shape = Shape::Cuboid {
            half_extents: Vector3::new(0.0305, 0.021, 0.02),
        };
        cup1.pose = bar * Isometry3::translation(0.12, 0.0, 0.0);
        let text = scene_from_estimate(&scenario, &ground_truth(&scene))
            .unwrap_err()
            .to_string();
        assert!(text.contains("scenario object `cup1`"), "{text}");
        assert!(!text.contains("knocked over"), "{text}");
        // The bar's fragment seen at a view's border is no cup lying down.
        assert!(!lying_down(
            &scene.object("cup2").unwrap().shape,
            &Shape::Cuboid {
                half_extents: Vector3::new(0.07, 0.02, 0.02)
            }
        ));
    }

    #[test]
    fn floating_objects_are_left_out_and_bad_numbers_and_stale_estimates_refused() {
        let scenario = load("pick-place");
        let scene = scenario.nominal();
        let mut estimate = ground_truth(&scene);
        let mut cup = estimate.objects()[0];
        // 10 cm above its table: no object of the task, so the cup is missing, and the
        // floating estimate is named.
        cup.pose.position[2] += 0.1;
        estimate.clear();
        estimate.push_object(cup).unwrap();
        let err = scene_from_estimate(&scenario, &estimate).unwrap_err();
        assert!(
            matches!(err, SceneEstimateError::MissingObject { ref object, .. } if object == "cup"),
            "{err}"
        );
        assert!(
            err.to_string().contains("on no table, bottom at z ="),
            "{err}"
        );
        cup.pose.position[2] = f64::NAN;
        estimate.clear();
        estimate.push_object(cup).unwrap();
        let err = scene_from_estimate(&scenario, &estimate).unwrap_err();
        assert!(
            matches!(err, SceneEstimateError::InvalidObject { index: 0, .. }),
            "{err}"
        );
        estimate.capture_time_ns = 1_000_000_000;
        assert!(check_estimate_age(&estimate, 1_400_000_000, 0.5).is_ok());
        let err = check_estimate_age(&estimate, 2_000_000_000, 0.5).unwrap_err();
        assert!(err.to_string().contains("1.000 s old"), "{err}");
    }
}
