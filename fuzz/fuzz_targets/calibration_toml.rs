//! `calibration.toml`: any text loads or is refused with a reason, never a panic; a calibration that loads
//! writes a file that loads back to the same calibration, and maps pixels without panicking.
#![no_main]

use flowtwin_core::geometry::calibration::Calibration;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(cal) = Calibration::from_toml(text) else {
        return;
    };
    let back = match Calibration::from_toml(&cal.to_toml()) {
        Ok(b) => b,
        Err(e) => panic!("a loaded calibration writes a file that does not load: {e}"),
    };
    assert_eq!(back, cal);
    let roi = cal.roi;
    for (u, v) in [
        (0.0, 0.0),
        (roi.x as f64, roi.y as f64),
        (
            roi.x as f64 + roi.width as f64,
            roi.y as f64 + roi.height as f64,
        ),
        (1e9, -1e9),
    ] {
        if let Some((x, y)) = cal.pixel_to_plane(u, v) {
            let _ = cal.plane_to_pixel(x, y);
        }
    }
});
