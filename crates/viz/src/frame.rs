//! What one frame logs, one function per layer ([`super::Layer`]). The 2-D layers are in ROI pixels:
//! Rerun puts a pixel's centre at +0.5, docs/formats.md at 0, so points are logged at `(u + 0.5, v + 0.5)`
//! to sit on their pixels. The 3-D layers are in belt coordinates under `world/belt`.

use ::image::GrayImage;
use ::image::ImageEncoder as _;
use rerun::EntityPath;
use rerun::archetypes::{
    EncodedImage, Image, LineStrips2D, Points2D, Points3D, Scalars, SeriesLines, TextLog,
    Transform3D,
};
use rerun::components::{DrawOrder, MediaType, Radius, TextLogLevel};

use super::items::{FrameItems, Item};
use super::options::ImageCodec;
use super::paths::entity;
use flowtwin_pipeline::FrameOutput;

/// `camera/roi`: the grayscale ROI, compressed by `codec` ([`ImageCodec`]). Pixels darker than
/// `floor` are logged as 0: the dark background is sensor noise below the threshold, and flattening it
/// lets any compression shrink the image several-fold.
pub(crate) fn roi_image(
    items: &mut FrameItems,
    img: &GrayImage,
    floor: u8,
    codec: ImageCodec,
    quality: u8,
) {
    let (w, h) = img.dimensions();
    let bytes: Vec<u8> = if floor == 0 {
        img.as_raw().clone()
    } else {
        img.as_raw()
            .iter()
            .map(|&v| if v < floor { 0 } else { v })
            .collect()
    };
    let order = DrawOrder(0.0.into());
    let mut encoded = Vec::with_capacity(bytes.len() / 8);
    let (ok, media) = match codec {
        ImageCodec::Png => {
            let enc = ::image::codecs::png::PngEncoder::new_with_quality(
                &mut encoded,
                ::image::codecs::png::CompressionType::Best,
                ::image::codecs::png::FilterType::Adaptive,
            );
            let ok = enc.write_image(&bytes, w, h, ::image::ExtendedColorType::L8);
            (ok.is_ok(), MediaType::png())
        }
        ImageCodec::Jpeg => {
            let enc = ::image::codecs::jpeg::JpegEncoder::new_with_quality(
                &mut encoded,
                quality.clamp(1, 100),
            );
            let ok = enc.write_image(&bytes, w, h, ::image::ExtendedColorType::L8);
            (ok.is_ok(), MediaType::jpeg())
        }
        ImageCodec::Raw => (false, MediaType::png()),
    };
    if ok {
        items.push(
            &entity::CAMERA_ROI,
            &EncodedImage::from_file_contents(encoded)
                .with_media_type(media)
                .with_draw_order(order),
            true,
        );
    } else {
        items.push(
            &entity::CAMERA_ROI,
            &Image::from_l8(bytes, [w, h]).with_draw_order(order),
            true,
        );
    }
}

/// `camera/binary`: the binarised ROI, half transparent over the gray one.
pub(crate) fn binary_image(items: &mut FrameItems, f: &FrameOutput) {
    let Some(b) = &f.binary else { return };
    let img = b.to_gray_image();
    let (w, h) = img.dimensions();
    items.push(
        &entity::CAMERA_BINARY,
        &Image::from_l8(img.into_raw(), [w, h])
            .with_opacity(0.5)
            .with_draw_order(DrawOrder(1.0.into())),
        true,
    );
}

/// `camera/skeleton`: the pixels of the thinned and pruned line.
pub(crate) fn skeleton(items: &mut FrameItems, f: &FrameOutput) {
    let Some(s) = &f.skeleton else { return };
    let pts: Vec<[f32; 2]> = s
        .pixels()
        .map(|(u, v)| [u as f32 + 0.5, v as f32 + 0.5])
        .collect();
    items.push(
        &entity::CAMERA_SKELETON,
        &Points2D::new(pts)
            .with_colors([[40, 220, 90]])
            .with_radii([Radius::new_ui_points(1.0)])
            .with_draw_order(DrawOrder(2.0.into())),
        true,
    );
}

/// The feature points in ROI pixels, on their pixels' centres.
pub(crate) fn feature_pixels(f: &FrameOutput) -> Vec<[f32; 2]> {
    f.features_px
        .iter()
        .map(|q| [q.u + 0.5, q.v + 0.5])
        .collect()
}

/// `camera/polyline`: the line through the feature points.
pub(crate) fn polyline(items: &mut FrameItems, pixels: &[[f32; 2]]) {
    items.push(
        &entity::CAMERA_POLYLINE,
        &LineStrips2D::new([pixels.to_vec()])
            .with_colors([[255, 200, 40]])
            .with_radii([Radius::new_ui_points(1.0)])
            .with_draw_order(DrawOrder(3.0.into())),
        true,
    );
}

/// `camera/features`: the feature points.
pub(crate) fn features(items: &mut FrameItems, pixels: Vec<[f32; 2]>) {
    items.push(
        &entity::CAMERA_FEATURES,
        &Points2D::new(pixels)
            .with_colors([[255, 60, 60]])
            .with_radii([Radius::new_ui_points(3.0)])
            .with_draw_order(DrawOrder(4.0.into())),
        true,
    );
}

/// `world/belt`: moved by −z each frame, so the row scanned now sits under the scanner and earlier
/// rows ride towards the discharge (a pure translation keeps the meshes' winding and lighting).
pub(crate) fn belt_transform(items: &mut FrameItems, z: f32) {
    items.push(
        &entity::BELT,
        &Transform3D::from_translation([0.0, 0.0, -z]),
        false,
    );
}

/// `world/belt/profiles`: the frame's feature points on the laser plane, at its z.
pub(crate) fn profiles(items: &mut FrameItems, f: &FrameOutput) {
    let z = f.z_mm as f32;
    let pts: Vec<[f32; 3]> = f
        .profile
        .iter()
        .map(|q| [q.x as f32, q.y as f32, z])
        .collect();
    items.push(
        &entity::BELT_PROFILES,
        &Points3D::new(pts)
            .with_colors([[255, 60, 60]])
            .with_radii([Radius::new_ui_points(2.5)]),
        true,
    );
}

/// `world/belt/interpolated`: the rows interpolated between the previous frame and this one.
pub(crate) fn interpolated(items: &mut FrameItems, f: &FrameOutput) {
    let n: usize = f.interpolated.iter().map(|(_, r)| r.len()).sum();
    let mut pts: Vec<[f32; 3]> = Vec::with_capacity(n);
    for (rz, row) in &f.interpolated {
        let rz = *rz as f32;
        pts.extend(row.iter().map(|q| [q.x as f32, q.y as f32, rz]));
    }
    items.push(
        &entity::BELT_INTERPOLATED,
        &Points3D::new(pts)
            .with_colors([[80, 200, 255]])
            .with_radii([Radius::new_ui_points(1.2)]),
        true,
    );
}

/// `metrics/...`: one scalar per series. A skipped frame measured nothing: only the belt's position
/// in time (speed, running total) and the pipeline's lag are logged for it.
/// Whether the belt speed is logged on this frame: when it changed by more than 0.1 % since it was
/// last logged, or a second of capture time later (a steady belt's speed is a sample a second, not 60).
pub(crate) fn speed_due(f: &FrameOutput, last: Option<(f64, f64)>) -> bool {
    match last {
        None => true,
        Some((t, v)) => {
            f.capture_time_s - t >= 1.0
                || f.capture_time_s < t
                || (f.belt_speed_m_s - v).abs() > 1e-3 * v.abs().max(1e-6)
        }
    }
}

/// `diagnostics`: this frame logs the pipeline's own metrics (the debug layers' sample).
pub(crate) fn metrics(items: &mut FrameItems, f: &FrameOutput, speed: bool, diagnostics: bool) {
    let m = &f.metrics;
    // The pipeline's own diagnostics (counts, timings, latency) are debug items: sampled in the file
    // like the other debug layers; the measurements are logged on every frame.
    if !m.status.is_skipped() {
        if diagnostics {
            scalar(items, &entity::METRIC_SKELETON, m.skeleton_px as f64, true);
        }
        if diagnostics {
            scalar(items, &entity::METRIC_FEATURES, m.features as f64, true);
        }
        if diagnostics {
            scalar(
                items,
                &entity::METRIC_INTERPOLATED,
                m.interpolated as f64,
                true,
            );
        }
        if diagnostics {
            scalar(items, &entity::METRIC_TRIANGLES, m.triangles as f64, true);
        }
        scalar(items, &entity::METRIC_AREA, m.area_mm2, false);
        scalar(
            items,
            &entity::METRIC_VOLUME_FLOW,
            m.volume_flow_m3_h,
            false,
        );
        if diagnostics {
            scalar(items, &entity::METRIC_IMAGE_US, m.image_stage_us, true);
        }
        if diagnostics {
            scalar(
                items,
                &entity::METRIC_GEOMETRY_US,
                m.geometry_stage_us,
                true,
            );
        }
    }
    scalar(
        items,
        &entity::METRIC_CUMULATIVE,
        m.cumulative_volume_m3,
        false,
    );
    if speed {
        scalar(items, &entity::METRIC_BELT_SPEED, f.belt_speed_m_s, false);
    }
    if let Some(c) = f.captured {
        let ms = c.elapsed().as_secs_f64() * 1e3;
        if diagnostics {
            scalar(items, &entity::METRIC_PIPELINE_LATENCY, ms, true);
        }
    }
    if let Some(cs) = &f.cross_section {
        scalar(
            items,
            &entity::METRIC_LOAD_OFFSET,
            cs.centre_offset_mm,
            false,
        );
        scalar(items, &entity::METRIC_PEAK_HEIGHT, cs.peak_height_mm, false);
    }
    if let Some(mf) = f.mass_flow_t_h {
        scalar(items, &entity::METRIC_MASS_FLOW, mf, false);
    }
}

fn scalar(items: &mut FrameItems, path: &EntityPath, v: f64, debug: bool) {
    if v.is_finite() {
        items.push(path, &Scalars::single(v), debug);
    }
}

/// Each metric's series named with its unit (static `SeriesLines` on its entity), as the viewer's
/// legends and tooltips show them.
/// `who` (e.g. the conveyor) leads each name when several recordings share a chart.
pub(crate) fn metric_series(who: &str) -> Vec<Item> {
    let mut out = FrameItems::default();
    for (path, name) in [
        (&entity::METRIC_SKELETON, "skeleton (px)"),
        (&entity::METRIC_FEATURES, "feature points"),
        (&entity::METRIC_INTERPOLATED, "interpolated points"),
        (&entity::METRIC_TRIANGLES, "triangles"),
        (&entity::METRIC_AREA, "cross-section (mm²)"),
        (&entity::METRIC_VOLUME_FLOW, "volume flow (m³/h)"),
        (&entity::METRIC_CUMULATIVE, "volume (m³)"),
        (&entity::METRIC_IMAGE_US, "image stage (µs)"),
        (&entity::METRIC_GEOMETRY_US, "geometry stage (µs)"),
        (&entity::METRIC_LOAD_OFFSET, "load offset (mm)"),
        (&entity::METRIC_PEAK_HEIGHT, "peak height (mm)"),
        (&entity::METRIC_MASS_FLOW, "mass flow (t/h)"),
        (&entity::METRIC_BELT_SPEED, "belt speed (m/s)"),
        (&entity::METRIC_PIPELINE_LATENCY, "capture to log (ms)"),
    ] {
        let name = if who.is_empty() {
            name.to_owned()
        } else {
            format!("{who} {name}")
        };
        out.push(path, &SeriesLines::new().with_names([name]), false);
    }
    out.items
}

/// The recording's properties (`__properties/flowtwin`): text values, one component each.
pub(crate) fn properties(values: &[(String, String)]) -> Vec<Item> {
    if values.is_empty() {
        return Vec::new();
    }
    let mut any = rerun::AnyValues::default();
    for (key, value) in values {
        let Ok(field) = rerun::ComponentIdentifier::try_new(key) else {
            continue; // an empty key names nothing
        };
        any = any.with_component::<rerun::components::Text>(field, [value.clone()]);
    }
    let mut out = FrameItems::default();
    out.push(
        &EntityPath::properties().join(&EntityPath::from("flowtwin")),
        &any,
        false,
    );
    out.items
}

/// `log`: a warning.
pub(crate) fn warning(items: &mut FrameItems, text: &str) {
    items.push(
        &entity::LOG,
        &TextLog::new(text).with_level(TextLogLevel::WARN),
        false,
    );
}
