//! Loading and validating a scenario file.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use orl_robot_model::JointLimits;
use toml::Spanned;

use crate::error::{ScenarioError, line_column};
use crate::file::{
    CameraSpec, ObjectSpec, RandomizeSpec, RegionSpec, RobotSpec, ScenarioFile, ShapeSpec,
    TableSpec, TargetShapeSpec, TargetSpec,
};
use crate::instance::{Fact, SceneInstance};

/// A validated scenario file.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub path: PathBuf,
    pub name: String,
    pub description: String,
    pub robot: RobotSpec,
    pub camera: CameraSpec,
    pub tables: Vec<TableSpec>,
    pub regions: Vec<RegionSpec>,
    pub objects: Vec<ObjectSpec>,
    /// Calibration targets: fixed, seen by the camera, avoided by motions, never moved.
    pub targets: Vec<TargetSpec>,
    pub goal: Vec<Fact>,
    pub randomize: Vec<RandomizeSpec>,
    /// The overlay applied on top of the file ([`Scenario::with_overlay`]), if any.
    pub overlay: Option<PathBuf>,
}

/// Collects the context of one error: the file, its text, the span of the offending entry.
struct Checker<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Checker<'_> {
    fn invalid(
        &self,
        span: std::ops::Range<usize>,
        field: String,
        message: String,
    ) -> ScenarioError {
        let (line, _) = line_column(self.text, span.start);
        ScenarioError::Invalid {
            path: self.path.to_path_buf(),
            line,
            field,
            message,
        }
    }

    fn ensure(
        &self,
        ok: bool,
        span: &std::ops::Range<usize>,
        field: impl FnOnce() -> String,
        message: impl FnOnce() -> String,
    ) -> Result<(), ScenarioError> {
        if ok {
            Ok(())
        } else {
            Err(self.invalid(span.clone(), field(), message()))
        }
    }

    fn positive(
        &self,
        v: f64,
        span: &std::ops::Range<usize>,
        field: &str,
    ) -> Result<(), ScenarioError> {
        self.ensure(
            v.is_finite() && v > 0.0,
            span,
            || field.to_string(),
            || format!("must be a positive number, got {v}"),
        )
    }

    fn non_negative(
        &self,
        v: f64,
        span: &std::ops::Range<usize>,
        field: &str,
    ) -> Result<(), ScenarioError> {
        self.ensure(
            v.is_finite() && v >= 0.0,
            span,
            || field.to_string(),
            || format!("must be zero or positive, got {v}"),
        )
    }

    fn finite(
        &self,
        vs: &[f64],
        span: &std::ops::Range<usize>,
        field: &str,
    ) -> Result<(), ScenarioError> {
        self.ensure(
            vs.iter().all(|v| v.is_finite()),
            span,
            || field.to_string(),
            || format!("must be finite numbers, got {vs:?}"),
        )
    }

    fn range(
        &self,
        r: Option<[f64; 2]>,
        span: &std::ops::Range<usize>,
        field: &str,
    ) -> Result<(), ScenarioError> {
        if let Some([lo, hi]) = r {
            self.ensure(
                lo.is_finite() && hi.is_finite() && lo <= hi,
                span,
                || field.to_string(),
                || format!("must be [low, high] with low <= high, got [{lo}, {hi}]"),
            )?;
        }
        Ok(())
    }
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Validates scenario text; `path` names it in errors and anchors relative paths.
    pub fn parse(text: &str, path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let file: ScenarioFile =
            toml::from_str(text).map_err(|e| ScenarioError::syntax(path, text, &e))?;
        let c = Checker { path, text };

        let name_span = file.name.span();
        c.ensure(
            !file.name.get_ref().trim().is_empty(),
            &name_span,
            || "name".into(),
            || "must not be empty".into(),
        )?;

        check_robot(&c, &file.robot)?;
        check_camera(&c, &file.camera)?;

        let mut names = HashSet::new();
        let mut unique = |name: &str, span: &std::ops::Range<usize>, field: String| {
            c.ensure(names.insert(name.to_string()), span, || field, || {
                format!("name `{name}` is used twice (tables, regions and objects share one namespace)")
            })
        };
        for (i, t) in file.tables.iter().enumerate() {
            let span = t.span();
            let t = t.get_ref();
            let f = |k: &str| format!("tables[{i}] ({}).{k}", t.name);
            unique(&t.name, &span, f("name"))?;
            for (k, v) in ["x", "y", "z"].iter().zip(t.size) {
                c.positive(v, &span, &f(&format!("size.{k}")))?;
            }
            c.finite(&t.center, &span, &f("center"))?;
            c.finite(&[t.yaw], &span, &f("yaw"))?;
            c.non_negative(t.friction, &span, &f("friction"))?;
        }
        let table_names: HashSet<&str> = file
            .tables
            .iter()
            .map(|t| t.get_ref().name.as_str())
            .collect();
        for (i, r) in file.regions.iter().enumerate() {
            let span = r.span();
            let r = r.get_ref();
            let f = |k: &str| format!("regions[{i}] ({}).{k}", r.name);
            unique(&r.name, &span, f("name"))?;
            c.ensure(
                table_names.contains(r.on.as_str()),
                &span,
                || f("on"),
                || format!("no table named `{}`", r.on),
            )?;
            c.finite(&r.center, &span, &f("center"))?;
            c.positive(r.size[0], &span, &f("size.x"))?;
            c.positive(r.size[1], &span, &f("size.y"))?;
        }
        for (i, o) in file.objects.iter().enumerate() {
            let span = o.span();
            let o = o.get_ref();
            let f = |k: &str| format!("objects[{i}] ({}).{k}", o.name);
            unique(&o.name, &span, f("name"))?;
            check_shape(&c, &o.shape, &span, &f("shape"))?;
            c.positive(o.mass, &span, &f("mass"))?;
            c.non_negative(o.friction, &span, &f("friction"))?;
            c.ensure(
                table_names.contains(o.on.as_str()),
                &span,
                || f("on"),
                || format!("no table named `{}`", o.on),
            )?;
            c.finite(&o.xy, &span, &f("xy"))?;
            c.finite(&[o.yaw], &span, &f("yaw"))?;
        }

        for (i, t) in file.targets.iter().enumerate() {
            let span = t.span();
            let t = t.get_ref();
            let f = |k: &str| format!("targets[{i}] ({}).{k}", t.name);
            unique(&t.name, &span, f("name"))?;
            let TargetShapeSpec::Sphere { radius } = t.shape;
            c.positive(radius, &span, &f("shape.radius"))?;
            c.ensure(
                table_names.contains(t.on.as_str()),
                &span,
                || f("on"),
                || format!("no table named `{}`", t.on),
            )?;
            c.finite(&t.xy, &span, &f("xy"))?;
        }

        // A calibration cell (no objects) has nothing to bring about; a task must say what.
        let goal_span = file.goal.span();
        c.ensure(
            !file.goal.get_ref().is_empty() || file.objects.is_empty(),
            &goal_span,
            || "goal".into(),
            || "must hold at least one fact".into(),
        )?;
        let mut goal = Vec::new();
        for (i, g) in file.goal.get_ref().iter().enumerate() {
            goal.push(parse_fact(&c, g, i, &file)?);
        }

        let mut randomized = HashSet::new();
        for (i, r) in file.randomize.iter().enumerate() {
            check_randomize(&c, r, i, &file, &mut randomized)?;
        }

        let scenario = Scenario {
            path: path.to_path_buf(),
            name: file.name.into_inner(),
            description: file.description,
            robot: file.robot.into_inner(),
            camera: file.camera.into_inner(),
            tables: file.tables.into_iter().map(Spanned::into_inner).collect(),
            regions: file.regions.into_iter().map(Spanned::into_inner).collect(),
            objects: file.objects.into_iter().map(Spanned::into_inner).collect(),
            targets: file.targets.into_iter().map(Spanned::into_inner).collect(),
            goal,
            randomize: file
                .randomize
                .into_iter()
                .map(Spanned::into_inner)
                .collect(),
            overlay: None,
        };
        // The nominal scene must itself be sound: objects over their tables, regions on their
        // tables, no two objects overlapping.
        scenario.check_nominal(text)?;
        Ok(scenario)
    }

    pub(crate) fn check_nominal(&self, text: &str) -> Result<(), ScenarioError> {
        let scene = self.nominal();
        let c = Checker {
            path: &self.path,
            text,
        };
        let whole = 0..0;
        for (i, r) in scene.regions.iter().enumerate() {
            let t = scene.table(&r.table).expect("validated");
            let inside = [-1.0, 1.0].iter().all(|&sx| {
                [-1.0, 1.0].iter().all(|&sy| {
                    t.covers_xy(
                        r.center.x + sx * r.half_size.x,
                        r.center.y + sy * r.half_size.y,
                        -1e-9,
                    )
                })
            });
            c.ensure(
                inside,
                &whole,
                || format!("regions[{i}] ({})", r.name),
                || format!("does not lie on the top of table `{}`", r.table),
            )?;
        }
        for (i, o) in scene.objects.iter().enumerate() {
            let t = scene.table(&o.support).expect("validated");
            let p = o.pose.translation;
            c.ensure(
                t.covers_xy(p.x, p.y, 0.0),
                &whole,
                || format!("objects[{i}] ({}).xy", o.name),
                || format!("[{}, {}] is not over table `{}`", p.x, p.y, o.support),
            )?;
            for other in &scene.objects[..i] {
                c.ensure(
                    !o.footprint_overlaps(other),
                    &whole,
                    || format!("objects[{i}] ({}).xy", o.name),
                    || format!("overlaps object `{}`", other.name),
                )?;
            }
        }
        for (i, t) in scene.targets.iter().enumerate() {
            let table = scene.table(&t.support).expect("validated");
            c.ensure(
                table.covers_xy(t.centre.x, t.centre.y, 0.0),
                &whole,
                || format!("targets[{i}] ({}).xy", t.name),
                || {
                    format!(
                        "[{}, {}] is not over table `{}`",
                        t.centre.x, t.centre.y, t.support
                    )
                },
            )?;
        }
        Ok(())
    }

    /// The scene exactly as written, without randomisation.
    pub fn nominal(&self) -> SceneInstance {
        crate::randomization::build(self, None).expect("nominal scene needs no sampling")
    }

    /// Draws one scene from the randomisation ranges. The same seed gives the same scene.
    pub fn instantiate(&self, seed: u64) -> Result<SceneInstance, ScenarioError> {
        crate::randomization::build(self, Some(seed))
    }

    /// Directory of the scenario file, for resolving relative paths in it.
    pub fn dir(&self) -> &Path {
        self.path.parent().unwrap_or_else(|| Path::new("."))
    }
}

fn check_robot(c: &Checker, robot: &Spanned<RobotSpec>) -> Result<(), ScenarioError> {
    let span = robot.span();
    let r = robot.get_ref();
    c.finite(&r.base.position, &span, "robot.base.position")?;
    c.finite(&r.base.rpy, &span, "robot.base.rpy")?;
    let limits = JointLimits::panda();
    if let Some((j, v)) = limits.first_violation(&r.home) {
        return Err(c.invalid(
            span,
            format!("robot.home[{j}]"),
            format!(
                "{v} rad is outside joint {} limits [{}, {}]",
                j + 1,
                limits.position_min[j],
                limits.position_max[j]
            ),
        ));
    }
    c.ensure(
        (0.0..=0.04).contains(&r.finger),
        &span,
        || "robot.finger".into(),
        || format!("each finger opens 0 to 0.04 m, got {}", r.finger),
    )
}

fn check_camera(c: &Checker, camera: &Spanned<CameraSpec>) -> Result<(), ScenarioError> {
    let span = camera.span();
    let k = camera.get_ref();
    c.finite(&k.mount.position, &span, "camera.mount.position")?;
    c.finite(&k.mount.rpy, &span, "camera.mount.rpy")?;
    c.ensure(
        k.width > 0 && k.height > 0,
        &span,
        || "camera.width".into(),
        || format!("image size must be positive, got {}x{}", k.width, k.height),
    )?;
    c.positive(k.fx, &span, "camera.fx")?;
    c.positive(k.fy, &span, "camera.fy")?;
    c.ensure(
        (0.0..=k.width as f64).contains(&k.cx),
        &span,
        || "camera.cx".into(),
        || format!("{} lies outside the image width {}", k.cx, k.width),
    )?;
    c.ensure(
        (0.0..=k.height as f64).contains(&k.cy),
        &span,
        || "camera.cy".into(),
        || format!("{} lies outside the image height {}", k.cy, k.height),
    )?;
    c.positive(k.min_depth, &span, "camera.min_depth")?;
    c.ensure(
        k.max_depth > k.min_depth,
        &span,
        || "camera.max_depth".into(),
        || format!("must exceed min_depth {}, got {}", k.min_depth, k.max_depth),
    )?;
    c.positive(k.depth_unit, &span, "camera.depth_unit")?;
    c.ensure(
        k.max_depth / k.depth_unit <= u16::MAX as f64,
        &span,
        || "camera.depth_unit".into(),
        || {
            format!(
                "max_depth {} m does not fit in 16-bit counts of {} m",
                k.max_depth, k.depth_unit
            )
        },
    )?;
    c.positive(k.baseline, &span, "camera.baseline")?;
    c.non_negative(k.subpixel, &span, "camera.subpixel")?;
    c.ensure(
        (0.0..1.0).contains(&k.dropout),
        &span,
        || "camera.dropout".into(),
        || format!("must be in [0, 1), got {}", k.dropout),
    )
}

fn check_shape(
    c: &Checker,
    s: &ShapeSpec,
    span: &std::ops::Range<usize>,
    field: &str,
) -> Result<(), ScenarioError> {
    match *s {
        ShapeSpec::Box { half_extents } => {
            for (k, v) in ["x", "y", "z"].iter().zip(half_extents) {
                c.positive(v, span, &format!("{field}.half_extents.{k}"))?;
            }
            Ok(())
        }
        ShapeSpec::Cylinder { radius, height } => {
            c.positive(radius, span, &format!("{field}.radius"))?;
            c.positive(height, span, &format!("{field}.height"))
        }
    }
}

fn parse_fact(
    c: &Checker,
    g: &Spanned<String>,
    i: usize,
    file: &ScenarioFile,
) -> Result<Fact, ScenarioError> {
    let span = g.span();
    let words: Vec<&str> = g
        .get_ref()
        .trim_matches(|ch| ch == '(' || ch == ')' || char::is_whitespace(ch))
        .split_whitespace()
        .collect();
    let field = || format!("goal[{i}]");
    let is_object = |n: &str| file.objects.iter().any(|o| o.get_ref().name == n);
    let is_surface = |n: &str| {
        file.tables.iter().any(|t| t.get_ref().name == n)
            || file.regions.iter().any(|r| r.get_ref().name == n)
            || is_object(n)
    };
    match words.as_slice() {
        ["on", what, surface] => {
            c.ensure(is_object(what), &span, field, || {
                format!("`{what}` is not an object")
            })?;
            c.ensure(is_surface(surface), &span, field, || {
                format!("`{surface}` is not a table, region or object")
            })?;
            c.ensure(what != surface, &span, field, || {
                format!("`{what}` cannot be on itself")
            })?;
        }
        [pred, ..] => {
            return Err(c.invalid(
                span,
                field(),
                format!("unknown goal predicate `{pred}` (known: `on OBJECT SURFACE`)"),
            ));
        }
        [] => return Err(c.invalid(span, field(), "empty fact".into())),
    }
    Ok(Fact {
        predicate: words[0].to_string(),
        args: words[1..].iter().map(|s| s.to_string()).collect(),
    })
}

fn check_randomize(
    c: &Checker,
    r: &Spanned<RandomizeSpec>,
    i: usize,
    file: &ScenarioFile,
    seen: &mut HashSet<String>,
) -> Result<(), ScenarioError> {
    let span = r.span();
    let r = r.get_ref();
    let f = |k: &str| format!("randomize[{i}].{k}");
    let target = match (&r.object, &r.table) {
        (Some(o), None) => {
            c.ensure(
                file.objects.iter().any(|x| &x.get_ref().name == o),
                &span,
                || f("object"),
                || format!("no object named `{o}`"),
            )?;
            o
        }
        (None, Some(t)) => {
            c.ensure(
                file.tables.iter().any(|x| &x.get_ref().name == t),
                &span,
                || f("table"),
                || format!("no table named `{t}`"),
            )?;
            let object_only = [
                ("x", r.x.is_some()),
                ("y", r.y.is_some()),
                ("radius", r.radius.is_some()),
                ("angle", r.angle.is_some()),
                ("shape", r.shape.is_some()),
                ("half_extent_xy", r.half_extent_xy.is_some()),
                ("friction", r.friction.is_some()),
            ];
            if let Some((k, _)) = object_only.iter().find(|(_, set)| *set) {
                return Err(c.invalid(
                    span,
                    f(k),
                    "applies to objects only; tables take yaw and yaw_sigma".into(),
                ));
            }
            t
        }
        _ => {
            return Err(c.invalid(
                span,
                f("object"),
                "name exactly one of `object` or `table`".into(),
            ));
        }
    };
    c.ensure(
        seen.insert(target.clone()),
        &span,
        || f("object"),
        || format!("`{target}` is randomised twice"),
    )?;
    for (k, v) in [
        ("x", r.x),
        ("y", r.y),
        ("radius", r.radius),
        ("angle", r.angle),
        ("yaw", r.yaw),
        ("half_extent_xy", r.half_extent_xy),
        ("friction", r.friction),
    ] {
        c.range(v, &span, &f(k))?;
    }
    c.ensure(
        r.radius.is_some() == r.angle.is_some(),
        &span,
        || f("radius"),
        || "polar placement takes both `radius` and `angle`".into(),
    )?;
    c.ensure(
        !(r.radius.is_some() && (r.x.is_some() || r.y.is_some())),
        &span,
        || f("radius"),
        || "use either `x`/`y` or `radius`/`angle`, not both".into(),
    )?;
    if let Some(s) = r.yaw_sigma {
        c.non_negative(s, &span, &f("yaw_sigma"))?;
    }
    if let Some([lo, _]) = r.half_extent_xy {
        c.positive(lo, &span, &f("half_extent_xy"))?;
    }
    if let Some([lo, _]) = r.friction {
        c.non_negative(lo, &span, &f("friction"))?;
    }
    if let Some([lo, _]) = r.radius {
        c.non_negative(lo, &span, &f("radius"))?;
    }
    if let Some(shapes) = &r.shape {
        c.ensure(
            !shapes.is_empty(),
            &span,
            || f("shape"),
            || "must list at least one shape".into(),
        )?;
    }
    Ok(())
}
