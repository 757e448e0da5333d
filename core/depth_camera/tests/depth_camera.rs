//! Behaviour of the simulated D435: geometry against closed-form answers and against parry's
//! ray casts, noise statistics against REFERENCE.md's model, determinism, files.

use std::f64::consts::FRAC_PI_2;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use orl_depth_camera::{
    D435NoiseModel, DepthCamera, DepthCameraError, DepthImage, Intrinsics, Primitive, RenderShape,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn noiseless() -> DepthCamera {
    let mut camera = DepthCamera::d435_848x480();
    camera.noise.enabled = false;
    camera
}

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::translation(x, y, z)
}

/// A 20 m x 20 m, 1 cm thick slab whose camera-facing side is at optical depth `z`.
fn wall(z: f64, label: u16) -> RenderShape {
    RenderShape {
        pose: at(0.0, 0.0, z + 0.005),
        primitive: Primitive::Cuboid {
            half_extents: Vector3::new(10.0, 10.0, 0.005),
        },
        label,
    }
}

/// Normalised ray direction slope of pixel `(u, v)`.
fn slope(intr: &Intrinsics, u: u32, v: u32) -> (f64, f64) {
    (
        (f64::from(u) - intr.cx) / intr.fx,
        (f64::from(v) - intr.cy) / intr.fy,
    )
}

fn centre_pixel(intr: &Intrinsics) -> (u32, u32) {
    (intr.cx.round() as u32, intr.cy.round() as u32)
}

/// Raw counts of a pixel with a return (1 count = 1 mm for the D435 default unit).
fn depth_mm(image: &DepthImage, u: u32, v: u32) -> Option<u16> {
    let c = image.data[(v * image.width + u) as usize];
    (c != 0).then_some(c)
}

fn valid_depths(image: &DepthImage) -> Vec<f64> {
    image
        .data
        .iter()
        .filter(|&&c| c != 0)
        .map(|&c| f64::from(c) * image.depth_unit)
        .collect()
}

fn mean_and_sample_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// Every pixel of the image agrees with `expected(slope_x, slope_y)` (true optical depth, or
/// `None` for a miss) to within the 1 mm quantisation; `None` from `expected` skips a pixel
/// that grazes a silhouette.
fn assert_matches(
    image: &DepthImage,
    intr: &Intrinsics,
    expected: impl Fn(f64, f64) -> Option<Option<f64>>,
    what: &str,
) {
    let mut hits = 0;
    for v in 0..image.height {
        for u in 0..image.width {
            let (sx, sy) = slope(intr, u, v);
            let got = image.depth_m(u, v);
            let Some(expected) = expected(sx, sy) else {
                continue;
            };
            match (expected, got) {
                (Some(z), Some(g)) => {
                    assert!(
                        (g - z).abs() <= 0.0005 + 1e-9,
                        "{what}: pixel ({u},{v}) depth {g} m, expected {z} m"
                    );
                    hits += 1;
                }
                (None, None) => {}
                (e, g) => panic!("{what}: pixel ({u},{v}) expected {e:?}, got {g:?}"),
            }
        }
    }
    assert!(hits > 100, "{what}: only {hits} pixels hit");
}

/// Keeps only pixels clearly inside (> `eps`) or outside (< -`eps`) a silhouette.
fn unless_near(margin: f64, eps: f64, z: Option<f64>) -> Option<Option<f64>> {
    (margin.abs() > eps).then_some(z)
}

#[test]
fn d435_intrinsics_scale_from_the_reference_1280x720_example() {
    let intr = Intrinsics::d435_848x480();
    assert_eq!((intr.width, intr.height), (848, 480));
    assert!((intr.fx - 639.0 * 848.0 / 1280.0).abs() < 1e-12);
    assert!((intr.fy - 639.0 * 480.0 / 720.0).abs() < 1e-12);
    assert!((intr.cx - (636.0 * 0.6625 - 0.5)).abs() < 1e-12);
    assert!((intr.cy - (359.7 * 480.0 / 720.0 - 0.5)).abs() < 1e-12);
    // REFERENCE.md: FOV about 87 x 58 degrees. The example fx = 639 at 1280 px gives 90 deg
    // across, so the horizontal figure only holds to a few degrees.
    let (h, v) = intr.field_of_view();
    assert!(
        (86.0..=91.0).contains(&h.to_degrees()),
        "hfov {}",
        h.to_degrees()
    );
    assert!(
        (v.to_degrees() - 58.0).abs() < 1.5,
        "vfov {}",
        v.to_degrees()
    );
    let back = intr.scaled_to(1280, 720);
    let reference = Intrinsics::d435_1280x720();
    assert!((back.cx - reference.cx).abs() < 1e-9 && (back.fy - reference.fy).abs() < 1e-9);
}

#[test]
fn rms_model_matches_reference_numbers_at_848x480() {
    let noise = D435NoiseModel::default();
    let fx = Intrinsics::d435_848x480().fx;
    // REFERENCE.md: about 1 mm at 0.5 m, 4 mm at 1 m, 15 mm at 2 m.
    for (z, mm) in [(0.5, 1.0), (1.0, 4.0), (2.0, 15.0)] {
        let rms = noise.rms_at(z, fx) * 1000.0;
        assert!((rms - mm).abs() / mm < 0.1, "rms at {z} m = {rms} mm");
    }
}

#[test]
fn wall_depth_mean_and_noise_follow_the_d435_model() {
    let camera = DepthCamera::d435_848x480();
    for z in [0.5, 1.0, 2.0] {
        let image = camera.render(&[wall(z, 1)], &Isometry3::identity(), 42);
        let depths = valid_depths(&image);
        assert_eq!(depths.len(), image.data.len(), "every pixel sees the wall");
        let (mean, std) = mean_and_sample_std(&depths);
        let rms = camera.noise.rms_at(z, camera.intrinsics.fx);
        // The mean of 400k draws sits within a few rms/sqrt(n) of the truth; 1 mm counts
        // are unbiased because z is a whole number of counts.
        assert!((mean - z).abs() < 2e-4, "mean {mean} m at {z} m");
        assert!(
            (std - rms).abs() / rms < 0.2,
            "std {std} m vs rms {rms} m at {z} m"
        );
    }
}

#[test]
fn noise_free_wall_is_exact() {
    let image = noiseless().render(&[wall(1.234, 1)], &Isometry3::identity(), 0);
    assert!(image.data.iter().all(|&c| c == 1234));
    assert!(image.labels.iter().all(|&l| l == 1));
}

#[test]
fn no_return_outside_the_working_range() {
    let camera = DepthCamera::d435_848x480();
    let too_near = camera.render(&[wall(0.08, 3)], &Isometry3::identity(), 1);
    assert_eq!(too_near.valid_pixel_count(), 0);
    // The wall is still there: ground truth labels it, and it hides what is behind it.
    assert!(too_near.labels.iter().all(|&l| l == 3));
    let hidden = camera.render(&[wall(0.08, 3), wall(1.0, 4)], &Isometry3::identity(), 1);
    assert_eq!(hidden.valid_pixel_count(), 0);

    let just_in = camera.render(&[wall(0.12, 3)], &Isometry3::identity(), 1);
    assert_eq!(just_in.valid_pixel_count(), just_in.data.len());

    let too_far = camera.render(&[wall(3.5, 5)], &Isometry3::identity(), 1);
    assert_eq!(too_far.valid_pixel_count(), 0);
    let inside = camera.render(&[wall(2.8, 5)], &Isometry3::identity(), 1);
    assert_eq!(inside.valid_pixel_count(), inside.data.len());

    let nothing = camera.render(&[], &Isometry3::identity(), 1);
    assert_eq!(nothing.valid_pixel_count(), 0);
    assert!(nothing.labels.iter().all(|&l| l == 0));
}

#[test]
fn cuboid_face_and_silhouette() {
    let camera = noiseless();
    let intr = camera.intrinsics;
    let shape = RenderShape {
        pose: at(0.0, 0.0, 1.0),
        primitive: Primitive::Cuboid {
            half_extents: Vector3::new(0.1, 0.05, 0.1),
        },
        label: 2,
    };
    let image = camera.render(&[shape], &Isometry3::identity(), 0);
    let (cu, cv) = centre_pixel(&intr);
    assert_eq!(depth_mm(&image, cu, cv), Some(900));
    assert_eq!(image.label(cu, cv), Some(2));
    // Seen head-on, the silhouette is the front face: |x| <= 0.1, |y| <= 0.05 at z = 0.9.
    assert_matches(
        &image,
        &intr,
        |sx, sy| {
            let margin = (0.1 - (sx * 0.9).abs()).min(0.05 - (sy * 0.9).abs());
            unless_near(margin, 1e-9, (margin >= 0.0).then_some(0.9))
        },
        "cuboid",
    );
    let edge_u = intr.cx + intr.fx * 0.1 / 0.9;
    assert!(image.depth_m(edge_u.floor() as u32, cv).is_some());
    assert!(image.depth_m(edge_u.ceil() as u32, cv).is_none());
}

#[test]
fn sphere_depth_and_silhouette() {
    let camera = noiseless();
    let intr = camera.intrinsics;
    let (c, r) = (Vector3::new(0.05, -0.03, 0.8), 0.12);
    let shape = RenderShape {
        pose: at(c.x, c.y, c.z),
        primitive: Primitive::Sphere { radius: r },
        label: 4,
    };
    let image = camera.render(&[shape], &Isometry3::identity(), 0);
    for v in 0..image.height {
        for u in 0..image.width {
            let (sx, sy) = slope(&intr, u, v);
            let dir = Vector3::new(sx, sy, 1.0).normalize();
            // Distance along the unit ray to the chord's midpoint, and chord half length.
            let along = dir.dot(&c);
            let miss2 = c.norm_squared() - along * along;
            let expected = unless_near(r * r - miss2, 1e-6, {
                (miss2 <= r * r).then(|| (along - (r * r - miss2).sqrt()) * dir.z)
            });
            if let Some(expected) = expected {
                match (expected, image.depth_m(u, v)) {
                    (Some(z), Some(g)) => assert!((g - z).abs() <= 0.0005 + 1e-9),
                    (None, None) => {}
                    (e, g) => panic!("sphere pixel ({u},{v}): expected {e:?}, got {g:?}"),
                }
            }
        }
    }
    let (cu, cv) = (
        (intr.cx + intr.fx * c.x / c.z).round() as u32,
        (intr.cy + intr.fy * c.y / c.z).round() as u32,
    );
    let z = image.depth_m(cu, cv).unwrap();
    assert!((z - (c.z - r)).abs() < 0.002, "front of the ball at {z}");
}

#[test]
fn cylinder_cap_and_side() {
    let camera = noiseless();
    let intr = camera.intrinsics;
    let (r, hh, cz) = (0.08, 0.015, 0.6);
    // Axis along the optical axis: the camera sees the flat cap as a disc.
    let cap_on = RenderShape {
        pose: at(0.0, 0.0, cz),
        primitive: Primitive::Cylinder {
            radius: r,
            half_height: hh,
        },
        label: 5,
    };
    let image = camera.render(&[cap_on], &Isometry3::identity(), 0);
    let (cu, cv) = centre_pixel(&intr);
    assert_eq!(depth_mm(&image, cu, cv), Some(585));
    let zc = cz - hh;
    assert_matches(
        &image,
        &intr,
        |sx, sy| {
            // Rays spread away from the axis, so a ray outside the rim misses the side too.
            let margin = r - (sx * sx + sy * sy).sqrt() * zc;
            unless_near(margin, 1e-9, (margin >= 0.0).then_some(zc))
        },
        "cylinder cap",
    );

    // Axis along image y: the curved side faces the camera.
    let (r, hh, cz) = (0.04, 0.1, 0.7);
    let side_on = RenderShape {
        pose: Isometry3::from_parts(
            Translation3::new(0.0, 0.0, cz),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2),
        ),
        primitive: Primitive::Cylinder {
            radius: r,
            half_height: hh,
        },
        label: 6,
    };
    let image = camera.render(&[side_on], &Isometry3::identity(), 0);
    assert_eq!(depth_mm(&image, cu, cv), Some(660));
    // Across the centre row: the side's tangent rays bound the silhouette.
    let tangent = (r / (cz * cz - r * r).sqrt()).abs();
    for u in 0..intr.width {
        let (sx, _) = slope(&intr, u, cv);
        let hit = image.depth_m(u, cv);
        if sx.abs() < tangent - 1e-6 {
            // Ray (sx, 0, 1) meets the circle x^2 + (z - cz)^2 = r^2.
            let a = sx * sx + 1.0;
            let b = cz;
            let z = (b - (b * b - a * (cz * cz - r * r)).sqrt()) / a;
            assert!((hit.unwrap() - z).abs() <= 0.0005 + 1e-9, "side pixel {u}");
        } else if sx.abs() > tangent + 1e-6 {
            assert!(hit.is_none(), "beyond the side tangent at pixel {u}");
        }
    }
    // Down the centre column the top rim is at y = -hh, nearest point z = cz - r.
    let rim = hh / (cz - r);
    for v in 0..intr.height {
        let (_, sy) = slope(&intr, cu, v);
        let hit = image.depth_m(cu, v);
        if sy.abs() < rim - 1e-6 {
            assert!(
                (hit.unwrap() - (cz - r)).abs() < 1e-9,
                "front line pixel {v}"
            );
        } else if sy.abs() * (cz - r) > hh + 1e-6 && sy.abs() * cz > hh {
            assert!(hit.is_none(), "above the rim at pixel {v}");
        }
    }
}

#[test]
fn capsule_side_and_end_balls() {
    let camera = noiseless();
    let intr = camera.intrinsics;
    let (r, hh, cz) = (0.05, 0.1, 1.0);
    let shape = RenderShape {
        pose: Isometry3::from_parts(
            Translation3::new(0.0, 0.0, cz),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2),
        ),
        primitive: Primitive::Capsule {
            radius: r,
            half_height: hh,
        },
        label: 8,
    };
    let image = camera.render(&[shape], &Isometry3::identity(), 0);
    let (cu, cv) = centre_pixel(&intr);
    assert_eq!(depth_mm(&image, cu, cv), Some(950));
    // Down the centre column the silhouette ends at the tangents of the end balls,
    // centred at y = +-hh.
    let tan_centre = hh / cz;
    let tan_half = r / (hh * hh + cz * cz - r * r).sqrt();
    let end = (tan_centre + tan_half) / (1.0 - tan_centre * tan_half);
    for v in 0..intr.height {
        let (_, sy) = slope(&intr, cu, v);
        let hit = image.depth_m(cu, v);
        if sy.abs() < end - 1e-6 {
            let dir = Vector3::new(0.0, sy, 1.0);
            // Nearest surface: the side line z = cz - r, or an end ball.
            let side = (sy.abs() * (cz - r) <= hh).then_some(cz - r);
            let ball = |cy: f64| {
                let c = Vector3::new(0.0, cy, cz);
                let d = dir.normalize();
                let along = d.dot(&c);
                let miss2 = c.norm_squared() - along * along;
                (miss2 <= r * r).then(|| (along - (r * r - miss2).sqrt()) * d.z)
            };
            let z = [side, ball(hh), ball(-hh)]
                .into_iter()
                .flatten()
                .fold(f64::INFINITY, f64::min);
            assert!(
                (hit.unwrap() - z).abs() <= 0.0005 + 1e-9,
                "capsule pixel {v}: {hit:?} vs {z}"
            );
        } else if sy.abs() > end + 1e-6 {
            assert!(hit.is_none(), "beyond the end ball at pixel {v}");
        }
    }
    // Across the centre row the silhouette is the side's tangent.
    let tangent = r / (cz * cz - r * r).sqrt();
    let edge_u = intr.cx + intr.fx * tangent;
    assert!(image.depth_m(edge_u.floor() as u32, cv).is_some());
    assert!(image.depth_m(edge_u.ceil() as u32, cv).is_none());
}

#[test]
fn tilted_wall_and_floor_reaching_behind_the_camera() {
    let camera = noiseless();
    let intr = camera.intrinsics;
    // Wall through (0, 0, 1) turned 35 degrees about the image y axis.
    let angle = 35f64.to_radians();
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle);
    let normal = rotation * Vector3::z();
    let centre = Vector3::new(0.0, 0.0, 1.0) + normal * 0.005;
    let tilted = RenderShape {
        pose: Isometry3::from_parts(Translation3::from(centre), rotation),
        primitive: Primitive::Cuboid {
            half_extents: Vector3::new(10.0, 10.0, 0.005),
        },
        label: 1,
    };
    let image = camera.render(&[tilted], &Isometry3::identity(), 0);
    // Plane n . p = n . p0 with p = z * (sx, sy, 1): z = n . p0 / (n . (sx, sy, 1)).
    let n_p0 = normal.dot(&Vector3::new(0.0, 0.0, 1.0));
    assert_matches(
        &image,
        &intr,
        |sx, sy| {
            let z = n_p0 / normal.dot(&Vector3::new(sx, sy, 1.0));
            Some((0.11..=3.0).contains(&z).then_some(z))
        },
        "tilted wall",
    );

    // A floor 0.3 m below the lens (y down) running from 5 m behind to 5 m ahead: its
    // bounding volume crosses the camera plane.
    let floor = RenderShape {
        pose: at(0.0, 0.3 + 0.005, 0.0),
        primitive: Primitive::Cuboid {
            half_extents: Vector3::new(5.0, 0.005, 5.0),
        },
        label: 9,
    };
    let image = camera.render(&[floor], &Isometry3::identity(), 0);
    assert_matches(
        &image,
        &intr,
        |sx, sy| {
            let z = if sy > 0.0 { 0.3 / sy } else { f64::INFINITY };
            Some((z <= 3.0 && (sx * z).abs() <= 5.0).then_some(z))
        },
        "floor",
    );
    // Nothing behind the camera shows up.
    let behind = RenderShape {
        pose: at(0.0, 0.0, -1.0),
        primitive: Primitive::Sphere { radius: 0.5 },
        label: 3,
    };
    let image = camera.render(&[behind], &Isometry3::identity(), 0);
    assert!(image.labels.iter().all(|&l| l == 0));
}

#[test]
fn moving_the_camera_moves_the_image() {
    // Camera 0.5 m above a table top at z = 0 (world z up), looking straight down.
    let camera = noiseless();
    let look_down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let camera_pose = Isometry3::from_parts(Translation3::new(0.3, -0.2, 0.5), look_down);
    let table = RenderShape {
        pose: at(0.3, -0.2, -0.05),
        primitive: Primitive::Cuboid {
            half_extents: Vector3::new(1.0, 1.0, 0.05),
        },
        label: 1,
    };
    let cup = RenderShape {
        pose: at(0.3, -0.2, 0.03),
        primitive: Primitive::Cuboid {
            half_extents: Vector3::new(0.02, 0.02, 0.03),
        },
        label: 2,
    };
    let image = camera.render(&[table, cup], &camera_pose, 0);
    let (cu, cv) = centre_pixel(&camera.intrinsics);
    assert_eq!(depth_mm(&image, cu, cv), Some(440));
    assert_eq!(image.label(cu, cv), Some(2));
    assert_eq!(depth_mm(&image, cu + 60, cv), Some(500));
    assert_eq!(image.label(cu + 60, cv), Some(1));
    // The point cloud lands back on the table top and the cup top.
    let cloud = image.point_cloud(&camera.intrinsics, &camera_pose).unwrap();
    assert_eq!(cloud.len(), image.valid_pixel_count());
    assert!(
        cloud
            .iter()
            .all(|p| p.z.abs() < 6e-4 || (p.z - 0.06).abs() < 6e-4)
    );
    let mut on_cup = cloud.iter().filter(|p| (p.z - 0.06).abs() < 6e-4);
    assert!(on_cup.clone().count() > 100);
    assert!(on_cup.all(|p| (p.x - 0.3).abs() <= 0.021 && (p.y + 0.2).abs() <= 0.021));
}

#[test]
fn dropouts_at_the_requested_rate() {
    let mut camera = DepthCamera::d435_848x480();
    camera.noise.dropout_probability = 0.1;
    let image = camera.render(&[wall(1.0, 1)], &Isometry3::identity(), 9);
    let n = image.data.len() as f64;
    let dropped = (n - image.valid_pixel_count() as f64) / n;
    // Binomial std at n = 407k is 0.0005.
    assert!((dropped - 0.1).abs() < 0.003, "dropped fraction {dropped}");
    camera.noise.enabled = false;
    let image = camera.render(&[wall(1.0, 1)], &Isometry3::identity(), 9);
    assert_eq!(image.valid_pixel_count(), image.data.len());
}

fn cluttered_scene() -> Vec<RenderShape> {
    vec![
        wall(1.5, 1),
        RenderShape {
            pose: at(-0.1, 0.05, 0.7),
            primitive: Primitive::Sphere { radius: 0.1 },
            label: 2,
        },
        RenderShape {
            pose: at(0.15, 0.0, 0.9),
            primitive: Primitive::Cylinder {
                radius: 0.05,
                half_height: 0.2,
            },
            label: 3,
        },
        RenderShape {
            pose: Isometry3::from_parts(
                Translation3::new(0.0, -0.2, 1.0),
                UnitQuaternion::from_euler_angles(0.3, 0.2, 0.1),
            ),
            primitive: Primitive::Capsule {
                radius: 0.04,
                half_height: 0.15,
            },
            label: 4,
        },
    ]
}

#[test]
fn same_seed_same_image_whatever_the_thread_count() {
    let mut camera = DepthCamera::d435_848x480();
    camera.noise.dropout_probability = 0.02;
    let scene = cluttered_scene();
    let pose = Isometry3::identity();
    let reference = camera.render(&scene, &pose, 1234);
    assert_eq!(reference, camera.render(&scene, &pose, 1234));
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let image = pool.install(|| camera.render(&scene, &pose, 1234));
        assert_eq!(image, reference, "{threads} threads");
    }
    let other = camera.render(&scene, &pose, 1235);
    assert_eq!(other.labels, reference.labels, "labels are noise free");
    let differing = other
        .data
        .iter()
        .zip(&reference.data)
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        differing > reference.data.len() / 2,
        "only {differing} pixels changed with the seed"
    );
}

#[test]
fn labels_mark_the_nearest_body() {
    let camera = noiseless();
    let intr = camera.intrinsics;
    let image = camera.render(&cluttered_scene(), &Isometry3::identity(), 0);
    let pixel = |x: f64, y: f64, z: f64| {
        (
            (intr.cx + intr.fx * x / z).round() as u32,
            (intr.cy + intr.fy * y / z).round() as u32,
        )
    };
    let (u, v) = pixel(-0.1, 0.05, 0.7);
    assert_eq!(image.label(u, v), Some(2));
    assert!((image.depth_m(u, v).unwrap() - 0.6).abs() < 0.002);
    // The cylinder's axis is the optical axis: its near cap is a disc at 0.7 m.
    let (u, v) = pixel(0.15, 0.0, 0.7);
    assert_eq!(image.label(u, v), Some(3));
    assert_eq!(depth_mm(&image, u, v), Some(700));
    let (u, v) = pixel(0.4, 0.3, 1.5);
    assert_eq!(image.label(u, v), Some(1));
    assert_eq!(depth_mm(&image, u, v), Some(1500));
    // Every labelled pixel of the sphere is nearer than the wall.
    for (i, &label) in image.labels.iter().enumerate() {
        if label == 2 {
            assert!(f64::from(image.data[i]) * image.depth_unit < 0.71);
        }
    }
    for label in 1..=4 {
        assert!(image.labels.contains(&label), "label {label} visible");
    }
}

#[test]
fn camera_inside_a_solid_sees_nothing() {
    let camera = DepthCamera::d435_848x480();
    let around = RenderShape {
        pose: at(0.0, 0.0, 0.01),
        primitive: Primitive::Sphere { radius: 0.05 },
        label: 7,
    };
    let image = camera.render(&[wall(1.0, 1), around], &Isometry3::identity(), 0);
    assert_eq!(image.valid_pixel_count(), 0);
    assert!(image.labels.iter().all(|&l| l == 7));
}

#[test]
fn render_into_equals_render_and_reuses_the_image() {
    let camera = DepthCamera::d435_848x480();
    let scene = cluttered_scene();
    let pose = Isometry3::identity();
    let mut out = DepthImage::new(10, 10, 0.01);
    camera.render_into(&scene, &pose, 5, &mut out);
    assert_eq!(out, camera.render(&scene, &pose, 5));
    let capacity = out.data.capacity();
    let ptr = out.data.as_ptr();
    camera.render_into(&scene[..2], &pose, 6, &mut out);
    assert_eq!(out, camera.render(&scene[..2], &pose, 6));
    assert_eq!((out.data.capacity(), out.data.as_ptr()), (capacity, ptr));
    // A smaller camera into the same image.
    let mut small = camera;
    small.intrinsics = camera.intrinsics.scaled_to(424, 240);
    small.render_into(&scene, &pose, 5, &mut out);
    assert_eq!(out, small.render(&scene, &pose, 5));
    assert_eq!(out.data.len(), 424 * 240);
}

#[test]
fn png_round_trip_preserves_counts() {
    let camera = DepthCamera::d435_848x480();
    let image = camera.render(&cluttered_scene(), &Isometry3::identity(), 77);
    let dir = std::env::temp_dir().join(format!("orl_depth_png_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("depth.png");
    image.write_png(&path).unwrap();

    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut bytes = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut bytes).unwrap();
    assert_eq!((info.width, info.height), (848, 480));
    assert_eq!(info.bit_depth, png::BitDepth::Sixteen);
    assert_eq!(info.color_type, png::ColorType::Grayscale);
    let counts: Vec<u16> = bytes
        .chunks_exact(2)
        .map(|b| u16::from_be_bytes([b[0], b[1]]))
        .collect();
    assert_eq!(counts, image.data);

    let back = DepthImage::read_png(&path, image.depth_unit).unwrap();
    assert_eq!(back.data, image.data);

    let preview = dir.join("preview.png");
    image.write_preview_png(&preview).unwrap();
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&preview).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut bytes = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut bytes).unwrap();
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    // No-return pixels stay black, returns never are.
    for (b, c) in bytes.iter().zip(&image.data) {
        assert_eq!(*b == 0, *c == 0);
    }
    assert!(matches!(
        DepthImage::read_png(&preview, 0.001),
        Err(DepthCameraError::NotZ16 { .. })
    ));
    assert!(matches!(
        DepthImage::read_png(&dir.join("missing.png"), 0.001),
        Err(DepthCameraError::Io { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_configuration_is_named() {
    let mut intr = Intrinsics::d435_848x480();
    intr.fx = 0.0;
    let err = DepthCamera::new(intr, D435NoiseModel::default(), 0.001).unwrap_err();
    assert!(err.to_string().contains("fx"), "{err}");
    let noise = D435NoiseModel {
        dropout_probability: 1.5,
        ..Default::default()
    };
    let err = DepthCamera::new(Intrinsics::d435_848x480(), noise, 0.001).unwrap_err();
    assert!(err.to_string().contains("dropout_probability"), "{err}");
    let err =
        DepthCamera::new(Intrinsics::d435_848x480(), D435NoiseModel::default(), 1e-5).unwrap_err();
    assert!(matches!(err, DepthCameraError::InvalidDepthUnit { .. }));
    assert!(DepthCamera::d435_848x480().validate().is_ok());
    let shape = RenderShape {
        pose: Isometry3::identity(),
        primitive: Primitive::Capsule {
            radius: -0.1,
            half_height: 0.1,
        },
        label: 12,
    };
    let err = shape.validate().unwrap_err();
    assert!(err.to_string().contains("radius") && err.to_string().contains("12"));
    let image = DepthImage::new(4, 3, 0.001);
    let err = image
        .point_cloud(&Intrinsics::d435_848x480(), &Isometry3::identity())
        .unwrap_err();
    assert!(matches!(err, DepthCameraError::SizeMismatch { .. }));
}

/// Independent reference: parry's ray casts (f32) in each shape's frame, nearest hit wins.
fn parry_depth(
    shapes: &[RenderShape],
    camera_pose: &Isometry3<f64>,
    ray_cam: Vector3<f64>,
) -> (f64, u16) {
    use parry3d::math::Vector as PVec;
    use parry3d::query::{Ray, RayCast};
    let mut best = (f64::INFINITY, 0);
    for s in shapes {
        let to_local = (camera_pose.inverse() * s.pose).inverse();
        let o = to_local.translation.vector;
        let d = to_local.rotation * ray_cam;
        // parry's cylinder axis is y; ours is z: rotate z onto y.
        let yz = |v: Vector3<f64>| PVec::new(v.x as f32, v.z as f32, -v.y as f32);
        let xyz = |v: Vector3<f64>| PVec::new(v.x as f32, v.y as f32, v.z as f32);
        let toi =
            match s.primitive {
                Primitive::Cuboid { half_extents } => parry3d::shape::Cuboid::new(xyz(
                    half_extents,
                ))
                .cast_local_ray(&Ray::new(xyz(o), xyz(d)), 100.0, true),
                Primitive::Sphere { radius } => parry3d::shape::Ball::new(radius as f32)
                    .cast_local_ray(&Ray::new(xyz(o), xyz(d)), 100.0, true),
                Primitive::Cylinder {
                    radius,
                    half_height,
                } => parry3d::shape::Cylinder::new(half_height as f32, radius as f32)
                    .cast_local_ray(&Ray::new(yz(o), yz(d)), 100.0, true),
                Primitive::Capsule {
                    radius,
                    half_height,
                } => parry3d::shape::Capsule::new_z(half_height as f32, radius as f32)
                    .cast_local_ray(&Ray::new(xyz(o), xyz(d)), 100.0, true),
            };
        if let Some(t) = toi.filter(|t| f64::from(*t) < best.0) {
            best = (f64::from(t), s.label);
        }
    }
    best
}

/// First point along `t * ray_cam` (optical depth t) inside any solid, in 20 um steps.
fn march_first_hit(
    shapes: &[RenderShape],
    camera_pose: &Isometry3<f64>,
    ray_cam: Vector3<f64>,
    max_depth: f64,
) -> Option<f64> {
    let locals: Vec<_> = shapes
        .iter()
        .map(|s| (s.primitive, (camera_pose.inverse() * s.pose).inverse()))
        .collect();
    let steps = (max_depth / 2e-5) as usize;
    (0..steps).map(|i| i as f64 * 2e-5).find(|&t| {
        let p = Point3::from(ray_cam * t);
        locals
            .iter()
            .any(|(prim, to_local)| prim.contains_local_point(&(to_local * p).coords))
    })
}

#[test]
fn random_scenes_agree_with_parry_ray_casts() {
    let mut camera = noiseless();
    camera.intrinsics = Intrinsics::d435_848x480().scaled_to(212, 120);
    let intr = camera.intrinsics;
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let mut checked_hits = 0;
    let mut marched_pixels = 0;
    for scene_index in 0..6 {
        let camera_pose = Isometry3::from_parts(
            Translation3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                1.0,
            ),
            UnitQuaternion::from_euler_angles(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            ),
        );
        let mut shapes = Vec::new();
        while shapes.len() < 12 {
            // Mostly in front, some beside and behind the lens to exercise the culling.
            let in_camera = Point3::new(
                rng.random_range(-0.8..0.8),
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.5..2.0),
            );
            let size = |rng: &mut ChaCha8Rng| rng.random_range(0.02..0.25);
            let primitive = match rng.random_range(0..4) {
                0 => Primitive::Cuboid {
                    half_extents: Vector3::new(size(&mut rng), size(&mut rng), size(&mut rng)),
                },
                1 => Primitive::Cylinder {
                    radius: size(&mut rng),
                    half_height: size(&mut rng),
                },
                2 => Primitive::Capsule {
                    radius: size(&mut rng),
                    half_height: size(&mut rng),
                },
                _ => Primitive::Sphere {
                    radius: size(&mut rng),
                },
            };
            let rotation = UnitQuaternion::from_euler_angles(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            );
            let pose = camera_pose * Isometry3::from_parts(in_camera.coords.into(), rotation);
            // Keep the lens outside every solid (that case has its own test).
            let clear = {
                let local =
                    pose.inverse_transform_point(&Point3::from(camera_pose.translation.vector));
                !primitive.contains_local_point(&local.coords)
                    && local.coords.norm() > primitive.bounding_radius() + 0.01
            };
            if clear {
                let label = shapes.len() as u16 + 1;
                shapes.push(RenderShape {
                    pose,
                    primitive,
                    label,
                });
            }
        }
        let image = camera.render(&shapes, &camera_pose, 0);
        let mut disagreements = 0;
        for v in 0..intr.height {
            for u in 0..intr.width {
                let (sx, sy) = slope(&intr, u, v);
                let (t, label) = parry_depth(&shapes, &camera_pose, Vector3::new(sx, sy, 1.0));
                let expected = (0.11..=3.0).contains(&t).then_some(t);
                match (expected, image.depth_m(u, v)) {
                    (Some(z), Some(g))
                        if (z - g).abs() <= 0.0006 && image.label(u, v) == Some(label) =>
                    {
                        checked_hits += 1;
                    }
                    (None, None) => {}
                    // parry casts cylinders through GJK in f32 and reports hits up to a few
                    // millimetres outside the rim; a fine march along the ray decides.
                    (_, got) => {
                        let d = Vector3::new(sx, sy, 1.0);
                        let marched = march_first_hit(&shapes, &camera_pose, d, 3.1);
                        let expected = marched.filter(|t| *t >= 0.11 && *t <= 3.0);
                        let agree = match (expected, got) {
                            (Some(z), Some(g)) => (z - g).abs() <= 0.0006,
                            (None, None) => true,
                            _ => false,
                        };
                        if !agree {
                            disagreements += 1;
                        }
                        marched_pixels += 1;
                    }
                }
            }
        }
        // Only rays grazing a silhouette closer than the march step may disagree.
        assert!(
            disagreements <= 3,
            "scene {scene_index}: {disagreements} pixels disagree with parry"
        );
    }
    assert!(checked_hits > 10_000, "only {checked_hits} hits compared");
    assert!(
        marched_pixels < 2_000,
        "{marched_pixels} pixels needed marching"
    );
}
