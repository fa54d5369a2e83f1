//! Entity paths and timeline names of the recording (`../shared/CONTRACT.md`, "Rerun recording layout").

pub const APPLICATION_ID: &str = "flowtwin";

/// Sequence timeline: the frame number in capture order.
pub const TIMELINE_FRAME: &str = "frame";
/// Duration timeline: seconds since the first frame.
pub const TIMELINE_CAPTURE: &str = "capture_time";

pub const CAMERA_ROI: &str = "camera/roi";
pub const CAMERA_BINARY: &str = "camera/binary";
pub const CAMERA_SKELETON: &str = "camera/skeleton";
pub const CAMERA_FEATURES: &str = "camera/features";
pub const CAMERA_POLYLINE: &str = "camera/polyline";

/// The 3-D space: x across the belt, y up (height), z along the conveyor (right-handed, y up).
pub const WORLD: &str = "world";
/// The static drawing of the conveyor (outline, scanner, discharge), in world coordinates.
pub const CONVEYOR: &str = "world/conveyor";
/// The moving belt: everything below is in belt coordinates (the contract's x, y, z).
pub const BELT: &str = "world/belt";
pub const BELT_PROFILES: &str = "world/belt/profiles";
pub const BELT_INTERPOLATED: &str = "world/belt/interpolated";
/// Parent of the mesh chunks `world/belt/mesh/<chunk id>`.
pub const BELT_MESH: &str = "world/belt/mesh";

pub const METRIC_SKELETON: &str = "metrics/skeleton_px";
pub const METRIC_FEATURES: &str = "metrics/features";
pub const METRIC_INTERPOLATED: &str = "metrics/interpolated";
pub const METRIC_TRIANGLES: &str = "metrics/triangles";
pub const METRIC_AREA: &str = "metrics/area_mm2";
pub const METRIC_VOLUME_FLOW: &str = "metrics/volume_flow_m3_h";
pub const METRIC_CUMULATIVE: &str = "metrics/cumulative_volume_m3";
pub const METRIC_IMAGE_US: &str = "metrics/image_stage_us";
pub const METRIC_GEOMETRY_US: &str = "metrics/geometry_stage_us";
pub const METRIC_LOAD_OFFSET: &str = "metrics/load_offset_mm";
pub const METRIC_PEAK_HEIGHT: &str = "metrics/peak_height_mm";
pub const METRIC_MASS_FLOW: &str = "metrics/mass_flow_t_h";
pub const METRIC_BELT_SPEED: &str = "metrics/belt_speed_m_s";
/// Milliseconds from the frame's capture (the source delivering it) to its logging.
pub const METRIC_PIPELINE_LATENCY: &str = "metrics/pipeline_latency_ms";

/// Warnings, as a text log.
pub const LOG: &str = "log";

/// The entity of mesh chunk `id`.
pub fn mesh_chunk(id: u64) -> String {
    format!("{BELT_MESH}/{id:06}")
}
