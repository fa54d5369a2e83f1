//! `belt.toml` (the empty belt's profile): any text loads or is refused, never a panic; a profile that
//! loads round-trips through its file, and cross-sections above it are never negative.
#![no_main]

use flowtwin_core::geometry::cloud::PlanePoint;
use flowtwin_core::geometry::measure::{BeltProfile, cross_section};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(belt) = BeltProfile::from_toml(text) else {
        return;
    };
    let back = match BeltProfile::from_toml(&belt.to_toml()) {
        Ok(b) => b,
        Err(e) => panic!("a loaded belt profile writes a file that does not load: {e}"),
    };
    assert_eq!(back, belt);
    // A load 10 mm above the belt at its own points, and one below it.
    for dy in [10.0, -10.0] {
        let profile: Vec<PlanePoint> = belt
            .points()
            .iter()
            .map(|p| PlanePoint::new(p.x, p.y + dy))
            .collect();
        let s = cross_section(&profile, &belt);
        assert!(!(s.area_mm2 < 0.0), "negative cross-section {}", s.area_mm2);
    }
    let _ = belt.y_at(0.0);
    let _ = belt.y_at(f64::MAX);
});
