use super::*;
use crate::geometry::cloud::PlanePoint;
use proptest::prelude::*;
use std::collections::HashMap;

fn row(z: f64, xs: &[f64], y: impl Fn(f64) -> f64) -> Row {
    Row::new(z, xs.iter().map(|&x| PlanePoint::new(x, y(x))).collect())
}

/// Placed vertices keep their offset: in the surface, in their own strip and as the next strip's
/// boundary; the triangles are those of the rows unplaced.
#[test]
fn placed_vertices_sit_at_their_offsets_in_every_strip() {
    let xs = [0.0, 10.0, 20.0, 30.0];
    let offset = |p: &PlanePoint| 0.01 * p.y - 0.5;
    let (mut placed, mut plain) = (Surface::default(), Surface::default());
    let mut strips = Vec::new();
    for k in 0..3 {
        let r = row(100.0 * f64::from(k), &xs, |x| 50.0 + x + f64::from(k));
        strips.push(placed.append_placed([&r], &offset).expect("appends"));
        let unplaced = plain.append([&r]).expect("appends");
        assert_eq!(strips[k as usize].chunk.indices, unplaced.chunk.indices);
    }
    for (p, q) in placed.positions().zip(plain.positions()) {
        let o = offset(&PlanePoint::new(p[0], p[1]));
        assert!((p[2] - (q[2] + o)).abs() < 1e-12, "{p:?} against {q:?}");
    }
    // The last strip: the boundary row (k = 1) and the new row (k = 2), both as placed.
    let last = &strips[2].chunk.positions;
    assert_eq!(last.len(), 8);
    for (i, p) in last.iter().enumerate() {
        let z_row = if i < 4 { 100.0 } else { 200.0 };
        let o = offset(&PlanePoint::new(f64::from(p[0]), f64::from(p[1])));
        assert!((f64::from(p[2]) - (z_row + o)).abs() < 1e-4, "{i}: {p:?}");
    }
}

/// Every edge in at most two triangles, each directed edge once (consistent winding), and the edges
/// along every shared boundary row in exactly two triangles.
fn check_watertight(mesh: &MeshChunk, seams: &[Vec<[f32; 3]>]) {
    let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
    let mut undirected: HashMap<(u32, u32), usize> = HashMap::new();
    for t in &mesh.indices {
        assert!(t[0] != t[1] && t[1] != t[2] && t[0] != t[2], "{t:?}");
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *directed.entry((a, b)).or_default() += 1;
            *undirected.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    assert!(
        directed.values().all(|&n| n == 1),
        "inconsistent winding or overlap"
    );
    assert!(
        undirected.values().all(|&n| n <= 2),
        "an edge in more than two triangles"
    );
    let mut seen = HashMap::new();
    for (i, p) in mesh.positions.iter().enumerate() {
        let key = p.map(f32::to_bits);
        assert!(seen.insert(key, i).is_none(), "duplicate vertex {p:?}");
    }
    for seam in seams {
        let idx: Vec<u32> = seam
            .iter()
            .map(|p| *seen.get(&p.map(f32::to_bits)).expect("seam vertex stored") as u32)
            .collect();
        for w in idx.windows(2) {
            let key = (w[0].min(w[1]), w[0].max(w[1]));
            assert_eq!(
                undirected.get(&key),
                Some(&2),
                "seam edge {key:?} not shared"
            );
        }
    }
}

fn upward(mesh: &MeshChunk) -> bool {
    mesh.indices.iter().all(|t| {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
        let (u, w) = ([b[0] - a[0], b[2] - a[2]], [c[0] - a[0], c[2] - a[2]]);
        // y-component of (b − a) × (c − a) = dz1·dx2 − dx1·dz2 > 0.
        u[1] * w[0] - u[0] * w[1] > 0.0
    })
}

#[test]
fn strips_share_their_boundary_rows_without_cracks() {
    for triangulator in [Triangulator::Delaunay, Triangulator::Zipper] {
        strips_share_seams(triangulator);
    }
}

fn strips_share_seams(triangulator: Triangulator) {
    let mut s = Surface::new(SurfaceParams {
        triangulator,
        ..SurfaceParams::default()
    });
    let heap = |x: f64| 100.0 * (1.0 - (x / 400.0).powi(2)).max(0.0);
    let xs_a: Vec<f64> = (0..=20).map(|i| -400.0 + 40.0 * i as f64).collect();
    let xs_b: Vec<f64> = (0..=33)
        .map(|i| -400.0 + 800.0 * (i as f64 / 33.0).powf(1.3))
        .collect();
    let mut seams = Vec::new();
    s.append([&row(0.0, &xs_a, heap)]).expect("first");
    for k in 1..6 {
        let z = 100.0 * k as f64;
        let mid = row(z - 50.0, &xs_b, heap);
        let top = row(z, if k % 2 == 0 { &xs_a } else { &xs_b }, heap);
        let strip = s.append([&mid, &top]).expect("append");
        assert!(strip.triangles > 0);
        assert!(upward(&strip.chunk));
        seams.push(
            top.points
                .iter()
                .map(|p| [p.x as f32, p.y as f32, z as f32])
                .collect(),
        );
    }
    seams.pop(); // the last row is the open end
    let mesh = s.to_mesh();
    assert!(upward(&mesh));
    check_watertight(&mesh, &seams);
    assert_eq!(s.vertex_count(), 21 + 5 * 34 + 3 * 34 + 2 * 21);
}

#[test]
fn triangulator_and_method_names_parse() {
    assert_eq!("Zipper".parse(), Ok(Triangulator::Zipper));
    assert_eq!(
        "spade".parse::<Triangulator>().map_err(|e| e.given),
        Err("spade".to_owned())
    );
    use crate::geometry::interpolate::InterpolationMethod;
    assert_eq!("paper".parse(), Ok(InterpolationMethod::Paper));
}

#[test]
fn rows_must_advance() {
    let mut s = Surface::new(SurfaceParams::default());
    let r = row(10.0, &[0.0, 1.0], |_| 0.0);
    s.append([&r]).expect("first");
    assert!(matches!(
        s.append([&r]),
        Err(MeshError::NotIncreasing { .. })
    ));
}

#[test]
fn keep_latest_bounds_memory() {
    let mut s = Surface::new(SurfaceParams {
        keep_mm: Some(1000.0),
        ..SurfaceParams::default()
    });
    let xs: Vec<f64> = (0..50).map(|i| -400.0 + 16.0 * i as f64).collect();
    let mut peak = 0;
    for k in 0..2000 {
        s.append([&row(20.0 * k as f64, &xs, |x| x.abs() * 0.1)])
            .expect("append");
        if k == 500 {
            peak = s.heap_bytes();
        }
    }
    assert!(s.strip_count() <= 51, "{}", s.strip_count());
    assert!(s.heap_bytes() <= peak * 2, "{} vs {}", s.heap_bytes(), peak);
    check_watertight(&s.to_mesh(), &[]);
    let z0 = s.positions().map(|p| p[2]).fold(f64::MAX, f64::min);
    assert!(z0 >= 39_980.0 - 1000.0 - 20.0 - 1e-9, "{z0}");
}

#[test]
fn flat_plate_volume_is_exact() {
    // A 200 mm × 400 mm plate of 50 mm, as rows of a height field, over 0..400 mm of belt.
    let xs: Vec<f64> = (0..=20).map(|i| -100.0 + 10.0 * i as f64).collect();
    let mut s = Surface::new(SurfaceParams::default());
    for k in 0..=20 {
        s.append([&row(20.0 * k as f64, &xs, |_| 50.0)])
            .expect("append");
    }
    let v = s.volume_above(|_| 0.0);
    assert!((v - 200.0 * 400.0 * 50.0).abs() < 1e-6 * v, "{v}");
}

#[test]
fn viridis_ends_and_middle() {
    assert_eq!(Colormap::Viridis.color(0.0), [68, 1, 84]);
    assert_eq!(Colormap::Viridis.color(1.0), [253, 231, 37]);
    assert_eq!(Colormap::Viridis.color(0.5), [33, 145, 140]);
    assert_eq!(Colormap::Viridis.color(f64::NAN), [68, 1, 84]);
    assert_eq!(Colormap::Viridis.color(0.05), [70, 19, 101]);
}

#[test]
fn zipper_covers_between_rows_without_hull_slivers() {
    // A short row between two long ones: Delaunay fills the convex hull (slivers at the sides of the
    // middle row), the zipper only the band between consecutive rows.
    let a = row(0.0, &[-100.0, 0.0, 100.0], |_| 0.0);
    let b = row(10.0, &[-20.0, 20.0], |_| 0.0);
    let c = row(20.0, &[-100.0, 0.0, 100.0], |_| 0.0);
    let (mut dt, mut zip) = (Vec::new(), Vec::new());
    triangulate_rows([&a, &b, &c], &mut dt).expect("delaunay");
    zip_rows([&a, &b, &c], &mut zip).expect("zipper");
    assert_eq!(zip.len(), (3 + 2 - 2) * 2);
    assert!(dt.len() > zip.len(), "{} vs {}", dt.len(), zip.len());
    // Where the rows are alike the zipper is the Delaunay triangulation.
    let d = row(10.0, &[-100.0, -40.0, 30.0, 100.0], |_| 0.0);
    let (mut dt, mut zip) = (Vec::new(), Vec::new());
    triangulate_rows([&a, &d], &mut dt).expect("delaunay");
    zip_rows([&a, &d], &mut zip).expect("zipper");
    let norm = |v: &mut Vec<[u32; 3]>| {
        for t in v.iter_mut() {
            let k = (0..3).min_by_key(|&k| t[k]).expect("3");
            t.rotate_left(k);
        }
        v.sort();
    };
    norm(&mut dt);
    norm(&mut zip);
    assert_eq!(dt, zip);
}

proptest! {
    #[test]
    fn zipper_strips_are_watertight(
        rows in proptest::collection::vec(proptest::collection::vec((-400.0..400.0f64, 0.0..100.0f64), 1..30), 2..8),
    ) {
        let mut s = Surface::new(SurfaceParams { triangulator: Triangulator::Zipper, ..SurfaceParams::default() });
        let mut seams = Vec::new();
        let n = rows.len();
        for (k, pts) in rows.into_iter().enumerate() {
            let z = 30.0 * k as f64;
            let r = Row::new(z, pts.into_iter().map(|(x, y)| PlanePoint::new(x, y)).collect());
            if k > 0 && k + 1 < n {
                seams.push(r.points.iter().map(|p| [p.x as f32, p.y as f32, z as f32]).collect());
            }
            let strip = s.append([&r]).expect("append");
            prop_assert!(upward(&strip.chunk));
        }
        check_watertight(&s.to_mesh(), &seams);
    }

    #[test]
    fn random_rows_mesh_watertight(
        rows in proptest::collection::vec(proptest::collection::vec((-400.0..400.0f64, 0.0..100.0f64), 1..30), 2..8),
        gaps in proptest::collection::vec(1.0..100.0f64, 8),
    ) {
        let mut s = Surface::new(SurfaceParams { triangulator: Triangulator::Delaunay, ..SurfaceParams::default() });
        let mut z = 0.0;
        let mut seams = Vec::new();
        let n = rows.len();
        for (k, pts) in rows.into_iter().enumerate() {
            let r = Row::new(z, pts.into_iter().map(|(x, y)| PlanePoint::new(x, y)).collect());
            if k > 0 && k + 1 < n {
                seams.push(r.points.iter().map(|p| [p.x as f32, p.y as f32, z as f32]).collect());
            }
            s.append([&r]).expect("append");
            z += gaps[k];
        }
        check_watertight(&s.to_mesh(), &seams);
    }
}
