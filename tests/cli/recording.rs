//! The Rerun recording: record simulated and synthetic frames to a `.rrd`, decode it with rerun's own
//! decoder and check the entities, the `frame` timeline and the mesh triangles.

use std::collections::{BTreeMap, BTreeSet};
use std::io::BufReader;
use std::path::Path;

use crate::support::sim_frames::SimDriver;
use flowtwin_core::geometry::cloud::PlanePoint;
use flowtwin_core::geometry::mesh::MeshChunk;
use flowtwin_core::image::features::PixelPoint;
use flowtwin_core::image::prune::Skeleton;
use flowtwin_pipeline::FrameOutput;
use flowtwin_viz::{Layer, Layers, Recorder, RecorderOptions, SceneInfo};
use rerun::StoreKind;
use rerun::archetypes::Mesh3D;
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

/// What a decoded recording holds (recording store only, blueprint left out).
#[derive(Debug, Default)]
struct Decoded {
    application_ids: BTreeSet<String>,
    entities: BTreeSet<String>,
    static_entities: BTreeSet<String>,
    frames: BTreeSet<i64>,
    capture_times_ns: BTreeSet<i64>,
    timelines: BTreeSet<String>,
    /// Triangles per `world/belt/mesh/*` entity (under a prefix or not).
    mesh_triangles: BTreeMap<String, u64>,
    /// Rows logged per entity on the timelines (static rows, e.g. a series' name, not counted).
    rows: BTreeMap<String, usize>,
    /// Mesh chunks that carry vertex normals.
    mesh_with_normals: usize,
    /// The recording's properties (`__properties/…` entities).
    properties: BTreeSet<String>,
    blueprint_msgs: usize,
    /// Blueprint entities (view properties among them).
    blueprint_entities: BTreeSet<String>,
}

fn decode(path: &Path) -> Decoded {
    let file = std::fs::File::open(path).expect("open rrd");
    let decoder = DecoderApp::decode_eager(BufReader::new(file)).expect("an rrd");
    let tri = Mesh3D::descriptor_triangle_indices().component;
    let normals = Mesh3D::descriptor_vertex_normals().component;
    let mut d = Decoded::default();
    for msg in decoder {
        let msg = msg.expect("decodable message");
        match &msg {
            LogMsg::SetStoreInfo(info) => {
                if info.info.store_id.kind() == StoreKind::Recording {
                    d.application_ids
                        .insert(info.info.application_id().to_string());
                }
            }
            LogMsg::ArrowMsg(store, arrow) => {
                let chunk = Chunk::from_arrow_msg(arrow).expect("a chunk");
                if store.kind() != StoreKind::Recording {
                    d.blueprint_msgs += 1;
                    d.blueprint_entities.insert(chunk.entity_path().to_string());
                    continue;
                }
                let entity = chunk.entity_path().to_string();
                let entity = entity.trim_start_matches('/').to_owned();
                if entity.starts_with("__") {
                    d.properties.insert(entity);
                    continue; // recording properties
                }
                if chunk.is_static() {
                    d.static_entities.insert(entity.clone());
                } else {
                    *d.rows.entry(entity.clone()).or_default() += chunk.num_rows();
                }
                for (name, col) in chunk.timelines() {
                    d.timelines.insert(name.to_string());
                    if name.as_str() == "frame" {
                        d.frames.extend(col.times_raw().iter().copied());
                    }
                    if name.as_str() == "capture_time" {
                        d.capture_times_ns.extend(col.times_raw().iter().copied());
                    }
                }
                if entity.contains("world/belt/mesh/")
                    && let Some(list) = chunk.components().get_array(tri)
                {
                    let o = list.value_offsets();
                    let n = (o[o.len() - 1] - o[0]) as u64;
                    *d.mesh_triangles.entry(entity.clone()).or_default() += n;
                    if chunk.components().get_array(normals).is_some() {
                        d.mesh_with_normals += 1;
                    }
                }
                d.entities.insert(entity);
            }
            LogMsg::BlueprintActivationCommand(_) => d.blueprint_msgs += 1,
        }
    }
    d
}

/// The rrd ends with a stream footer (`FOOT` identifier) when it was finalised.
fn has_footer(path: &Path) -> bool {
    let bytes = std::fs::read(path).expect("read rrd");
    let tail = &bytes[bytes.len().saturating_sub(64)..];
    tail.windows(4).any(|w| w == b"FOOT")
}

fn options(dir: &Path, name: &str, layers: Layers) -> RecorderOptions {
    RecorderOptions {
        save: Some(dir.join(format!("{name}.rrd"))),
        layers,
        ..RecorderOptions::new(name)
    }
}

/// A small synthetic frame: a 20-column skeleton, 3 features, a 2-triangle strip at z.
fn synthetic(k: u64) -> FrameOutput {
    let z = 20.0 * k as f64;
    let rows: Vec<Option<u16>> = (0..20).map(|u| Some((10 + u % 3) as u16)).collect();
    let zf = z as f32;
    FrameOutput {
        index: k,
        capture_time_s: k as f64 / 60.0,
        belt_speed_m_s: 1.2,
        z_mm: z,
        roi_gray: k.is_multiple_of(2).then(|| ::image::GrayImage::new(20, 16)),
        skeleton: Some(Skeleton::from_rows(16, &rows)),
        features_px: vec![
            PixelPoint::new(0.0, 10.0),
            PixelPoint::new(9.0, 12.0),
            PixelPoint::new(19.0, 11.0),
        ],
        profile: vec![PlanePoint::new(-100.0, 5.0), PlanePoint::new(100.0, 6.0)],
        interpolated: vec![(z - 10.0, vec![PlanePoint::new(0.0, 7.0)])],
        mesh: (k > 0).then(|| MeshChunk {
            positions: vec![
                [-100.0, 5.0, zf - 20.0],
                [100.0, 5.0, zf - 20.0],
                [-100.0, 6.0, zf],
                [100.0, 6.0, zf],
            ],
            indices: vec![[0, 2, 1], [1, 2, 3]],
            colors: vec![[10, 20, 30]; 4],
        }),
        mass_flow_t_h: Some(12.0),
        // Frames from a source carry their capture instant; these synthetic ones on even frames only.
        captured: k.is_multiple_of(2).then(std::time::Instant::now),
        warnings: if k == 3 {
            vec!["frame 3: something odd".into()]
        } else {
            vec![]
        },
        ..Default::default()
    }
}

#[test]
fn synthetic_frames_decode_with_every_layer() {
    let dir = tempfile::tempdir().unwrap();
    let mut opts = options(dir.path(), "synthetic", Layers::all());
    opts.image_every = 2;
    opts.debug_every = 1;
    opts.file_mesh_chunk_frames = 3;
    opts.conveyor_length_mm = 50.0;
    let mut rec = Recorder::new(&opts, &SceneInfo::default()).unwrap();
    let n = 10u64;
    for k in 0..n {
        rec.log_frame(&synthetic(k)).unwrap();
    }
    rec.log_warning(9, "a warning from outside").unwrap();
    let summary = rec.finish().unwrap();
    let path = opts.save.clone().unwrap();
    assert!(has_footer(&path), "no footer");
    assert_eq!(summary.frames, n);
    assert_eq!(summary.images, 5);
    assert_eq!(summary.warnings, 2);
    // 9 strips of 2 triangles, in chunks of 3 frames.
    assert_eq!(summary.triangles, 18);
    assert_eq!(summary.mesh_chunks, 3);
    assert!(summary.chunks_cleared >= 1, "{summary:?}");
    assert!(summary.file_bytes.unwrap() > 0);

    let d = decode(&path);
    assert_eq!(d.application_ids, BTreeSet::from(["flowtwin".to_owned()]));
    for e in [
        "camera/roi",
        "camera/skeleton",
        "camera/features",
        "camera/polyline",
        "world/belt",
        "world/belt/profiles",
        "world/belt/interpolated",
        "metrics/skeleton_px",
        "metrics/features",
        "metrics/interpolated",
        "metrics/triangles",
        "metrics/area_mm2",
        "metrics/volume_flow_m3_h",
        "metrics/cumulative_volume_m3",
        "metrics/image_stage_us",
        "metrics/geometry_stage_us",
        "metrics/mass_flow_t_h",
        "log",
    ] {
        assert!(d.entities.contains(e), "{e} missing: {:?}", d.entities);
    }
    assert!(d.static_entities.contains("world"));
    assert!(d.static_entities.contains("world/conveyor/scanner"));
    assert_eq!(d.rows["camera/roi"], 5);
    assert_eq!(d.rows["log"], 2);
    assert_eq!(d.rows["metrics/pipeline_latency_ms"], 5);
    assert_eq!(d.frames, (0..n as i64).collect::<BTreeSet<_>>());
    assert_eq!(d.capture_times_ns.len(), n as usize);
    assert!(d.timelines.contains("capture_time"));
    assert!(d.timelines.contains("wall_time"));
    assert!(!d.timelines.contains("log_tick"));
    assert!(
        d.properties.contains("__properties/flowtwin"),
        "{:?}",
        d.properties
    );
    let tris: u64 = d.mesh_triangles.values().sum();
    assert_eq!(tris, summary.triangles);
    // 3 chunks (6 triangles each) on 2 slots: the third replaced the first, which had left the
    // 50 mm conveyor by then.
    let mut per_slot: Vec<u64> = d.mesh_triangles.values().copied().collect();
    per_slot.sort_unstable();
    assert_eq!(per_slot, [6, 12]);
    assert!(d.blueprint_msgs > 0, "no blueprint");
}

#[test]
fn the_plant_layout_places_an_eye_in_every_conveyors_view() {
    let dir = tempfile::tempdir().unwrap();
    let mut opts = options(dir.path(), "plant", Layers::default());
    opts.entity_prefix = "quarry-a/c1".into();
    opts.plant = vec!["quarry-a/c1".into(), "quarry-a/c2".into()];
    opts.recording_id = Some("quarry-a-1".into());
    let mut rec = Recorder::new(&opts, &SceneInfo::default()).unwrap();
    for k in 0..4 {
        rec.log_frame(&synthetic(k)).unwrap();
    }
    rec.finish().unwrap();
    let d = decode(&opts.save.clone().unwrap());
    let eyes = d
        .blueprint_entities
        .iter()
        .filter(|e| e.ends_with("/EyeControls3D"))
        .count();
    assert_eq!(eyes, 2, "{:?}", d.blueprint_entities);
}

#[test]
fn stdout_carries_a_whole_recording() {
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args([
            "run",
            "--preset",
            "high-speed",
            "--frames",
            "30",
            "--no-save",
        ])
        .args(["--stdout", "-q"])
        .output()
        .expect("flowtwin runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    // The summary went to stderr, the stream to stdout.
    assert!(err.contains("30 frames in"), "{err}");
    let path = dir.path().join("stdout.rrd");
    std::fs::write(&path, &out.stdout).unwrap();
    let d = decode(&path);
    assert_eq!(d.frames, (0..30).collect::<BTreeSet<i64>>());
    assert!(d.blueprint_msgs > 0);
}

#[test]
fn an_entity_prefix_puts_every_entity_under_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut opts = options(dir.path(), "prefixed", Layers::all());
    opts.entity_prefix = "quarry-a/c1".into();
    opts.file_mesh_chunk_frames = 3;
    opts.conveyor_length_mm = 50.0;
    let mut rec = Recorder::new(&opts, &SceneInfo::default()).unwrap();
    for k in 0..8 {
        rec.log_frame(&synthetic(k)).unwrap();
    }
    rec.log_warning(7, "alarm flow_high raised").unwrap();
    rec.finish().unwrap();
    let d = decode(&opts.save.clone().unwrap());
    assert!(
        d.entities.iter().all(|e| e.starts_with("quarry-a/c1/")),
        "{:?}",
        d.entities
    );
    for e in [
        "quarry-a/c1/camera/features",
        "quarry-a/c1/world/belt/profiles",
        "quarry-a/c1/metrics/volume_flow_m3_h",
        "quarry-a/c1/log",
    ] {
        assert!(d.entities.contains(e), "{e} missing: {:?}", d.entities);
    }
    assert!(
        d.static_entities
            .contains("quarry-a/c1/world/conveyor/scanner")
    );
    assert!(!d.mesh_triangles.is_empty());
    assert!(
        d.mesh_triangles
            .keys()
            .all(|k| k.starts_with("quarry-a/c1/world/belt/mesh/"))
    );
}

/// Heights of the vertices of `full` against the surface of `coarse` at the same plan position
/// (x, z): the largest and the RMS difference (mm), over the vertices that lie on `coarse`.
fn deviation(full: &MeshChunk, coarse: &MeshChunk) -> (f64, f64, usize) {
    let (mut worst, mut sq, mut n) = (0.0f64, 0.0f64, 0usize);
    for v in &full.positions {
        let (x, z) = (f64::from(v[0]), f64::from(v[2]));
        let on = coarse.indices.iter().find_map(|t| {
            let [a, b, c] = t.map(|i| coarse.positions[i as usize].map(f64::from));
            let d = (b[0] - a[0]) * (c[2] - a[2]) - (c[0] - a[0]) * (b[2] - a[2]);
            if d.abs() < 1e-12 {
                return None;
            }
            let l1 = ((x - a[0]) * (c[2] - a[2]) - (c[0] - a[0]) * (z - a[2])) / d;
            let l2 = ((b[0] - a[0]) * (z - a[2]) - (x - a[0]) * (b[2] - a[2])) / d;
            let l0 = 1.0 - l1 - l2;
            let eps = 1e-9;
            (l0 >= -eps && l1 >= -eps && l2 >= -eps).then(|| l0 * a[1] + l1 * b[1] + l2 * c[1])
        });
        if let Some(y) = on {
            let e = (y - f64::from(v[1])).abs();
            worst = worst.max(e);
            sq += e * e;
            n += 1;
        }
    }
    (worst, (sq / n.max(1) as f64).sqrt(), n)
}

#[test]
fn simulated_run_matches_the_reconstruction() {
    let dir = tempfile::tempdir().unwrap();
    let opts = options(dir.path(), "sim", Layers::default());
    let mut drv = SimDriver::new("high-speed", 1);
    drv.image_every = opts.image_every as u64;
    let n = 60.min(drv.frame_count());
    let mut rec =
        Recorder::new(&opts, &SceneInfo::from_calibration(drv.sim.calibration())).unwrap();
    let (mut triangles, mut full_triangles) = (0u64, 0u64);
    let (mut worst, mut sq, mut on) = (0.0f64, 0.0f64, 0usize);
    for k in 0..n {
        let f = drv.frame(k);
        full_triangles += f.mesh.as_ref().map_or(0, |m| m.indices.len() as u64);
        // What the recording shows: the strip between the measured rows.
        let shown = f.coarse_mesh.as_ref().or(f.mesh.as_ref());
        triangles += shown.map_or(0, |m| m.indices.len() as u64);
        // Heights are heights: the strips' shared boundary rows once came out with y = z.
        if let Some(m) = &f.mesh {
            assert!(
                m.positions.iter().all(|p| p[1] > -200.0 && p[1] < 1000.0),
                "frame {k}: a mesh vertex far off the belt"
            );
        }
        if let (Some(full), Some(coarse)) = (&f.mesh, &f.coarse_mesh) {
            let (w, rms, m) = deviation(full, coarse);
            worst = worst.max(w);
            sq += rms * rms * m as f64;
            on += m;
        }
        rec.log_frame(&f).unwrap();
    }
    let summary = rec.finish().unwrap();
    assert!(triangles > 0);
    assert_eq!(summary.triangles, triangles);
    // At 6 m/s and 60 fps the measured rows are 100 mm apart and 4 interpolated rows lie between:
    // the recording shows a fifth to a quarter of the triangles (the measured rows carry more points
    // than the resampled ones), on the same surface.
    assert!(
        triangles * 10 < full_triangles * 3,
        "{triangles} of {full_triangles} triangles"
    );
    let rms = (sq / on.max(1) as f64).sqrt();
    eprintln!(
        "the full surface against the recorded one: {on} vertices, RMS {rms:.3} mm, worst {worst:.3} mm"
    );
    assert!(on > 1000, "{on} vertices compared");
    assert!(rms < 0.5 && worst < 5.0, "RMS {rms} mm, worst {worst} mm");
    let d = decode(opts.save.as_ref().unwrap());
    assert_eq!(d.frames.len(), n);
    assert_eq!(d.mesh_triangles.values().sum::<u64>(), triangles);
    assert_eq!(d.mesh_with_normals, 0, "the file's mesh has no normals");
    assert!(
        !d.entities.contains("camera/binary"),
        "binary is not a default layer"
    );
    // Images and the debug layers every 15th frame; measurements on every frame.
    assert_eq!(d.rows["camera/roi"], n.div_ceil(15));
    assert_eq!(d.rows["camera/skeleton"], n.div_ceil(15));
    assert_eq!(d.rows["world/belt/interpolated"], n.div_ceil(15));
    assert_eq!(d.rows["metrics/image_stage_us"], n.div_ceil(15));
    assert_eq!(d.rows["metrics/cumulative_volume_m3"], n);
    assert_eq!(d.rows["world/belt"], n);
    // The blueprint places the 3-D view's eye.
    assert!(
        d.blueprint_entities
            .iter()
            .any(|e| e.starts_with("/view/") && e.ends_with("/EyeControls3D")),
        "{:?}",
        d.blueprint_entities
    );
}

#[test]
fn layers_choose_what_is_logged() {
    let dir = tempfile::tempdir().unwrap();
    let layers: Layers = "mesh,metrics".parse().unwrap();
    let opts = options(dir.path(), "few", layers);
    let mut rec = Recorder::new(&opts, &SceneInfo::default()).unwrap();
    for k in 0..7 {
        rec.log_frame(&synthetic(k)).unwrap();
    }
    rec.finish().unwrap();
    let d = decode(opts.save.as_ref().unwrap());
    assert!(
        d.entities.iter().all(|e| !e.starts_with("camera/")),
        "{:?}",
        d.entities
    );
    assert!(!d.entities.contains("world/belt/profiles"));
    assert!(!d.entities.contains("log"));
    assert!(d.entities.contains("metrics/features"));
    assert_eq!(d.mesh_triangles.values().sum::<u64>(), 12);
    assert_eq!(d.frames.len(), 7);
}

#[test]
fn dropping_without_finish_still_finalises_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let opts = options(dir.path(), "dropped", Layers::all());
    {
        let mut rec = Recorder::new(&opts, &SceneInfo::default()).unwrap();
        for k in 0..4 {
            rec.log_frame(&synthetic(k)).unwrap();
        }
        // An error path: the recorder goes out of scope without finish().
    }
    let path = opts.save.clone().unwrap();
    assert!(has_footer(&path), "no footer after drop");
    let d = decode(&path);
    assert_eq!(d.frames.len(), 4);
    // The last, incomplete chunk is logged too.
    assert_eq!(d.mesh_triangles.values().sum::<u64>(), 6);
}

#[test]
fn layers_parsing_rejects_unknown_names() {
    let err = "roi,skeletn".parse::<Layers>().unwrap_err().to_string();
    assert!(err.contains("skeletn"), "{err}");
    for l in Layer::ALL {
        assert!(err.contains(l.name()), "{err} lacks {}", l.name());
    }
    assert!(err.contains("all") && err.contains("default"));
    assert_eq!("".parse::<Layers>().unwrap(), Layers::NONE);
}

#[test]
fn bad_sinks_fail_with_clear_messages() {
    let dir = tempfile::tempdir().unwrap();
    // A directory where the file should be.
    let opts = RecorderOptions {
        save: Some(dir.path().to_owned()),
        ..RecorderOptions::new("bad")
    };
    let err = Recorder::new(&opts, &SceneInfo::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains(&dir.path().display().to_string()), "{err}");

    let opts = RecorderOptions {
        connect: Some("rerun+http://[bad".into()),
        ..RecorderOptions::new("bad")
    };
    let err = Recorder::new(&opts, &SceneInfo::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("rerun+http://[bad"), "{err}");

    let opts = RecorderOptions {
        image_every: 0,
        ..RecorderOptions::new("bad")
    };
    let err = Recorder::new(&opts, &SceneInfo::default())
        .expect_err("image_every 0")
        .to_string();
    assert!(err.contains("--image-every"), "{err}");
}

#[test]
fn a_live_viewer_that_is_not_there_does_not_hold_up_logging() {
    let dir = tempfile::tempdir().unwrap();
    let mut opts = options(dir.path(), "live", Layers::all());
    // Nothing listens on port 1.
    opts.connect = Some("127.0.0.1:1".into());
    opts.live_queue_frames = 8;
    let t = std::time::Instant::now();
    let mut rec = Recorder::new(&opts, &SceneInfo::default()).unwrap();
    assert_eq!(rec.live_urls(), ["rerun+http://127.0.0.1:1/proxy"]);
    let n = 300u64;
    for k in 0..n {
        rec.log_frame(&synthetic(k)).unwrap();
    }
    let logging = t.elapsed();
    let summary = rec.finish().unwrap();
    assert!(logging.as_secs_f64() < 5.0, "logging took {logging:?}");
    assert!(
        t.elapsed().as_secs_f64() < 30.0,
        "finishing took {:?}",
        t.elapsed()
    );
    // The file has every frame, whatever the live view lost.
    let d = decode(opts.save.as_ref().unwrap());
    assert_eq!(d.frames.len(), n as usize);
    assert_eq!(d.mesh_triangles.values().sum::<u64>(), summary.triangles);
}
