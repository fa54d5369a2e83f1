//! [`FrameOutput`]: the record every output (metrics CSV, Rerun recording, exports) is written from.

use std::time::Instant;

use flowtwin_core::frame::Roi;
use flowtwin_core::geometry::cloud::PlanePoint;
use flowtwin_core::geometry::measure::CrossSection;
use flowtwin_core::geometry::mesh::{MeshChunk, SurfacePiece};
use flowtwin_core::image::bitmap::Bitmap;
use flowtwin_core::image::features::PixelPoint;
use flowtwin_core::image::prune::Skeleton;
use flowtwin_io::export::FrameMetrics;

/// Everything one frame produced, in the order of the stages: what the recorder logs.
#[derive(Debug, Clone, Default)]
pub struct FrameOutput {
    /// Frame number in capture order (the `frame` timeline).
    pub index: u64,
    /// Seconds since the first frame (the `capture_time` timeline).
    pub capture_time_s: f64,
    pub belt_speed_m_s: f64,
    /// Belt travel since frame 0, mm (z in docs/formats.md).
    pub z_mm: f64,
    /// The ROI in full-frame pixels; the 2-D data below is in ROI pixels.
    pub roi: Roi,
    /// The grayscale ROI, on the frames chosen by `--image-every`.
    pub roi_gray: Option<::image::GrayImage>,
    /// The binarised ROI (debug layer), when asked for.
    pub binary: Option<Bitmap>,
    /// The skeleton after thinning and pruning.
    pub skeleton: Option<Skeleton>,
    /// Feature points, ROI pixels, left to right.
    pub features_px: Vec<PixelPoint>,
    /// The same feature points on the laser plane (x, y mm), with the frame's z.
    pub profile: Vec<PlanePoint>,
    /// The full-resolution centre line (`FrameFeatures::centre_line`) on the laser plane: what
    /// cross-sections, the volume and `flowtwin tare` are computed from.
    pub dense_profile: Vec<PlanePoint>,
    /// The interpolated rows between the previous frame and this one: (z mm, points).
    pub interpolated: Vec<(f64, Vec<PlanePoint>)>,
    /// The height-coloured mesh strip this frame appended (logged once), if any.
    pub mesh: Option<MeshChunk>,
    /// The same strip between the measured rows only, when interpolated rows lie between them
    /// ([`flowtwin_core::geometry::mesh::StripMesh::coarse`]); the recording shows it unless `--mesh-detail full`.
    pub coarse_mesh: Option<MeshChunk>,
    /// What the surface dropped from its kept window with this frame, when it keeps it for an export
    /// ([`flowtwin_core::geometry::mesh::SurfaceParams::keep_evicted`]).
    pub surface_piece: Option<SurfacePiece>,
    /// The load above the empty belt, when an empty-belt profile is known.
    pub cross_section: Option<CrossSection>,
    /// Mass flow (t/h) when a bulk density is known.
    pub mass_flow_t_h: Option<f64>,
    /// The `--metrics` row, with the frame's status.
    pub metrics: FrameMetrics,
    /// Warnings about this frame (bad input, skipped stages), already phrased for a person.
    pub warnings: Vec<String>,
    /// When the source delivered the frame (a live camera's capture; see
    /// [`super::PipelineConfig::realtime`]): the origin of the capture-to-viewer latency.
    pub captured: Option<Instant>,
}
