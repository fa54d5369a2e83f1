//! Entity paths and timeline names of the recording (docs/formats.md, "Rerun recording layout"),
//! each defined once: as a `&str` constant, and under [`entity`] as the [`EntityPath`] the recorder
//! logs to (parsed on first use).

use std::sync::LazyLock;

use rerun::EntityPath;

pub const APPLICATION_ID: &str = "flowtwin";

/// Sequence timeline: the frame number in capture order.
pub const TIMELINE_FRAME: &str = "frame";
/// Duration timeline: seconds since the first frame.
pub const TIMELINE_CAPTURE: &str = "capture_time";
/// Time of day: when each frame was captured (a live source) or measured (a file replayed).
pub const TIMELINE_WALL: &str = "wall_time";

macro_rules! entities {
    ($($(#[$doc:meta])* $name:ident = $path:literal;)*) => {
        $($(#[$doc])* pub const $name: &str = $path;)*

        /// The same paths as [`EntityPath`]s.
        pub mod entity {
            use super::*;
            $(pub static $name: LazyLock<EntityPath> = LazyLock::new(|| EntityPath::from(super::$name));)*
        }
    };
}

entities! {
    CAMERA_ROI = "camera/roi";
    CAMERA_BINARY = "camera/binary";
    CAMERA_SKELETON = "camera/skeleton";
    CAMERA_FEATURES = "camera/features";
    CAMERA_POLYLINE = "camera/polyline";

    /// The 3-D space: x across the belt, y up (height), z along the conveyor (right-handed, y up).
    WORLD = "world";
    /// The static drawing of the conveyor (outline, scanner, discharge), in world coordinates.
    CONVEYOR = "world/conveyor";
    CONVEYOR_BELT = "world/conveyor/belt";
    CONVEYOR_METRES = "world/conveyor/metres";
    CONVEYOR_SCANNER = "world/conveyor/scanner";
    CONVEYOR_DISCHARGE = "world/conveyor/discharge";
    /// The height colour map's legend beside the belt at the scanner (a bar at the heights it maps,
    /// labelled in mm).
    CONVEYOR_LEGEND = "world/conveyor/legend";
    CONVEYOR_LEGEND_LABELS = "world/conveyor/legend/labels";
    /// The moving belt: everything below is in belt coordinates (x, y, z of docs/formats.md).
    BELT = "world/belt";
    BELT_PROFILES = "world/belt/profiles";
    BELT_INTERPOLATED = "world/belt/interpolated";
    /// Parent of the mesh chunks' slots `world/belt/mesh/<slot>`.
    BELT_MESH = "world/belt/mesh";
    /// Parent of the live view's smaller mesh chunks' slots (`world/belt/mesh/live/<slot>`).
    BELT_MESH_LIVE = "world/belt/mesh/live";

    METRIC_SKELETON = "metrics/skeleton_px";
    METRIC_FEATURES = "metrics/features";
    METRIC_INTERPOLATED = "metrics/interpolated";
    METRIC_TRIANGLES = "metrics/triangles";
    METRIC_AREA = "metrics/area_mm2";
    METRIC_VOLUME_FLOW = "metrics/volume_flow_m3_h";
    METRIC_CUMULATIVE = "metrics/cumulative_volume_m3";
    METRIC_IMAGE_US = "metrics/image_stage_us";
    METRIC_GEOMETRY_US = "metrics/geometry_stage_us";
    METRIC_LOAD_OFFSET = "metrics/load_offset_mm";
    METRIC_PEAK_HEIGHT = "metrics/peak_height_mm";
    METRIC_MASS_FLOW = "metrics/mass_flow_t_h";
    METRIC_BELT_SPEED = "metrics/belt_speed_m_s";
    /// Milliseconds from the frame's capture (the source delivering it) to its logging.
    METRIC_PIPELINE_LATENCY = "metrics/pipeline_latency_ms";

    /// Warnings, as a text log.
    LOG = "log";
}

/// The entity of the file's mesh slot `slot` (each holds the chunk logged there last).
pub fn mesh_chunk(slot: u64) -> String {
    format!("{BELT_MESH}/{slot:06}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entity_paths_are_the_constants() {
        assert_eq!(entity::CAMERA_ROI.to_string(), format!("/{CAMERA_ROI}"));
        assert_eq!(
            *entity::METRIC_PIPELINE_LATENCY,
            EntityPath::from(METRIC_PIPELINE_LATENCY)
        );
        assert!(entity::BELT_PROFILES.starts_with(&entity::BELT));
        assert_eq!(mesh_chunk(7), "world/belt/mesh/000007");
    }
}
