//! Milliseconds per 848 x 480 D435 frame of a serving-table scene seen from the hand camera,
//! with noise on and off, on the global rayon pool and on a one-thread pool.
//!
//! `cargo bench -p orl-depth-camera --bench depth_render -- --warm-up-time 1 --measurement-time 3`

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use orl_depth_camera::{DepthCamera, DepthImage, Primitive, RenderShape};

fn cuboid(x: f64, y: f64, z: f64, half: [f64; 3], label: u16) -> RenderShape {
    RenderShape {
        pose: Isometry3::translation(x, y, z),
        primitive: Primitive::Cuboid {
            half_extents: Vector3::from(half),
        },
        label,
    }
}

/// The serving scene: floor, two tables, plate, cup, bar and two more objects, 60 arm spheres and
/// hand/finger boxes (world z up, robot base at the origin).
fn serving_scene() -> Vec<RenderShape> {
    let mut shapes = vec![
        // Floor slab, top at z = 0.
        cuboid(0.5, 0.0, -0.005, [3.0, 3.0, 0.005], 0),
        cuboid(0.75, 0.0, 0.075, [0.5, 0.25, 0.075], 1),
        cuboid(0.5, -0.5, 0.2, [0.25, 0.25, 0.2], 2),
        RenderShape {
            pose: Isometry3::translation(0.7, 0.1, 0.165),
            primitive: Primitive::Cylinder {
                radius: 0.08,
                half_height: 0.015,
            },
            label: 3,
        },
        cuboid(0.85, -0.1, 0.18, [0.02, 0.02, 0.03], 4),
        cuboid(0.6, -0.05, 0.17, [0.15, 0.02, 0.02], 5),
        RenderShape {
            pose: Isometry3::translation(0.95, 0.15, 0.18),
            primitive: Primitive::Sphere { radius: 0.03 },
            label: 6,
        },
        RenderShape {
            pose: Isometry3::from_parts(
                Translation3::new(0.5, 0.12, 0.17),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
            ),
            primitive: Primitive::Capsule {
                radius: 0.02,
                half_height: 0.06,
            },
            label: 7,
        },
    ];
    // Arm: 60 spheres along base -> shoulder -> elbow -> wrist, ending behind the hand.
    let chain = [
        Point3::new(0.0, 0.0, 0.05),
        Point3::new(0.0, 0.0, 0.6),
        Point3::new(0.35, 0.0, 0.95),
        Point3::new(0.7, 0.0, 0.85),
    ];
    for i in 0..60 {
        let s = i as f64 / 59.0 * 3.0;
        let seg = (s.floor() as usize).min(2);
        let f = s - seg as f64;
        let p = chain[seg] + (chain[seg + 1] - chain[seg]) * f;
        shapes.push(RenderShape {
            pose: Isometry3::translation(p.x, p.y, p.z),
            primitive: Primitive::Sphere {
                radius: 0.08 - 0.04 * i as f64 / 59.0,
            },
            label: 10 + (i / 10) as u16,
        });
    }
    // Hand and fingers just below and beside the lens, mostly out of view.
    shapes.push(cuboid(0.7, 0.0, 0.7, [0.03, 0.1, 0.03], 20));
    shapes.push(cuboid(0.7, 0.04, 0.63, [0.01, 0.01, 0.03], 21));
    shapes.push(cuboid(0.7, -0.04, 0.63, [0.01, 0.01, 0.03], 22));
    shapes
}

/// Hand camera 0.5 m above the low table top, looking straight down (optical z = -world z).
fn camera_pose() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.78, 0.0, 0.65),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

fn bench(c: &mut Criterion) {
    let shapes = serving_scene();
    let pose = camera_pose();
    let noisy = DepthCamera::d435_848x480();
    let mut clean = noisy;
    clean.noise.enabled = false;
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("one-thread pool");
    let mut image = DepthImage::default();
    let mut seed = 0u64;

    let mut group = c.benchmark_group("depth_render_848x480_table");
    group.bench_function("noise_on", |b| {
        b.iter(|| {
            seed += 1;
            noisy.render_into(&shapes, &pose, seed, &mut image);
        })
    });
    group.bench_function("noise_off", |b| {
        b.iter(|| clean.render_into(&shapes, &pose, 0, &mut image))
    });
    group.bench_function("noise_on_1_thread", |b| {
        b.iter(|| {
            seed += 1;
            single.install(|| noisy.render_into(&shapes, &pose, seed, &mut image));
        })
    });
    group.bench_function("noise_off_1_thread", |b| {
        b.iter(|| single.install(|| clean.render_into(&shapes, &pose, 0, &mut image)))
    });
    group.finish();
    println!(
        "scene: {} shapes, {} of {} pixels with a return, rayon threads {}",
        shapes.len(),
        image.valid_pixel_count(),
        image.data.len(),
        rayon::current_num_threads()
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
