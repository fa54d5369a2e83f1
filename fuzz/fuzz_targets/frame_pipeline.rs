//! The per-frame pipeline on arbitrary frames: bytes → a gray or RGB frame of some size (noise, or a
//! laser-like line of some thickness whose rows follow the bytes) → the image stage (any method and
//! threshold, any ROI inside the frame) → the geometry stage (projection, reconstruction, mesh strip,
//! cross-section, flow) over three frames with arbitrary finite timestamps and speeds. Never a panic;
//! feature points stay in the ROI's columns, and in its rows too for the pixel methods.
#![no_main]

use std::sync::OnceLock;

use flowtwin_core::choice::Choice;
use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::preprocess::RoiView;
use flowtwin_core::image::stage::{self, CentreLine, ImageParams, LineChoice, Method};
use flowtwin_core::frame::{Frame, Roi};
use flowtwin_pipeline::{Detection, GeometryStage, PipelineConfig};
use flowtwin_sim::CameraConfig;
use flowtwin_sim::camera::Camera;
use libfuzzer_sys::fuzz_target;

/// The simulated camera's calibration over the paper's ROI: a realistic homography.
fn base() -> &'static Calibration {
    static CAL: OnceLock<Calibration> = OnceLock::new();
    CAL.get_or_init(|| {
        let cfg = CameraConfig::default();
        let cam = Camera::new(&cfg).expect("the default camera");
        cam.calibration(cfg.roi).expect("its calibration")
    })
}

struct Bytes<'a>(&'a [u8], usize);

impl Bytes<'_> {
    fn u8(&mut self) -> u8 {
        let b = self.0.get(self.1).copied().unwrap_or(0);
        self.1 += 1;
        b
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }
    /// Any finite f64 the bytes spell (as f32, so small inputs reach huge and tiny values).
    fn finite(&mut self) -> f64 {
        let v = f32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()]);
        if v.is_finite() { f64::from(v) } else { 0.0 }
    }
}

fn frame(w: u32, h: u32, gray: bool, line: Option<(u32, u8)>, body: &[u8], shift: usize) -> Frame {
    let px = |x: u32, y: u32| -> u8 {
        match line {
            Some((thick, level)) => {
                let k = (x as usize + shift) % body.len().max(1);
                let row = body.get(k).map_or(h / 2, |&b| u32::from(b) * h / 256);
                if y >= row && y < row + thick {
                    level
                } else {
                    12
                }
            }
            None => body
                .get((y as usize * w as usize + x as usize + shift) % body.len().max(1))
                .copied()
                .unwrap_or(0),
        }
    };
    if gray {
        Frame::Gray(::image::GrayImage::from_fn(w, h, |x, y| {
            ::image::Luma([px(x, y)])
        }))
    } else {
        Frame::Rgb(::image::RgbImage::from_fn(w, h, |x, y| {
            let v = px(x, y);
            ::image::Rgb([v / 3, v, v / 3])
        }))
    }
}

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes(data, 0);
    let w = 3 + u32::from(b.u16() % 900);
    let h = 3 + u32::from(b.u16() % 530);
    let flags = b.u8();
    let gray = flags & 1 == 1;
    let method = Method::ALL[usize::from(flags >> 1) % Method::ALL.len()];
    let line = (flags & 0x80 != 0).then(|| (1 + u32::from(b.u8() % 12), b.u8()));
    let threshold = b.u8();
    let rx = u32::from(b.u16()) % w;
    let ry = u32::from(b.u16()) % h;
    let roi = Roi {
        x: rx,
        y: ry,
        width: 1 + u32::from(b.u16()) % (w - rx),
        height: 1 + u32::from(b.u16()) % (h - ry),
    };
    let mut hm = base().image_to_plane;
    if flags & 0x40 != 0 {
        // A perspective term from the bytes: points can map to infinity or behind the plane.
        hm[(2, 0)] += b.finite() * 1e-6;
        hm[(2, 1)] += b.finite() * 1e-6;
    }
    let Ok(calibration) = Calibration::new(hm, roi, None) else {
        return;
    };
    let mut image = ImageParams {
        method,
        ..ImageParams::default()
    };
    image.preprocess.threshold = threshold;
    // Which centre line and whether small pieces are removed: from another byte.
    let extra = b.u8();
    image.centre_line =
        [CentreLine::Gray, CentreLine::Run, CentreLine::Skeleton][usize::from(extra % 3)];
    image.min_component_px = usize::from(extra >> 2) % 16;
    // The continuity test's piece length and offset: from one more byte (0 turns it off).
    let continuity = b.u8();
    image.continuity.max_piece_px = usize::from(continuity % 32);
    image.continuity.max_offset_px = u16::from(continuity >> 5) * 5;
    // The line choice and the path's gap window: from one more byte.
    let choice = b.u8();
    image.line_choice = if choice & 1 == 1 {
        LineChoice::Path
    } else {
        LineChoice::Topmost
    };
    image.path.max_gap = usize::from(choice >> 1);
    let mut geometry = GeometryParams::default();
    geometry.surface.keep_mm = (flags & 0x20 != 0).then_some(500.0);
    let config = PipelineConfig {
        image,
        geometry,
        calibration,
        belt: BeltProfile::flat(0.0, -400.0, 400.0).ok(),
        bulk_density_kg_m3: Some(1600.0),
        image_every: 0,
        keep_skeleton: false,
        workers: 1,
        limit: None,
        realtime: false,
    };
    let times: Vec<(f64, f64)> = (0..3).map(|_| (b.finite(), b.finite())).collect();
    let body = &data[b.1.min(data.len())..];
    let mut stage_g = GeometryStage::new(&config, times[0].0);
    for (k, &(t, v)) in times.iter().enumerate() {
        let f = frame(w, h, gray, line, body, 7 * k);
        let view = match RoiView::new(&f, roi) {
            Ok(view) => view,
            Err(e) => panic!("an ROI inside the frame is refused: {e}"),
        };
        let detected = stage::detect(&view, &config.image);
        // Pixel methods keep skeleton pixels; the fitted ones (`simplify`, `subpixel`) place vertex
        // heights by least squares, which may lie a fraction of a pixel beyond the ROI's edge rows.
        let fitted = matches!(method, Method::Simplify | Method::Subpixel);
        let (rw, rh) = (roi.width as f32, roi.height as f32);
        for p in &detected.features {
            assert!(
                p.u >= 0.0 && p.u < rw && p.v.is_finite(),
                "feature {p:?} outside the {roi} ROI"
            );
            if fitted {
                assert!(
                    p.v > -rh && p.v < 2.0 * rh,
                    "feature {p:?} far off the {roi} ROI"
                );
            } else {
                assert!(
                    p.v >= 0.0 && p.v < rh,
                    "feature {p:?} outside the {roi} ROI"
                );
            }
        }
        let out = stage_g.process(&config, Detection::new(k, t, v, detected));
        assert!(out.profile.len() <= out.features_px.len());
    }
});
