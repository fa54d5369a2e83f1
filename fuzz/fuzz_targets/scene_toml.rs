//! The simulator's scene TOML (the preset format): any text parses and validates or is refused naming
//! the field, never a panic; a scene that loads writes back to the same scene, and its camera poses (or is
//! refused).
#![no_main]

use flowtwin_sim::SceneConfig;
use flowtwin_sim::camera::Camera;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(cfg) = SceneConfig::from_toml(text) else {
        return;
    };
    let back = match SceneConfig::from_toml(&cfg.to_toml()) {
        Ok(b) => b,
        Err(e) => panic!("a loaded scene writes a file that does not load: {e}"),
    };
    assert_eq!(back, cfg);
    let _ = cfg.material.z_extent();
    if let Ok(camera) = Camera::new(&cfg.camera) {
        let _ = camera.calibration(cfg.camera.roi);
    }
});
