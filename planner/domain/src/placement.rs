//! Stable placements: an object standing upright on a table's top or in a region of it,
//! wholly inside the surface, at a uniformly drawn position and yaw; or, for an object the
//! hand can hold only by its rim (the plate), overhanging a table's side so that the lower
//! finger passes under it.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use orl_grasps::HandGeometry;
use orl_scenario::{SceneInstance, Shape};
use rand::Rng;

/// A flat rectangle objects can stand on: a table top or a region of one.
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    pub name: String,
    /// Centre of the rectangle on the top; its x and y axes span the rectangle.
    pub frame: Isometry3<f64>,
    pub half_size: [f64; 2],
    /// A table's whole top (its sides are edges something can overhang), not a region of it.
    pub is_table: bool,
}

impl Surface {
    /// Every table top and region of a scene.
    pub fn all(scene: &SceneInstance) -> Vec<Surface> {
        let tables = scene.tables.iter().map(|t| Surface {
            name: t.name.clone(),
            frame: Isometry3::from_parts(
                Translation3::new(t.pose.translation.x, t.pose.translation.y, t.top_z()),
                t.pose.rotation,
            ),
            half_size: [t.half_extents.x, t.half_extents.y],
            is_table: true,
        });
        let regions = scene.regions.iter().map(|r| Surface {
            name: r.name.clone(),
            frame: Isometry3::translation(r.center.x, r.center.y, r.center.z),
            half_size: [r.half_size.x, r.half_size.y],
            is_table: false,
        });
        tables.chain(regions).collect()
    }

    /// True when an object of `shape` at world pose `pose` stands on this surface with its
    /// whole footprint inside it.
    pub fn supports(&self, shape: &Shape, pose: &Isometry3<f64>) -> bool {
        let local = self.frame.inverse() * pose;
        let up = local.rotation * Vector3::z();
        let yaw = local.rotation.euler_angles().2;
        let [ex, ey] = footprint_half_extents(shape, yaw);
        up.z > 1.0 - 1e-9
            && (local.translation.z - shape.half_height()).abs() < 1e-6
            && local.translation.x.abs() + ex <= self.half_size[0] + 1e-9
            && local.translation.y.abs() + ey <= self.half_size[1] + 1e-9
    }

    /// True when an object of `shape` at `pose` stands upright on this surface with its centre
    /// over it: how an object held by its rim is put down, overhanging a side.
    pub fn bears(&self, shape: &Shape, pose: &Isometry3<f64>) -> bool {
        let local = self.frame.inverse() * pose;
        let up = local.rotation * Vector3::z();
        up.z > 1.0 - 1e-9
            && (local.translation.z - shape.half_height()).abs() < 1e-6
            && local.translation.x.abs() < self.half_size[0]
            && local.translation.y.abs() < self.half_size[1]
    }

    /// How far the footprint of an object of `shape` at `pose` reaches past this table's
    /// furthest side, m (negative: that far inside all of them); `None` unless it stands at
    /// the top's height, within `height_tolerance`, on a table (a region has no side).
    pub fn overhang(
        &self,
        shape: &Shape,
        pose: &Isometry3<f64>,
        height_tolerance: f64,
    ) -> Option<f64> {
        let local = self.frame.inverse() * pose;
        if !self.is_table || (local.translation.z - shape.half_height()).abs() > height_tolerance {
            return None;
        }
        let [ex, ey] = footprint_half_extents(shape, local.rotation.euler_angles().2);
        let past_x = local.translation.x.abs() + ex - self.half_size[0];
        let past_y = local.translation.y.abs() + ey - self.half_size[1];
        Some(past_x.max(past_y))
    }

    /// A uniformly drawn placement (yaw first, then the position among those that keep the
    /// footprint inside), or `None` if the object does not fit at the drawn yaw.
    pub fn sample(&self, shape: &Shape, rng: &mut impl Rng) -> Option<Isometry3<f64>> {
        let yaw = rng.random_range(-PI..PI);
        let [ex, ey] = footprint_half_extents(shape, yaw);
        let (hx, hy) = (self.half_size[0] - ex, self.half_size[1] - ey);
        if hx < 0.0 || hy < 0.0 {
            return None;
        }
        let x = if hx > 0.0 {
            rng.random_range(-hx..=hx)
        } else {
            0.0
        };
        let y = if hy > 0.0 {
            rng.random_range(-hy..=hy)
        } else {
            0.0
        };
        let centre = self.frame * Point3::new(x, y, shape.half_height());
        let rotation = self.frame.rotation * UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        Some(Isometry3::from_parts(
            Translation3::from(centre.coords),
            rotation,
        ))
    }
}

/// How far an overhanging object reaches past a table's side, and how far its centre stays
/// inside it, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Overhang {
    /// The least reach past the side (what the fingers need under the rim).
    pub min: f64,
    /// How far inside the side the centre stays at the most reach (so the object does not tip).
    pub centre_inside: f64,
}

impl Overhang {
    /// The reach past the side that `shape` can be given when the hand holds it at `held` (a
    /// horizontal direction in its frame, from its centre to the rim): `None` when even the
    /// least reach would put the centre too near the side. It depends on the shape and the
    /// grasp only, so a sampler can say once that no edge placement exists.
    pub fn range(&self, shape: &Shape, held: Vector2<f64>) -> Option<[f64; 2]> {
        let max = extent_along(shape, held)? - self.centre_inside;
        (self.min <= max).then_some([self.min, max])
    }
}

impl Surface {
    /// A placement whose footprint overhangs one side of a table's top by a reach drawn from
    /// [`Overhang::range`], its centre still over the top: side and position along the side
    /// drawn uniformly. The object is turned so that `held`, a horizontal direction in its
    /// frame (from its centre to where the hand holds the rim), points straight out across
    /// the side: the fingers then close on the overhang and the lower one passes under it.
    /// `None` on a region (its sides are no edge) or where that leaves no room.
    pub fn sample_at_edge(
        &self,
        shape: &Shape,
        overhang: &Overhang,
        held: Vector2<f64>,
        rng: &mut impl Rng,
    ) -> Option<Isometry3<f64>> {
        let range = overhang.range(shape, held)?;
        if !self.is_table {
            return None;
        }
        let side = rng.random_range(0..4usize);
        // Sides 0 and 1 face +x and -x of the surface's frame, 2 and 3 face +y and -y.
        let outward = [0.0, PI, FRAC_PI_2, -FRAC_PI_2][side];
        let yaw = outward - held.y.atan2(held.x);
        let by = rng.random_range(range[0]..=range[1]);
        let [ex, ey] = footprint_half_extents(shape, yaw);
        // Across the side: the axis normal to it; along: the other one. Held straight out,
        // the footprint's extent across the side is its extent along `held`.
        let (across, along) = if side < 2 { (0, 1) } else { (1, 0) };
        let (e_across, e_along) = if side < 2 { (ex, ey) } else { (ey, ex) };
        let centre_across = self.half_size[across] + by - e_across;
        let room_along = self.half_size[along] - e_along;
        if centre_across < 0.0 || room_along < 0.0 {
            return None;
        }
        let mut xy = [0.0; 2];
        xy[across] = if side % 2 == 0 {
            centre_across
        } else {
            -centre_across
        };
        xy[along] = if room_along > 0.0 {
            rng.random_range(-room_along..=room_along)
        } else {
            0.0
        };
        let centre = self.frame * Point3::new(xy[0], xy[1], shape.half_height());
        let rotation = self.frame.rotation * UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        Some(Isometry3::from_parts(
            Translation3::from(centre.coords),
            rotation,
        ))
    }
}

/// Half the extent of `shape`'s footprint along the horizontal direction `dir` of its frame
/// (how far it reaches from its centre that way); `None` for a zero direction.
fn extent_along(shape: &Shape, dir: Vector2<f64>) -> Option<f64> {
    let d = dir.try_normalize(1e-12)?;
    Some(match *shape {
        Shape::Cuboid { half_extents: e } => d.x.abs() * e.x + d.y.abs() * e.y,
        Shape::Cylinder { radius, .. } => radius,
    })
}

/// Half extents, along the surface's axes, of the footprint of `shape` turned by `yaw`.
pub(crate) fn footprint_half_extents(shape: &Shape, yaw: f64) -> [f64; 2] {
    match *shape {
        Shape::Cuboid { half_extents: e } => {
            let (s, c) = yaw.sin_cos();
            [c.abs() * e.x + s.abs() * e.y, s.abs() * e.x + c.abs() * e.y]
        }
        Shape::Cylinder { radius, .. } => [radius, radius],
    }
}

/// Height within which an object stands on a table's top, m: a scene from perception puts
/// it within millimetres of it.
const ON_TOP_TOLERANCE: f64 = 0.01;

/// How far a rim must reach past a table's side for an edge grasp to take it where it lies:
/// the fingertips' depth over the rim and the hand's clearance, so that the lower finger can
/// pass under it. Whether the arm then reaches it clear of the table is the IK's and the
/// collision check's business (as the skill's own success was judged in training: an edge
/// grasp collision-free with the table, REFERENCE.md); a placement by the rim keeps more
/// room (`streams::rim_overhang_needed`).
pub fn rim_overhang_to_pick(hand: &HandGeometry) -> f64 {
    hand.edge_grasp_depth + hand.clearance
}

/// True when an object of `shape` at `pose` stands on a table with no part of its rim past a
/// side by [`rim_overhang_to_pick`]: no edge grasp can take it there.
pub fn rim_on_a_table(
    surfaces: &[Surface],
    shape: &Shape,
    pose: &Isometry3<f64>,
    hand: &HandGeometry,
) -> bool {
    let needed = rim_overhang_to_pick(hand);
    surfaces
        .iter()
        .filter_map(|s| s.overhang(shape, pose, ON_TOP_TOLERANCE))
        .any(|past| past < needed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The fingers' room under a rim and the centre's margin of the planner's streams.
    const OVERHANG: Overhang = Overhang {
        min: 0.045,
        centre_inside: 0.02,
    };

    fn serving() -> SceneInstance {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/serving.toml");
        orl_scenario::Scenario::load(path).unwrap().nominal()
    }

    #[test]
    fn placements_stand_inside_the_high_table_top() {
        let scene = serving();
        let surfaces = Surface::all(&scene);
        let high = surfaces.iter().find(|s| s.name == "high_table").unwrap();
        let cup = scene.object("cup").unwrap().shape;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (mut min_x, mut max_x) = (f64::MAX, f64::MIN);
        for _ in 0..500 {
            let p = high.sample(&cup, &mut rng).unwrap();
            assert!(high.supports(&cup, &p));
            assert!((p.translation.z - (0.4 + 0.03)).abs() < 1e-12);
            let x = p.translation.x;
            assert!((0.25..=0.75).contains(&x));
            min_x = min_x.min(x);
            max_x = max_x.max(x);
        }
        assert!(min_x < 0.3 && max_x > 0.7, "spread {min_x}..{max_x}");
    }

    #[test]
    fn initial_poses_are_supported_by_their_tables() {
        let scene = serving();
        let surfaces = Surface::all(&scene);
        for o in &scene.objects {
            let s = surfaces.iter().find(|s| s.name == o.support).unwrap();
            assert!(s.supports(&o.shape, &o.pose), "{}", o.name);
        }
    }

    #[test]
    fn an_object_larger_than_the_surface_has_no_placement() {
        // At every yaw.
        let s = Surface {
            name: "tiny".into(),
            frame: Isometry3::identity(),
            half_size: [0.01, 0.01],
            is_table: true,
        };
        let plate = Shape::Cylinder {
            radius: 0.08,
            half_height: 0.015,
        };
        assert!(
            s.sample(&plate, &mut ChaCha8Rng::seed_from_u64(0))
                .is_none()
        );
    }

    #[test]
    fn a_plate_held_by_its_rim_is_placed_with_the_held_rim_over_a_side_of_the_high_table() {
        let scene = serving();
        let surfaces = Surface::all(&scene);
        let high = surfaces.iter().find(|s| s.name == "high_table").unwrap();
        let plate = scene.object("plate").unwrap().shape;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let table = scene.table("high_table").unwrap();
        let (hx, hy) = (table.half_extents.x, table.half_extents.y);
        let mut sides = [0usize; 4];
        for k in 0..200 {
            // Held at a different point of the rim each time.
            let angle = k as f64 * 0.7;
            let held = Vector2::new(angle.cos(), angle.sin());
            let p = high
                .sample_at_edge(&plate, &OVERHANG, held, &mut rng)
                .expect("a plate fits along every side");
            let local = table.pose.inverse() * p;
            let (x, y) = (local.translation.x, local.translation.y);
            // The centre is over the top and the rim reaches 4.5 to 6 cm past one side.
            assert!(x.abs() <= hx && y.abs() <= hy, "{p}");
            let past = (x.abs() + 0.08 - hx).max(y.abs() + 0.08 - hy);
            assert!((0.045 - 1e-9..=0.06 + 1e-9).contains(&past), "{past}");
            assert!((p.translation.z - (table.top_z() + 0.015)).abs() < 1e-9);
            // The held point of the rim faces straight out across that side.
            let out = local.rotation * Vector3::new(held.x, held.y, 0.0);
            let (side, normal) = if x.abs() + 0.08 - hx > y.abs() + 0.08 - hy {
                (usize::from(x < 0.0), Vector3::new(x.signum(), 0.0, 0.0))
            } else {
                (2 + usize::from(y < 0.0), Vector3::new(0.0, y.signum(), 0.0))
            };
            assert!(
                (out - normal).norm() < 1e-9,
                "held rim faces {out}, side {normal}"
            );
            sides[side] += 1;
        }
        assert!(sides.iter().all(|&n| n > 20), "sides drawn {sides:?}");
        // A region's sides are no edge.
        let region = Surface {
            is_table: false,
            ..high.clone()
        };
        assert!(
            region
                .sample_at_edge(&plate, &OVERHANG, Vector2::x(), &mut rng)
                .is_none()
        );
    }

    #[test]
    fn a_plate_too_small_to_overhang_that_far_with_its_centre_on_the_table_has_no_edge_placement() {
        let small = Shape::Cylinder {
            radius: 0.06,
            half_height: 0.015,
        };
        // 4.5 cm past the side leaves the centre 1.5 cm inside it: less than the 2 cm asked.
        assert_eq!(OVERHANG.range(&small, Vector2::x()), None);
        let plate = Shape::Cylinder {
            radius: 0.08,
            half_height: 0.015,
        };
        let [lo, hi] = OVERHANG.range(&plate, Vector2::y()).unwrap();
        assert!((lo - 0.045).abs() < 1e-12 && (hi - 0.06).abs() < 1e-12);
        // A box held at a face reaches its half extent that way, at a corner its half diagonal
        // projected on the direction held.
        let tray = Shape::Cuboid {
            half_extents: Vector3::new(0.1, 0.06, 0.015),
        };
        assert!((OVERHANG.range(&tray, Vector2::x()).unwrap()[1] - 0.08).abs() < 1e-12);
        assert_eq!(OVERHANG.range(&tray, Vector2::y()), None);
        assert_eq!(OVERHANG.range(&tray, Vector2::zeros()), None);
        let surfaces = Surface::all(&serving());
        let high = surfaces.iter().find(|s| s.name == "high_table").unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        assert!(
            high.sample_at_edge(&small, &OVERHANG, Vector2::x(), &mut rng)
                .is_none()
        );
    }
}
