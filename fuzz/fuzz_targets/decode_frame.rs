//! An image file's bytes (PNG, JPEG, BMP, PGM/PPM, or garbage) → `decode_frame` → the image stage on the
//! whole frame: a clear error or features, never a panic.
#![no_main]

use std::path::Path;

use flowtwin_core::image::preprocess::RoiView;
use flowtwin_core::image::stage::{self, ImageParams};
use flowtwin_io::frames::decode_frame;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match decode_frame(Path::new("frame_00000.png"), data) {
        Ok(frame) => {
            if u64::from(frame.width()) * u64::from(frame.height()) > 4_000_000 {
                return;
            }
            let Ok(view) = RoiView::full(&frame) else {
                return;
            };
            let _ = stage::detect(&view, &ImageParams::default());
        }
        Err(e) => assert!(e.to_string().contains("frame_00000.png"), "{e}"),
    }
});
