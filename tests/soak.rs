//! The short soak: two simulated minutes (7200 frames at 60 fps, `high-speed` repeating every 28 m)
//! through the real pipeline, keeping the latest 10 m of surface: every frame comes out, no warning,
//! and the peak resident memory of the second minute is within 10 % of the first's. The hour-long run is
//! `cargo bench --bench soak` (its speed is measured there, not here).

#[path = "../benches/support/soak.rs"]
mod soak;

#[path = "support/mod.rs"]
mod support;

/// Resident memory is the process's: the two soaks run one at a time, each after the heap the other
/// freed has gone back to the system, so neither counts the other's.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    let guard = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    flowtwin_pipeline::runtime::release_free_memory();
    guard
}

#[test]
fn two_simulated_minutes_keep_memory_flat_and_lose_no_frame() {
    let _alone = one_at_a_time();
    let opts = soak::SoakOptions {
        minutes: 2,
        workers: 2,
        ..Default::default()
    };
    let report = soak::run(&opts, |s| eprintln!("{s:?}")).expect("runs");
    assert_eq!(report.frames, 7200);
    assert_eq!(report.samples.len(), 2);
    assert_eq!(report.warnings, 0);
    // 6 m/s for 120 s, less the first frame's interval.
    assert!(
        (report.belt_travel_m - 719.9).abs() < 0.01,
        "{}",
        report.belt_travel_m
    );
    // Material all along (the pattern repeats): 45 kg/m beds and heaps, ≈ 15 m³ over 720 m.
    assert!(report.volume_m3 > 5.0, "{} m³", report.volume_m3);
    let (vertices, _, bytes) = report.surface;
    assert!(vertices > 1000, "{vertices} vertices held");
    assert!(bytes < 20_000_000, "{bytes} bytes of surface held");
    let growth = report.rss_growth();
    eprintln!(
        "peak RSS per minute {:?} MB, growth {:+.1} %",
        report.samples.iter().map(|s| s.peak_mb).collect::<Vec<_>>(),
        100.0 * growth
    );
    assert!(
        growth <= 0.10,
        "peak resident memory grew {:.1} %",
        100.0 * growth
    );
}

/// The same two minutes recorded as `run --save` records them: memory stays flat with the file's
/// writer and its footer, and the recording is whole.
#[test]
fn two_recorded_minutes_keep_memory_flat() {
    let _alone = one_at_a_time();
    let dir = tempfile::tempdir().expect("tempdir");
    let rrd = dir.path().join("soak.rrd");
    let opts = soak::SoakOptions {
        minutes: 2,
        workers: 2,
        save: Some(rrd.clone()),
        ..Default::default()
    };
    let report = soak::run(&opts, |s| eprintln!("{s:?}")).expect("runs");
    assert_eq!(report.frames, 7200);
    // Two minutes are a guard, not the hour's ±10 % (`cargo bench --bench soak -- --save`): a leak of
    // the kinds this caught (the writer's queue, a surface without a window) grows by hundreds of MB in
    // two minutes, while the first part's footer and buffers add a few MB to a base of ~80 MB, which
    // is 10 % on a slow, busy machine.
    let (first, last) = (
        report.samples.first().map_or(0.0, |s| s.peak_mb),
        report.samples.last().map_or(0.0, |s| s.peak_mb),
    );
    eprintln!("peak RSS {first:.1} MB in minute 1, {last:.1} MB in minute 2");
    assert!(
        last - first <= 12.0,
        "peak resident memory grew {:.1} MB ({:+.1} %) with the recording",
        last - first,
        100.0 * report.rss_growth()
    );
    let (parts, bytes) = report.recorded.expect("recorded");
    assert_eq!(
        parts,
        std::slice::from_ref(&rrd),
        "two minutes are one part"
    );
    assert!(bytes > 10_000_000, "{bytes} bytes");
    assert!(support::rrd::has_footer(&rrd));
}
