//! Simulator speed: one 850×500 RGB ROI frame rendered in memory (profile with occlusion, background,
//! stripe), cycling through the scene's frames. Goal: ≤ 1 ms per frame (≥ 1000 frames/s) on one core.
//!
//! `cargo bench --bench simulator`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use flowtwin_sim::{SceneConfig, Simulator};

fn render(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim_roi_frame");
    for preset in ["low-speed", "high-speed", "harsh", "empty-belt"] {
        let cfg = match SceneConfig::preset(preset) {
            Ok(cfg) => cfg,
            Err(e) => panic!("{e}"),
        };
        let sim = match Simulator::new(&cfg, 1) {
            Ok(sim) => sim,
            Err(e) => panic!("{e}"),
        };
        let n = sim.frame_count();
        let mut buf = Vec::new();
        let mut k = 0;
        group.bench_function(preset, |b| {
            b.iter(|| {
                k = (k + 1) % n;
                sim.render_roi_into(black_box(k), &mut buf)
                    .expect("in range");
                black_box(&buf);
            })
        });
    }
    group.finish();
    let sim = match Simulator::from_preset("low-speed", 1) {
        Ok(sim) => sim,
        Err(e) => panic!("{e}"),
    };
    let mut k = 0;
    c.bench_function("sim_truth_profile/low-speed", |b| {
        b.iter(|| {
            k = (k + 1) % sim.frame_count();
            black_box(sim.truth_profile(black_box(k)))
        })
    });
    c.bench_function("sim_build/low-speed", |b| {
        b.iter(|| Simulator::from_preset(black_box("low-speed"), 1).map(|s| s.frame_count()))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = render
}
criterion_main!(benches);
