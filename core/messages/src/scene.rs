//! What perception reports about the table scene.

use iceoryx2::prelude::{PlacementDefault, ZeroCopySend};

use crate::bounded::{CapacityError, clamp_count};
use crate::placement::placement_from_default;
use crate::pose::Pose;

/// Most straight table edges in one estimate.
pub const SCENE_MAX_EDGES: usize = 8;
/// Most objects in one estimate.
pub const SCENE_MAX_OBJECTS: usize = 16;
/// Most vertices of one object's footprint hull.
pub const HULL_MAX_VERTICES: usize = 64;

/// The table plane `normal . x = offset` in the robot base frame (unit normal pointing up).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct TablePlane {
    pub normal: [f64; 3],
    /// m
    pub offset: f64,
}

/// A straight table edge between two points on the plane, base frame, m.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct TableEdge {
    pub start: [f64; 3],
    pub end: [f64; 3],
}

/// Primitive class of an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub enum ShapeClass {
    #[default]
    Unknown = 0,
    Box = 1,
    Cylinder = 2,
    Sphere = 3,
}

/// One detected object.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ObjectEstimate {
    /// Track identity from perception's tracker: the same physical object keeps its id from
    /// frame to frame while it stays in view (or is hidden only briefly); ids are never
    /// reused within one perception process. 0 means "not tracked".
    pub id: u32,
    pub shape: ShapeClass,
    hull_len: u32,
    /// Object frame in the robot base frame.
    pub pose: Pose,
    /// Half-extents along the object frame axes, m (a cylinder: radius, radius, half height).
    pub half_extents: [f64; 3],
    /// 0 to 1.
    pub confidence: f64,
    /// Footprint on the table: convex hull in base-frame (x, y), counter-clockwise, m.
    hull: [[f64; 2]; HULL_MAX_VERTICES],
}

impl Default for ObjectEstimate {
    fn default() -> Self {
        Self {
            id: 0,
            shape: ShapeClass::Unknown,
            hull_len: 0,
            pose: Pose::IDENTITY,
            half_extents: [0.0; 3],
            confidence: 0.0,
            hull: [[0.0; 2]; HULL_MAX_VERTICES],
        }
    }
}

impl ObjectEstimate {
    pub fn hull(&self) -> &[[f64; 2]] {
        &self.hull[..clamp_count(self.hull_len, HULL_MAX_VERTICES)]
    }

    /// Replaces the footprint hull.
    pub fn set_hull(&mut self, vertices: &[[f64; 2]]) -> Result<(), CapacityError> {
        if vertices.len() > HULL_MAX_VERTICES {
            return Err(CapacityError {
                list: "ObjectEstimate.hull",
                capacity: HULL_MAX_VERTICES,
                requested: vertices.len(),
            });
        }
        self.hull[..vertices.len()].copy_from_slice(vertices);
        self.hull[vertices.len()..].fill([0.0; 2]);
        self.hull_len = vertices.len() as u32;
        Ok(())
    }
}

/// One scene estimate from one depth frame.
#[derive(Debug, Clone, PartialEq, ZeroCopySend, PlacementDefault)]
#[repr(C)]
pub struct SceneEstimate {
    /// CLOCK_MONOTONIC time of the depth frame it came from, ns.
    pub capture_time_ns: u64,
    pub sequence: u64,
    pub table: TablePlane,
    edge_count: u32,
    object_count: u32,
    edges: [TableEdge; SCENE_MAX_EDGES],
    objects: [ObjectEstimate; SCENE_MAX_OBJECTS],
}

impl Default for SceneEstimate {
    fn default() -> Self {
        Self {
            capture_time_ns: 0,
            sequence: 0,
            table: TablePlane::default(),
            edge_count: 0,
            object_count: 0,
            edges: [TableEdge::default(); SCENE_MAX_EDGES],
            objects: [ObjectEstimate::default(); SCENE_MAX_OBJECTS],
        }
    }
}

impl SceneEstimate {
    pub fn edges(&self) -> &[TableEdge] {
        &self.edges[..clamp_count(self.edge_count, SCENE_MAX_EDGES)]
    }

    pub fn objects(&self) -> &[ObjectEstimate] {
        &self.objects[..clamp_count(self.object_count, SCENE_MAX_OBJECTS)]
    }

    pub fn push_edge(&mut self, edge: TableEdge) -> Result<(), CapacityError> {
        let n = self.edges().len();
        if n == SCENE_MAX_EDGES {
            return Err(CapacityError {
                list: "SceneEstimate.edges",
                capacity: SCENE_MAX_EDGES,
                requested: n + 1,
            });
        }
        self.edges[n] = edge;
        self.edge_count = n as u32 + 1;
        Ok(())
    }

    pub fn push_object(&mut self, object: ObjectEstimate) -> Result<(), CapacityError> {
        let n = self.objects().len();
        if n == SCENE_MAX_OBJECTS {
            return Err(CapacityError {
                list: "SceneEstimate.objects",
                capacity: SCENE_MAX_OBJECTS,
                requested: n + 1,
            });
        }
        self.objects[n] = object;
        self.object_count = n as u32 + 1;
        Ok(())
    }

    /// Drops all edges and objects.
    pub fn clear(&mut self) {
        self.edge_count = 0;
        self.object_count = 0;
    }

    /// What two views of a scene that did not change between them saw together: every object
    /// either saw (one object where centres lie within [`SAME_OBJECT`]) and the edges of both,
    /// as far as the message holds them; the rest of the message is `now`'s. An object seen
    /// by both is taken from the view that was surer of it: the later view may cut it at the
    /// image border (a 4 cm box, a third of it in view, comes out a cylinder of low
    /// confidence), where the earlier one saw it whole.
    pub fn merge_views(before: &SceneEstimate, now: &SceneEstimate) -> SceneEstimate {
        let near = |a: &ObjectEstimate, b: &ObjectEstimate| {
            let d2: f64 = (0..3)
                .map(|i| (a.pose.position[i] - b.pose.position[i]).powi(2))
                .sum();
            d2 < SAME_OBJECT * SAME_OBJECT
        };
        let mut merged = now.clone();
        merged.clear();
        let surest = now.objects().iter().map(|n| {
            before
                .objects()
                .iter()
                .filter(|o| near(o, n) && o.confidence > n.confidence)
                .max_by(|a, b| a.confidence.total_cmp(&b.confidence))
                .unwrap_or(n)
        });
        let unseen_now = before
            .objects()
            .iter()
            .filter(|o| !now.objects().iter().any(|n| near(o, n)));
        for o in surest.chain(unseen_now) {
            if merged.push_object(*o).is_err() {
                break;
            }
        }
        for e in now.edges().iter().chain(before.edges()) {
            if merged.push_edge(*e).is_err() {
                break;
            }
        }
        merged
    }
}

/// Objects of two views this close (centres, m) are one object seen twice.
pub const SAME_OBJECT: f64 = 0.05;

placement_from_default!(TablePlane, TableEdge, ShapeClass, ObjectEstimate);

crate::layout::payload_enum!(
    ShapeClass => [ShapeClass::Unknown, ShapeClass::Box, ShapeClass::Cylinder, ShapeClass::Sphere],
);

impl crate::layout::RawPayload for SceneEstimate {
    fn check_enums(bytes: &[u8]) -> Result<(), crate::layout::LayoutError> {
        use core::mem::{offset_of, size_of};
        // Every slot, used or not: the whole struct is read back.
        for i in 0..SCENE_MAX_OBJECTS {
            crate::layout::check_enum::<Self, ShapeClass>(
                bytes,
                offset_of!(Self, objects)
                    + i * size_of::<ObjectEstimate>()
                    + offset_of!(ObjectEstimate, shape),
                "objects[].shape",
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_lists_fill_to_capacity_then_refuse() {
        let mut scene = SceneEstimate::default();
        for i in 0..SCENE_MAX_OBJECTS {
            let mut o = ObjectEstimate {
                id: i as u32 + 1,
                confidence: i as f64 / 16.0,
                ..Default::default()
            };
            o.set_hull(&[[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]]).unwrap();
            scene.push_object(o).unwrap();
        }
        let err = scene.push_object(ObjectEstimate::default()).unwrap_err();
        assert_eq!(err.list, "SceneEstimate.objects");
        assert_eq!(err.requested, 17);
        assert_eq!(scene.objects().len(), 16);
        assert_eq!(scene.objects()[3].hull()[1], [0.1, 0.0]);
        assert_eq!(scene.objects()[3].id, 4);
        assert_eq!(ObjectEstimate::default().id, 0);
        let too_many = vec![[0.0; 2]; 65];
        assert!(ObjectEstimate::default().set_hull(&too_many).is_err());
    }

    #[test]
    fn corrupted_counts_are_clamped() {
        let mut scene = SceneEstimate {
            edge_count: 1000,
            ..Default::default()
        };
        assert_eq!(scene.edges().len(), SCENE_MAX_EDGES);
        scene.clear();
        assert!(scene.edges().is_empty());
    }
}
