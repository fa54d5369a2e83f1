//! The simulator's scene against its ground truth: volumes of heaps, beds and scatter, determinism,
//! presets and their validation, `frames.csv` and `truth.json`, the tiled height field over an hour of
//! belt, and the pictures of the README.

use crate::*;

#[test]
fn heap_volume_matches_its_analytic_volume() {
    let mut cfg = bare(80); // 80 frames at 20 mm: 1.58 m of belt
    cfg.material.heaps = vec![HeapConfig {
        z_mm: 700.0,
        mass_kg: 12.0,
        height_mm: 110.0,
        width_mm: 400.0,
        shape_exponent: 1.5,
        ..Default::default()
    }];
    let sim = Simulator::new(&cfg, 9).expect("builds");
    let heap = sim.heaps()[0];
    assert!(
        heap.z + heap.c < sim.z_mm(79),
        "the heap lies inside the scanned range"
    );
    let analytic = 12.0 / 1600.0 * 1e9; // mass / bulk density, mm³
    assert!((heap.volume() - analytic).abs() < 1e-6 * analytic);
    let truth = sim.true_volume_between(0.0, sim.z_mm(79));
    assert!(
        (truth - analytic).abs() < 0.005 * analytic,
        "truth {truth} vs analytic {analytic}"
    );
    // Over half the heap: half the volume (symmetry), and nothing before it.
    let half = sim.true_volume_between(0.0, heap.z);
    assert!((half - analytic / 2.0).abs() < 0.005 * analytic, "{half}");
    assert!(sim.true_volume_between(0.0, heap.z - heap.c - 2.0).abs() < 1.0);
    // The per-frame cross-sections integrate to the same volume.
    let mut acc = 0.0;
    for k in 1..sim.frame_count() {
        let a0 = sim.truth_profile(k - 1).area_mm2();
        let a1 = sim.truth_profile(k).area_mm2();
        acc += 0.5 * (a0 + a1) * (sim.z_mm(k) - sim.z_mm(k - 1));
    }
    assert!((acc - truth).abs() < 0.02 * truth, "{acc} vs {truth}");
}

#[test]
fn scattered_particles_volume_matches_the_half_ellipsoids_placed() {
    let mut cfg = bare(60);
    cfg.material.scatter = vec![ScatterConfig {
        start_mm: 100.0,
        length_mm: 600.0,
        width_mm: 600.0,
        spacing_mm: 25.0,
        fill: 0.6,
        ..Default::default()
    }];
    let sim = Simulator::new(&cfg, 4).expect("builds");
    let n = sim.particles().len();
    assert!(n > 200, "{n} particles");
    let analytic: f64 = sim.particles().iter().map(|p| p.half_volume()).sum();
    let truth = sim.true_volume_between(0.0, sim.z_mm(59));
    assert!(
        (truth - analytic).abs() < 0.02 * analytic,
        "truth {truth} vs analytic {analytic} over {n} particles"
    );
    // Particles are 10-20 mm and never overlap (one per lattice cell).
    for p in sim.particles() {
        assert!(p.a.max(p.b) <= 10.0 && p.a.min(p.b) >= 0.5 * 10.0 * 0.85);
    }
}

#[test]
fn bed_volume_matches_its_load() {
    let mut cfg = bare(150); // 2.98 m
    cfg.material.beds = vec![BedConfig {
        start_mm: 200.0,
        length_mm: 2000.0,
        load_kg_m: 40.0,
        width_fraction: 0.7,
        load_variation: 0.0,
        taper_mm: 300.0,
        ..Default::default()
    }];
    let sim = Simulator::new(&cfg, 2).expect("builds");
    // 40 kg/m / 1600 kg/m³ = 25 000 mm² of cross-section; smoothstep tapers cost half their length.
    let analytic = 40.0 / 1600.0 * 1e6 * (2000.0 - 300.0);
    let truth = sim.true_volume_between(0.0, sim.z_mm(149));
    assert!(
        (truth - analytic).abs() < 0.01 * analytic,
        "truth {truth} vs analytic {analytic}"
    );
    let mid = sim.truth_profile(60); // z = 1180 mm, in the full-load part
    assert!(
        (mid.area_mm2() - 25_000.0).abs() < 250.0,
        "{}",
        mid.area_mm2()
    );
}

#[test]
fn same_seed_same_bytes_different_seed_different_bytes() {
    let mut cfg = SceneConfig::preset("harsh").expect("preset");
    cfg.frames = 4;
    let a = tempfile::tempdir().expect("tempdir");
    let b = tempfile::tempdir().expect("tempdir");
    let c = tempfile::tempdir().expect("tempdir");
    write_sequence(
        &Simulator::new(&cfg, 11).expect("builds"),
        a.path(),
        ImageFormat::Png,
        |_| {},
    )
    .expect("writes");
    write_sequence(
        &Simulator::new(&cfg, 11).expect("builds"),
        b.path(),
        ImageFormat::Png,
        |_| {},
    )
    .expect("writes");
    write_sequence(
        &Simulator::new(&cfg, 12).expect("builds"),
        c.path(),
        ImageFormat::Png,
        |_| {},
    )
    .expect("writes");
    let mut names: Vec<_> = std::fs::read_dir(a.path())
        .expect("lists")
        .map(|e| e.expect("entry").file_name())
        .collect();
    names.sort();
    assert_eq!(names.len(), 4 + 4, "{names:?}");
    let mut differing = 0;
    for name in &names {
        let fa = std::fs::read(a.path().join(name)).expect("reads");
        let fb = std::fs::read(b.path().join(name)).expect("reads");
        let fc = std::fs::read(c.path().join(name)).expect("reads");
        assert_eq!(fa, fb, "{name:?} differs between runs with the same seed");
        if fa != fc {
            differing += 1;
        }
    }
    // Every image and the truth differ with another seed (the calibration does not).
    assert!(
        differing >= 5,
        "only {differing} files differ with another seed"
    );
}

#[test]
fn frames_csv_gives_back_the_truth_z() {
    let mut cfg = SceneConfig::preset("harsh").expect("preset");
    cfg.frames = 300; // through the stop and the restart
    let sim = Simulator::new(&cfg, 8).expect("builds");
    let dir = tempfile::tempdir().expect("tempdir");
    // Write only the frame list (cheap) through the crate's writer, then read it back.
    let records: Vec<_> = (0..sim.frame_count())
        .map(|k| flowtwin_io::frames::FrameRecord {
            file: format!("frame_{k:05}.png").into(),
            timestamp_s: sim.timestamp_s(k),
            belt_speed_m_s: sim.belt_speed_m_s(k),
        })
        .collect();
    flowtwin_io::frames::write_frame_list(dir.path(), &records).expect("writes");
    let list = flowtwin_io::frames::read_frame_list(dir.path()).expect("reads");
    let mut z = 0.0;
    let mut stopped = 0;
    for (k, r) in list.records.iter().enumerate() {
        if k > 0 {
            z += r.belt_speed_m_s * 1000.0 * (r.timestamp_s - list.records[k - 1].timestamp_s);
            assert!(r.timestamp_s > list.records[k - 1].timestamp_s);
        }
        if r.belt_speed_m_s == 0.0 {
            stopped += 1;
        }
        assert!(
            (z - sim.z_mm(k)).abs() < 1e-6,
            "frame {k}: {z} vs {}",
            sim.z_mm(k)
        );
    }
    assert!(
        stopped > 30,
        "the harsh preset stops the belt ({stopped} frames)"
    );
}

#[test]
fn every_preset_loads_and_builds() {
    for name in preset_names() {
        let mut cfg = SceneConfig::preset(name).expect("loads");
        assert_eq!(cfg.name, name);
        cfg.frames = cfg.frames.min(30);
        let sim = Simulator::new(&cfg, 1).expect("builds");
        assert_eq!(sim.frame(0).roi_image.width(), 850);
        assert_eq!(sim.full_frame(0).expect("renders").height(), 720);
    }
    let low = SceneConfig::preset("low-speed").expect("loads");
    let sim = Simulator::new(&low, 1).expect("builds");
    assert!((sim.z_mm(1) - 20.0).abs() < 0.01, "20 mm between frames");
    let high = SceneConfig::preset("high-speed").expect("loads");
    let high = SceneConfig { frames: 3, ..high };
    let sim = Simulator::new(&high, 1).expect("builds");
    assert!((sim.z_mm(1) - 100.0).abs() < 0.01, "100 mm between frames");
}

#[test]
fn unknown_preset_lists_the_known_ones() {
    let err = SceneConfig::preset("fast").unwrap_err().to_string();
    for name in ["low-speed", "high-speed", "empty-belt", "harsh"] {
        assert!(err.contains(name), "{err}");
    }
}

#[test]
fn invalid_values_are_errors_naming_the_field() {
    type Breaker = Box<dyn Fn(&mut SceneConfig)>;
    let cases: Vec<(Breaker, &str)> = vec![
        (Box::new(|c| c.motion.speed_m_s = -1.0), "motion.speed_m_s"),
        (Box::new(|c| c.frames = 0), "frames"),
        (
            Box::new(|c| {
                c.camera.roi = Roi {
                    x: 600,
                    y: 300,
                    width: 850,
                    height: 500,
                }
            }),
            "camera.roi",
        ),
        (Box::new(|c| c.belt.width_mm = 0.0), "belt.width_mm"),
        (Box::new(|c| c.laser.sigma_px = f64::NAN), "laser.sigma_px"),
    ];
    for (break_it, field) in cases {
        let mut cfg = bare(3);
        break_it(&mut cfg);
        let err = Simulator::new(&cfg, 1).unwrap_err();
        assert!(matches!(err, SimError::Invalid { .. }), "{err}");
        assert!(err.to_string().contains(field), "{err} should name {field}");
    }
    let err = SceneConfig::from_toml("frames = 3\n[motion]\nsped_m_s = 1.0\n").unwrap_err();
    assert!(err.to_string().contains("sped_m_s"), "{err}");
}

#[test]
fn clean_presets_binarise_cleanly_at_threshold_60() {
    for name in ["low-speed", "high-speed", "empty-belt"] {
        let cfg = SceneConfig::preset(name).expect("loads");
        let cfg = SceneConfig { frames: 40, ..cfg };
        let sim = Simulator::new(&cfg, 6).expect("builds");
        for k in [0, 39] {
            let img = rgb(&sim.frame(k).roi_image).clone();
            let truth = sim.truth_profile(k);
            let roi = sim.calibration().roi;
            // Expected line row per ROI column.
            let mut line_v = vec![None::<f64>; roi.width as usize];
            for i in 0..truth.len() {
                if !truth.visible[i] {
                    continue;
                }
                if let Some((u, v)) = sim.project_plane(truth.x_mm(i), truth.y_mm[i]) {
                    let c = u.round() as i64 - roi.x as i64;
                    if (0..roi.width as i64).contains(&c) {
                        line_v[c as usize] = Some(v - roi.y as f64);
                    }
                }
            }
            let (mut far_bright, mut far_total, mut core_cols, mut core_ok) = (0, 0, 0, 0);
            let mut thickness = Vec::new();
            for c in 0..roi.width {
                let col_line = line_v[c as usize];
                let mut col_max = 0u8;
                let mut above_threshold = 0;
                for r in 0..roi.height {
                    let g = gray(&img.get_pixel(c, r).0);
                    match col_line {
                        Some(v) if (r as f64 - v).abs() < 12.0 => {
                            col_max = col_max.max(g);
                            above_threshold += usize::from(g > 60);
                        }
                        _ => {
                            far_total += 1;
                            if g > 60 {
                                far_bright += 1;
                            }
                        }
                    }
                }
                if col_line.is_some() {
                    thickness.push(above_threshold);
                    core_cols += 1;
                    if col_max > 150 {
                        core_ok += 1;
                    }
                }
            }
            assert!(core_cols > 500, "{name} {k}: {core_cols}");
            thickness.sort_unstable();
            let median = thickness[thickness.len() / 2];
            assert!(
                (4..=8).contains(&median),
                "{name} {k}: binarised stripe {median} px thick"
            );
            assert!(
                core_ok as f64 > 0.98 * core_cols as f64,
                "{name} {k}: stripe core above 150 in {core_ok}/{core_cols} columns"
            );
            // Only salt pixels (removed by the 3x3 median) are bright away from the line.
            assert!(
                (far_bright as f64) < 0.001 * far_total as f64,
                "{name} {k}: {far_bright} bright background pixels"
            );
        }
    }
}

#[test]
fn empty_belt_truth_is_the_belt() {
    let sim = Simulator::from_preset("empty-belt", 1).expect("builds");
    assert_eq!(sim.total_volume_mm3(), 0.0);
    let p = sim.truth_profile(10);
    assert!(p.y_mm.iter().all(|&y| y == 0.0));
    assert!(p.visible.iter().all(|&v| v));
    assert_eq!(p.len(), 801);
}

/// Regenerates the README pictures (`cargo test --test simulator -- --ignored readme_pictures`).
#[test]
#[ignore = "writes assets/readme/; run by hand after changing the renderer"]
fn readme_pictures() {
    let sim = Simulator::from_preset("low-speed", 1).expect("builds");
    let k = 60;
    let frame = sim.frame(k);
    let img = rgb(&frame.roi_image);
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/readme");
    std::fs::create_dir_all(&dir).expect("mkdir");
    // The lower rows of the ROI hold the line; the rows above are only dark noise.
    let crop = ::image::imageops::crop_imm(img, 0, 330, img.width(), 170).to_image();
    crop.save(dir.join("sim_frame.png")).expect("saves");
    flowtwin_sim::output::truth_picture(&sim, k, 700.0, 300.0)
        .save(dir.join("sim_truth.png"))
        .expect("saves");
    for name in ["sim_frame.png", "sim_truth.png"] {
        let len = std::fs::metadata(dir.join(name)).expect("exists").len();
        assert!(len < 300_000, "{name} is {len} bytes");
    }
}

#[test]
fn the_owning_frame_source_yields_every_frame_in_order() {
    let sim = Simulator::new(&bare(5), 2).expect("builds");
    let expected: Vec<_> = sim.iter().collect();
    let frames = sim.into_frames();
    assert_eq!(frames.len(), 5);
    let handle = std::thread::spawn(move || frames.collect::<Vec<_>>());
    let got = handle.join().expect("thread");
    assert_eq!(got, expected);
    assert_eq!(got[4].index, 4);
    assert!((got[4].z_mm - 80.0).abs() < 0.01);
}

#[test]
fn truth_json_describes_every_frame() {
    let mut cfg = SceneConfig::preset("low-speed").expect("preset");
    cfg.frames = 3;
    let sim = Simulator::new(&cfg, 1).expect("builds");
    let dir = tempfile::tempdir().expect("tempdir");
    write_sequence(&sim, dir.path(), ImageFormat::Pgm, |_| {}).expect("writes");
    let text = std::fs::read_to_string(dir.path().join("truth.json")).expect("reads");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    assert_eq!(v["format"], "flowtwin-sim-truth/1");
    let count = v["x_mm"]["count"].as_u64().expect("count") as usize;
    assert_eq!(count, 801);
    assert_eq!(v["belt_y_mm"].as_array().expect("array").len(), count);
    let frames = v["frame_list"].as_array().expect("frames");
    assert_eq!(frames.len(), 3);
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(f["file"], format!("frame_{k:05}.pgm"));
        assert!((f["z_mm"].as_f64().expect("z") - sim.z_mm(k)).abs() < 1e-3);
        assert_eq!(f["y_mm"].as_array().expect("y").len(), count);
        assert_eq!(f["visible"].as_str().expect("mask").len(), count);
        let p = sim.truth_profile(k);
        let y100 = f["y_mm"][100].as_f64().expect("y");
        assert!((y100 - p.y_mm[100]).abs() <= 0.0005 + 1e-9);
    }
    let total = v["total_volume_mm3"].as_f64().expect("volume");
    assert!((total - sim.total_volume_mm3()).abs() < 0.01);
    // The images are the gray frames the list names, full size.
    let list = flowtwin_io::frames::read_frame_list(dir.path()).expect("reads");
    let img = flowtwin_io::frames::load_frame(&list.path_of(&list.records[2])).expect("loads");
    assert!(matches!(img, Frame::Gray(_)));
    assert_eq!((img.width(), img.height()), (1280, 720));
}

#[test]
fn an_hour_at_6_m_s_builds_and_renders_in_bounded_memory() {
    // 216 000 frames, 21.6 km of belt: a whole-scene grid would need 19 G cells.
    let sim = Simulator::new(&hour_long(216_000), 3).expect("builds");
    let last = sim.frame_count() - 1;
    assert!(
        (sim.z_mm(last) - 21_599_900.0).abs() < 1.0,
        "{}",
        sim.z_mm(last)
    );
    // Frames near the end carry material (the pattern repeats) and render like the first ones.
    let loaded = (215_000..216_000)
        .step_by(50)
        .filter(|&k| sim.truth_profile(k).area_mm2() > 1000.0)
        .count();
    assert!(loaded > 5, "{loaded} of 20 late frames loaded");
    for k in [0, 100_000, last] {
        assert_eq!(sim.frame(k).roi_image.width(), 850);
    }
    assert!(
        sim.cached_tiles() <= flowtwin_sim::TILE_CACHE,
        "{} tiles held",
        sim.cached_tiles()
    );
}

#[test]
fn repetitions_keep_the_pattern_with_particles_of_their_own() {
    let period = 28_000.0;
    let once = SceneConfig {
        frames: 600,
        ..SceneConfig::preset("high-speed").expect("preset")
    };
    let mut rep = once.clone();
    rep.material.repeat_mm = period;
    let a = Simulator::new(&once, 5).expect("builds");
    let b = Simulator::new(&rep, 5).expect("builds");
    // The first repetition is the scene itself, up to where the second one's material begins.
    for i in 0..4000 {
        let (x, z) = (-390.0 + (i % 79) as f64 * 10.1, i as f64 * 7.0);
        assert_eq!(
            a.height_at(x, z).to_bits(),
            b.height_at(x, z).to_bits(),
            "({x}, {z})"
        );
    }
    // The second repetition: material where the first had it, other particles, the same load.
    let (mut same, mut total) = (0, 0);
    for i in 0..4000 {
        let (x, z) = (-200.0 + (i % 41) as f64 * 10.0, 2000.0 + i as f64 * 3.0);
        let (h0, h1) = (b.height_at(x, z), b.height_at(x, z + period));
        assert!(
            (h0 > 1.0) == (h1 > 1.0) || (h0 - h1).abs() < 40.0,
            "({x}, {z})"
        );
        total += 1;
        same += usize::from(h0 == h1);
    }
    assert!(
        same * 10 < total,
        "{same} of {total} heights repeat exactly"
    );
    let v0 = b.true_volume_between(0.0, period);
    let v1 = b.true_volume_between(period, 2.0 * period);
    assert!(v0 > 1e8 && (v1 - v0).abs() < 0.03 * v0, "{v0} vs {v1}");
    // Nothing but the pattern's own material: the first repetition holds what the scene placed once.
    let once_total = a.true_volume_between(0.0, period);
    assert!(
        (v0 - once_total).abs() < 1e-6 * once_total,
        "{v0} vs {once_total}"
    );
}

#[test]
fn tiles_built_again_are_the_same_to_the_bit() {
    let sim = Simulator::new(&hour_long(30_000), 9).expect("builds");
    let points: Vec<(f64, f64)> = (0..3000)
        .map(|i| (-300.0 + (i % 61) as f64 * 10.0, 500.0 + i as f64 * 1.7))
        .collect();
    let first: Vec<u64> = points
        .iter()
        .map(|&(x, z)| sim.height_at(x, z).to_bits())
        .collect();
    let img = sim.frame(40).roi_image;
    // Read far away (more than the cache holds), then come back.
    for k in (10_000..30_000).step_by(500) {
        let _ = sim.truth_profile(k);
    }
    let again: Vec<u64> = points
        .iter()
        .map(|&(x, z)| sim.height_at(x, z).to_bits())
        .collect();
    assert_eq!(first, again);
    assert_eq!(sim.frame(40).roi_image, img);
    // A fresh simulator rendering in another order gives the same bytes.
    let other = Simulator::new(&hour_long(30_000), 9).expect("builds");
    let late = other.frame(29_000).roi_image;
    assert_eq!(other.frame(40).roi_image, img);
    assert_eq!(sim.frame(29_000).roi_image, late);
}

#[test]
fn a_heap_across_tile_boundaries_is_rasterised_exactly() {
    // A smooth heap 2.7 m long (tiles are 1024 rows of 1 mm): every node is the analytic surface.
    let mut cfg = bare(200).noise_free();
    let (mass, a, h, p) = (60.0, 200.0, 110.0, 1.5);
    cfg.material.heaps = vec![HeapConfig {
        z_mm: 2000.0,
        mass_kg: mass,
        height_mm: h,
        width_mm: 2.0 * a,
        shape_exponent: p,
        ..Default::default()
    }];
    let sim = Simulator::new(&cfg, 1).expect("builds");
    let heap = sim.heaps()[0];
    assert!(heap.c > 1300.0, "{}", heap.c);
    let mut checked = 0;
    for zi in (600..3400).step_by(1) {
        for xi in (-190..=190).step_by(19) {
            let (x, z) = (xi as f64, zi as f64);
            let q = ((x - heap.x) / a).powi(2) + ((z - heap.z) / heap.c).powi(2);
            let truth = if q < 1.0 { h * (1.0 - q).powf(p) } else { 0.0 };
            let got = sim.height_at(x, z);
            assert!(
                (got - truth).abs() <= 0.0051,
                "({x}, {z}): {got} vs {truth}"
            );
            checked += 1;
        }
    }
    assert!(checked > 50_000);
    let analytic = mass / 1600.0 * 1e9;
    let truth = sim.true_volume_between(0.0, sim.z_mm(199));
    assert!(
        (truth - analytic).abs() < 0.002 * analytic,
        "{truth} vs {analytic}"
    );
}

#[test]
fn a_repeat_shorter_than_the_pattern_allows_is_refused() {
    let mut cfg = SceneConfig::preset("high-speed").expect("preset");
    cfg.material.repeat_mm = 50.0;
    let err = Simulator::new(&cfg, 1).unwrap_err().to_string();
    assert!(err.contains("material.repeat_mm"), "{err}");
    cfg.material.repeat_mm = 1000.0; // the 27 m pattern would overlap itself 27 times
    let err = Simulator::new(&cfg, 1).unwrap_err().to_string();
    assert!(err.contains("material.repeat_mm"), "{err}");
    cfg.frames = 20_000_000;
    cfg.material.repeat_mm = 0.0;
    let err = Simulator::new(&cfg, 1).unwrap_err().to_string();
    assert!(err.contains("frames"), "{err}");
}
