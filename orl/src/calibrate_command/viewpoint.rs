//! Where the arm takes the camera for a calibration: camera poses looking at a target, the
//! reachable and collision-free configurations that put the camera there (IK of the Panda,
//! the sphere model of orl-motion), a choice among them for spread, and the tour through
//! them planned with RRT-Connect before the arm moves at all.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use orl_motion::{CollisionWorld, RrtOptions, rrt_connect};
use orl_robot_model::{IkOptions, JointVector, Panda};
use orl_scenario::CameraSpec;

/// A camera pose and the configuration that realises it under the nominal mount.
#[derive(Debug, Clone, PartialEq)]
pub struct Station {
    pub q: JointVector,
    /// The camera's optical frame in the world, as the nominal mount puts it.
    pub camera: Isometry3<f64>,
    /// What the station is, for the report.
    pub label: String,
    /// Where the nominal mount predicts the target's centre in the camera frame.
    pub predicted: Vector3<f64>,
}

/// Turns camera poses into configurations: IK through the nominal mount, collision-free.
pub struct Reach<'a> {
    panda: &'a Panda,
    world: &'a CollisionWorld,
    base: Isometry3<f64>,
    camera_to_tcp: Isometry3<f64>,
    ik: IkOptions,
}

impl<'a> Reach<'a> {
    pub fn new(
        panda: &'a Panda,
        world: &'a CollisionWorld,
        mount: &Isometry3<f64>,
        start: JointVector,
    ) -> Self {
        let hand_to_tcp = panda.link_poses(&start).hand().inverse() * panda.tcp_pose(&start);
        Self {
            panda,
            world,
            base: *world.base(),
            camera_to_tcp: mount.inverse() * hand_to_tcp,
            ik: IkOptions::analytic_near(start, 4),
        }
    }

    /// The first free configuration (nearest the start) that puts the camera at `camera`.
    pub fn configuration(&self, camera: &Isometry3<f64>) -> Option<JointVector> {
        let tcp = self.base.inverse() * camera * self.camera_to_tcp;
        let solutions = self.panda.inverse_kinematics(&tcp, &self.ik).ok()?;
        solutions.into_iter().find(|q| self.world.is_free(q))
    }
}

/// The camera at `eye` looking at `aim`, turned by `roll` about its line of sight (optical z
/// forward, x right, y down); roll 0 puts the image's x axis horizontal.
pub fn look_at(eye: &Point3<f64>, aim: &Point3<f64>, roll: f64) -> Isometry3<f64> {
    let forward = aim - eye;
    // face_towards puts z along `forward` and y nearest `up`; the image's y is down.
    let side = if forward.normalize().z.abs() > 0.99 {
        Vector3::x()
    } else {
        -Vector3::z()
    };
    let look = UnitQuaternion::face_towards(&forward, &side);
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        look * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll),
    )
}

/// True when `p` (camera frame) projects within `share` of the image's half extents.
pub fn in_view(spec: &CameraSpec, p: &Vector3<f64>, share: f64) -> bool {
    if p.z <= spec.min_depth {
        return false;
    }
    let u = spec.fx * p.x / p.z + spec.cx;
    let v = spec.fy * p.y / p.z + spec.cy;
    let (w, h) = (f64::from(spec.width), f64::from(spec.height));
    ((u - 0.5 * w).abs() <= share * 0.5 * w) && ((v - 0.5 * h).abs() <= share * 0.5 * h)
}

/// Distances of the camera from the sphere's centre, m: the D435's noise is below 1 mm
/// there and a 10 cm sphere fills a fifth of the view.
const SPHERE_DISTANCES: [f64; 3] = [0.36, 0.44, 0.52];
/// Tilts of the line of sight from the vertical, rad.
const SPHERE_TILTS: [f64; 4] = [0.0, 0.35, 0.6, 0.85];
/// Rolls about the line of sight, rad.
const SPHERE_ROLLS: [f64; 6] = [
    -std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_4,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::PI,
];
/// Where the line of sight passes the sphere's centre, camera x and y, m: the sphere is then
/// seen off the middle of the image, which the solve needs (centres spread in the camera).
const SPHERE_AIMS: [[f64; 2]; 5] = [
    [0.0, 0.0],
    [0.04, 0.0],
    [-0.04, 0.0],
    [0.0, 0.03],
    [0.0, -0.03],
];

/// Reachable stations looking at a sphere at `centre` (world), chosen for spread: greedily,
/// each the one farthest (camera rotation, rad, plus three times the shift of the sphere in
/// the camera frame, m) from those chosen.
pub fn sphere_stations(
    reach: &Reach,
    spec: &CameraSpec,
    centre: &Point3<f64>,
    radius: f64,
    count: usize,
) -> Vec<Station> {
    let mut candidates = Vec::new();
    for &distance in &SPHERE_DISTANCES {
        for &tilt in &SPHERE_TILTS {
            let azimuths = if tilt == 0.0 { 1 } else { 8 };
            for k in 0..azimuths {
                let azimuth = std::f64::consts::TAU * k as f64 / 8.0;
                let out = Vector3::new(
                    tilt.sin() * azimuth.cos(),
                    tilt.sin() * azimuth.sin(),
                    tilt.cos(),
                );
                let eye = centre + out * distance;
                for &roll in &SPHERE_ROLLS {
                    let straight = look_at(&eye, centre, roll);
                    for [ax, ay] in SPHERE_AIMS {
                        let aim = straight * Point3::new(ax, ay, distance);
                        let camera = look_at(&eye, &aim, roll);
                        let predicted = (camera.inverse() * centre).coords;
                        // The sphere whole and well inside: a mount that is off by a few
                        // centimetres must still show it.
                        let rim = [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y()]
                            .map(|d| predicted + d * radius);
                        if !in_view(spec, &predicted, 0.55)
                            || !rim.iter().all(|p| in_view(spec, p, 0.8))
                        {
                            continue;
                        }
                        candidates.push((
                            camera,
                            predicted,
                            format!(
                                "d {distance:.2} m, tilt {:.0}°, azimuth {:.0}°, roll {:.0}°, aim ({ax:+.2}, {ay:+.2})",
                                tilt.to_degrees(),
                                azimuth.to_degrees(),
                                roll.to_degrees()
                            ),
                        ));
                    }
                }
            }
        }
    }
    let reachable: Vec<Station> = candidates
        .into_iter()
        .filter_map(|(camera, predicted, label)| {
            reach.configuration(&camera).map(|q| Station {
                q,
                camera,
                label,
                predicted,
            })
        })
        .collect();
    spread_choice(reachable, count, |a, b| {
        a.camera.rotation.angle_to(&b.camera.rotation) + 3.0 * (a.predicted - b.predicted).norm()
    })
}

/// Greedy farthest-first choice of `count` stations under `distance`, starting from the
/// first.
pub fn spread_choice(
    mut pool: Vec<Station>,
    count: usize,
    distance: impl Fn(&Station, &Station) -> f64,
) -> Vec<Station> {
    let mut chosen: Vec<Station> = Vec::new();
    if pool.is_empty() {
        return chosen;
    }
    chosen.push(pool.remove(0));
    while chosen.len() < count && !pool.is_empty() {
        let (best, _) = pool
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let d = chosen
                    .iter()
                    .map(|c| distance(c, s))
                    .fold(f64::INFINITY, f64::min);
                (i, d)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .expect("pool is not empty");
        chosen.push(pool.remove(best));
    }
    chosen
}

/// A tour: the stations in the order visited, the path to each from the one before (the
/// first from `start`), and the path from the last back to `start`.
pub struct Tour {
    pub stations: Vec<Station>,
    pub paths: Vec<Vec<JointVector>>,
    pub home: Vec<JointVector>,
    /// Stations left out because no motion reached them, with the reason.
    pub dropped: Vec<(String, String)>,
}

/// Orders `stations` nearest-first in joint space from `start` and plans every motion of the
/// tour with RRT-Connect; a station no motion reaches is dropped (named in `dropped`).
/// Everything is planned here, before the arm moves.
pub fn plan_tour(
    world: &CollisionWorld,
    start: &JointVector,
    mut stations: Vec<Station>,
    rrt: &RrtOptions,
) -> anyhow::Result<Tour> {
    anyhow::ensure!(
        world.is_free(start),
        "the arm's configuration {start:.3?} is in collision with the scene (or within the \
         margin): move it clear before calibrating"
    );
    let distance = |a: &JointVector, b: &JointVector| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let mut ordered = Vec::new();
    let mut at = *start;
    while !stations.is_empty() {
        let (i, _) = stations
            .iter()
            .enumerate()
            .map(|(i, s)| (i, distance(&at, &s.q)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("not empty");
        let s = stations.remove(i);
        at = s.q;
        ordered.push(s);
    }
    let mut tour = Tour {
        stations: Vec::new(),
        paths: Vec::new(),
        home: Vec::new(),
        dropped: Vec::new(),
    };
    let mut at = *start;
    for (k, s) in ordered.into_iter().enumerate() {
        let options = RrtOptions {
            seed: rrt.seed.wrapping_add(k as u64),
            ..rrt.clone()
        };
        match rrt_connect(world, &at, &s.q, &options) {
            Ok(path) => {
                at = s.q;
                tour.paths.push(path.waypoints);
                tour.stations.push(s);
            }
            Err(e) => tour.dropped.push((s.label, e.to_string())),
        }
    }
    if !tour.stations.is_empty() {
        tour.home = rrt_connect(world, &at, start, rrt)
            .map_err(|e| anyhow::anyhow!("no motion back to the start from the last station: {e}"))?
            .waypoints;
    }
    Ok(tour)
}

#[cfg(test)]
mod tests {
    use super::*;
    use orl_motion::CollisionOptions;

    #[test]
    fn stations_around_the_calibration_sphere_are_free_spread_and_toured() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/calibrate-hand-eye.toml"
        );
        let scene = orl_scenario::Scenario::load(path).unwrap().nominal();
        let panda = Panda::new();
        let world = CollisionWorld::from_scene(
            &scene,
            &panda,
            &CollisionOptions {
                margin: 0.02,
                ..CollisionOptions::default()
            },
        )
        .unwrap();
        let mount = scene.camera.mount.isometry();
        let home = scene.robot.home;
        let reach = Reach::new(&panda, &world, &mount, home);
        let sphere = scene.target("sphere").unwrap();
        let stations = sphere_stations(&reach, &scene.camera, &sphere.centre, 0.05, 12);
        assert_eq!(stations.len(), 12);
        for s in &stations {
            assert!(world.is_free(&s.q), "{}", s.label);
            // The configuration puts the camera where the station says, under the mount.
            let camera = scene.robot.base * panda.link_poses(&s.q).hand() * mount;
            assert!((camera.translation.vector - s.camera.translation.vector).norm() < 1e-4);
            assert!(in_view(&scene.camera, &s.predicted, 0.55), "{}", s.label);
        }
        // Rotations about several axes, and no two stations alike.
        let mut smallest = f64::INFINITY;
        for (i, a) in stations.iter().enumerate() {
            for b in &stations[i + 1..] {
                smallest = smallest.min(a.camera.rotation.angle_to(&b.camera.rotation));
            }
        }
        assert!(smallest.to_degrees() > 5.0, "{smallest}");
        let tour = plan_tour(&world, &home, stations, &RrtOptions::default()).unwrap();
        assert_eq!(tour.stations.len() + tour.dropped.len(), 12);
        assert!(tour.stations.len() >= 10, "{:?}", tour.dropped);
        assert_eq!(tour.paths[0].first(), Some(&home));
        for (k, s) in tour.stations.iter().enumerate() {
            assert_eq!(tour.paths[k].last(), Some(&s.q));
        }
        assert_eq!(tour.home.last(), Some(&home));
        // An arm reaching down into the low table: refused before anything is planned.
        let into_table = [0.0, 1.3, 0.0, -0.8, 0.0, 2.0, 0.0];
        assert!(!world.is_free(&into_table));
        let e = plan_tour(&world, &into_table, Vec::new(), &RrtOptions::default());
        assert!(e.err().unwrap().to_string().contains("in collision"));
    }
}
