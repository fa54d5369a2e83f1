//! An endless simulated conveyor (`serve`'s `sim:` source) across 20 chunks of scene: it holds two
//! chunks at most and its peak resident memory stays within 25 % of the early chunks'. In a test
//! binary of its own: resident memory is the process's, and another test's freed heap would count.
//! The bound is wide because the allocator keeps freed chunks' pages: the same build read +8 % to +18 %
//! from run to run, while an hour of frames stays within 2.4 % (docs/benchmarks.md). A chunk that is
//! never freed would add one scene (≈ 15 MB, over 20 % of the early peak) per chunk.

#[path = "../benches/support/soak.rs"]
mod soak;

#[test]
fn an_endless_simulated_conveyor_keeps_memory_flat_across_its_chunks() {
    use flowtwin_core::geometry::reconstruct::GeometryParams;
    use flowtwin_core::image::stage::ImageParams;
    use flowtwin_pipeline::{Flow, PipelineConfig};
    use flowtwin_sim::SceneConfig;
    use flowtwin_sim::endless::EndlessSim;

    // 20 chunks of 10 s (600 frames) each, as `serve`'s `sim:` source has them every 10 minutes.
    let (chunk, chunks) = (600usize, 20usize);
    let cfg = SceneConfig::preset("high-speed").expect("preset");
    let sim = EndlessSim::with_chunk(&cfg, 9, chunk).expect("scene");
    let mut geometry = GeometryParams::default();
    geometry.surface.keep_mm = Some(10_000.0);
    let mut config =
        PipelineConfig::new(ImageParams::default(), geometry, sim.calibration().clone());
    config.workers = 2;
    config.limit = Some(chunk * chunks);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let mut peaks = vec![0.0f64; chunks];
    let mut held = 0;
    let mut seen = 0usize;
    let (summary, _) = flowtwin_pipeline::run(&sim, &config, &stop, |out| {
        seen += 1;
        if seen.is_multiple_of(30) {
            let c = out.index as usize / chunk;
            peaks[c] = peaks[c].max(soak::rss_mb());
            held = held.max(sim.chunks_held());
        }
        Flow::Continue
    })
    .expect("runs");
    assert_eq!(summary.frames, chunk * chunks);
    assert!(held <= 2, "{held} chunks held at once");
    let early = peaks[2..5].iter().copied().fold(0.0, f64::max);
    let late = peaks[chunks - 3..].iter().copied().fold(0.0, f64::max);
    eprintln!("peak RSS per chunk {peaks:?} MB");
    assert!(
        late <= early * 1.25,
        "peak resident memory grew {:.1} % from chunks 3–5 to the last three",
        100.0 * (late / early - 1.0)
    );
}
