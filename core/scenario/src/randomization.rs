//! Drawing a concrete scene from a scenario's ranges, deterministically per seed.
//!
//! Draws happen in file order from one ChaCha8 stream, so a seed names a scene for good.
//! Placements that leave the support's top or overlap an earlier object are redrawn:
//! ranges such as multi-retrieve's polar ring reach past the table, and the table wins.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::error::ScenarioError;
use crate::file::{RandomizeSpec, ShapeKind, ShapeSpec, TargetShapeSpec};
use crate::instance::{
    Object, Region, RobotInstance, SceneInstance, Shape, Table, Target, TargetShape,
};
use crate::validate::Scenario;

/// How often one object's placement is redrawn before the seed is declared unusable.
const MAX_PLACEMENT_DRAWS: usize = 1000;

fn uniform(rng: &mut ChaCha8Rng, [lo, hi]: [f64; 2]) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

fn shape_of(spec: &ShapeSpec) -> Shape {
    match *spec {
        ShapeSpec::Box { half_extents } => Shape::Cuboid {
            half_extents: Vector3::from(half_extents),
        },
        ShapeSpec::Cylinder { radius, height } => Shape::Cylinder {
            radius,
            half_height: 0.5 * height,
        },
    }
}

fn pose_on(table: &Table, shape: &Shape, x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, table.top_z() + shape.half_height()),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    )
}

pub(crate) fn build(s: &Scenario, seed: Option<u64>) -> Result<SceneInstance, ScenarioError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.unwrap_or(0));
    let spec_for = |name: &str, table: bool| -> Option<&RandomizeSpec> {
        seed?;
        s.randomize.iter().find(|r| {
            if table {
                r.table.as_deref() == Some(name)
            } else {
                r.object.as_deref() == Some(name)
            }
        })
    };

    let mut tables = Vec::with_capacity(s.tables.len());
    for t in &s.tables {
        let mut yaw = t.yaw;
        if let Some(r) = spec_for(&t.name, true) {
            if let Some(range) = r.yaw {
                yaw += uniform(&mut rng, range);
            }
            if let Some(sigma) = r.yaw_sigma.filter(|s| *s > 0.0) {
                yaw += Normal::new(0.0, sigma)
                    .expect("sigma validated")
                    .sample(&mut rng);
            }
        }
        tables.push(Table {
            name: t.name.clone(),
            pose: Isometry3::from_parts(
                Translation3::from(Vector3::from(t.center)),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            ),
            half_extents: 0.5 * Vector3::from(t.size),
            friction: t.friction,
        });
    }
    let table = |name: &str| {
        tables
            .iter()
            .find(|t| t.name == name)
            .expect("validated support")
    };

    let regions = s
        .regions
        .iter()
        .map(|r| Region {
            name: r.name.clone(),
            table: r.on.clone(),
            center: Point3::new(r.center[0], r.center[1], table(&r.on).top_z()),
            half_size: 0.5 * Vector2::from(r.size),
        })
        .collect();

    let mut objects: Vec<Object> = Vec::with_capacity(s.objects.len());
    for o in &s.objects {
        let support = table(&o.on);
        let mut shape = shape_of(&o.shape);
        let mut friction = o.friction;
        let mut object = Object {
            name: o.name.clone(),
            role: o.role,
            shape,
            mass: o.mass,
            friction,
            support: o.on.clone(),
            pose: pose_on(support, &shape, o.xy[0], o.xy[1], o.yaw),
        };
        let Some(r) = spec_for(&o.name, false) else {
            objects.push(object);
            continue;
        };
        if let Some(kinds) = &r.shape {
            let kind = kinds[rng.random_range(0..kinds.len())];
            let h = shape.half_height();
            let planar = shape.footprint_radius();
            shape = match kind {
                ShapeKind::Box => Shape::Cuboid {
                    half_extents: Vector3::new(planar / 2f64.sqrt(), planar / 2f64.sqrt(), h),
                },
                ShapeKind::Cylinder => Shape::Cylinder {
                    radius: planar,
                    half_height: h,
                },
            };
        }
        if let Some(range) = r.half_extent_xy {
            shape = match shape {
                Shape::Cuboid { half_extents } => Shape::Cuboid {
                    half_extents: Vector3::new(
                        uniform(&mut rng, range),
                        uniform(&mut rng, range),
                        half_extents.z,
                    ),
                },
                Shape::Cylinder { half_height, .. } => Shape::Cylinder {
                    radius: uniform(&mut rng, range),
                    half_height,
                },
            };
        }
        if let Some(range) = r.friction {
            friction = uniform(&mut rng, range);
        }
        object.shape = shape;
        object.friction = friction;
        let moves = r.x.is_some() || r.y.is_some() || r.radius.is_some() || r.yaw.is_some();
        let mut placed = false;
        for _ in 0..MAX_PLACEMENT_DRAWS {
            let (x, y) = match (r.radius, r.angle) {
                (Some(rr), Some(aa)) => {
                    let (rad, ang) = (uniform(&mut rng, rr), uniform(&mut rng, aa));
                    (rad * ang.cos(), rad * ang.sin())
                }
                _ => (
                    r.x.map_or(o.xy[0], |range| uniform(&mut rng, range)),
                    r.y.map_or(o.xy[1], |range| uniform(&mut rng, range)),
                ),
            };
            let yaw = r.yaw.map_or(o.yaw, |range| uniform(&mut rng, range));
            object.pose = pose_on(support, &shape, x, y, yaw);
            if support.covers_xy(x, y, 0.0)
                && !objects.iter().any(|other| object.footprint_overlaps(other))
            {
                placed = true;
                break;
            }
            if !moves {
                break;
            }
        }
        if !placed {
            return Err(ScenarioError::Sampling {
                path: s.path.clone(),
                seed: seed.unwrap_or(0),
                message: format!(
                    "no placement of `{}` on `{}` free of other objects after {MAX_PLACEMENT_DRAWS} draws",
                    o.name, o.on
                ),
            });
        }
        objects.push(object);
    }

    let targets = s
        .targets
        .iter()
        .map(|t| {
            let TargetShapeSpec::Sphere { radius } = t.shape;
            Target {
                name: t.name.clone(),
                shape: TargetShape::Sphere { radius },
                support: t.on.clone(),
                centre: Point3::new(t.xy[0], t.xy[1], table(&t.on).top_z() + radius),
            }
        })
        .collect();

    let robot = RobotInstance {
        base: s.robot.base.isometry(),
        home: s.robot.home,
        finger: s.robot.finger,
        urdf: s.robot.urdf.as_ref().map(|u| s.dir().join(u)),
    };
    Ok(SceneInstance {
        scenario: s.name.clone(),
        seed,
        robot,
        camera: s.camera.clone(),
        tables,
        regions,
        objects,
        targets,
        goal: s.goal.clone(),
    })
}
