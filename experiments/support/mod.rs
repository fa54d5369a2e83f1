//! What the examples share: the experiment settings they read from the environment.

use flowtwin_core::image::path::PathParams;

/// The variable `name` as a number, if set and one.
pub fn env_f64(name: &str) -> Option<f64> {
    std::env::var(name).ok().and_then(|e| e.parse().ok())
}

/// The path's costs from `PATH_LOWER`, `PATH_JUMP`, `PATH_SLOPE`, `PATH_BREAK`, `PATH_GAP`, `PATH_START`
/// (each left as it is when unset).
pub fn path_params_from_env(path: &mut PathParams) {
    let set = |field: &mut f32, name: &str| {
        if let Some(v) = env_f64(name) {
            *field = v as f32;
        }
    };
    set(&mut path.lower_penalty, "PATH_LOWER");
    set(&mut path.jump_per_px, "PATH_JUMP");
    set(&mut path.gap_slope, "PATH_SLOPE");
    set(&mut path.break_cost, "PATH_BREAK");
    set(&mut path.start_cost, "PATH_START");
    if let Some(v) = env_f64("PATH_GAP") {
        path.max_gap = v as usize;
    }
}

/// The value of the environment variable `name` as one of `T`'s names (`--help`'s spellings); `None`
/// when unset. An unknown name ends the experiment with the names it takes.
#[allow(dead_code)] // not every example reads a choice
pub fn env_choice<T: flowtwin_core::choice::Choice>(name: &str) -> Option<T> {
    let value = std::env::var(name).ok()?;
    match flowtwin_core::choice::parse::<T>(&value) {
        Ok(v) => Some(v),
        Err(e) => {
            eprintln!("{name}: {e}");
            std::process::exit(2);
        }
    }
}
