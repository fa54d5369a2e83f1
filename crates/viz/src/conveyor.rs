//! The static drawing of the conveyor in world coordinates: the belt's outline from the scanner
//! (z = 0) to the discharge (z = −length), metre marks, the scanner's laser line and the discharge.

use rerun::archetypes::{LineStrips3D, Mesh3D, Points3D, ViewCoordinates};
use rerun::components::Radius;

use super::SceneInfo;
use super::items::{FrameItems, Item};
use super::paths::entity;

/// The world's axes and the conveyor drawing, for a conveyor `length_mm` long.
pub(crate) fn drawing(scene: &SceneInfo, length_mm: f64) -> Vec<Item> {
    let mut out = FrameItems::default();
    out.push(&entity::WORLD, &ViewCoordinates::RIGHT_HAND_Y_UP(), false);
    let hw = scene.belt_half_width_mm.max(1.0) as f32;
    let y = scene.belt_y_mm as f32;
    let len = length_mm as f32;
    let outline = vec![
        [-hw, y, 0.0],
        [hw, y, 0.0],
        [hw, y, -len],
        [-hw, y, -len],
        [-hw, y, 0.0],
    ];
    out.push(
        &entity::CONVEYOR_BELT,
        &LineStrips3D::new([outline])
            .with_colors([[110, 110, 120]])
            .with_radii([Radius::new_ui_points(1.0)]),
        false,
    );
    let marks: Vec<Vec<[f32; 3]>> = (1..)
        .map(|m| m as f32 * 1000.0)
        .take_while(|z| *z < len)
        .map(|z| vec![[-hw, y, -z], [hw, y, -z]])
        .collect();
    if !marks.is_empty() {
        out.push(
            &entity::CONVEYOR_METRES,
            &LineStrips3D::new(marks)
                .with_colors([[70, 70, 80]])
                .with_radii([Radius::new_ui_points(0.5)]),
            false,
        );
    }
    for (path, z, colour, label) in [
        (&entity::CONVEYOR_SCANNER, 0.0, [255, 40, 40], "scanner"),
        (
            &entity::CONVEYOR_DISCHARGE,
            -len,
            [90, 160, 255],
            "discharge",
        ),
    ] {
        out.push(
            path,
            &LineStrips3D::new([vec![[-hw * 1.1, y, z], [hw * 1.1, y, z]]])
                .with_colors([colour])
                .with_radii([Radius::new_ui_points(2.0)])
                .with_labels([label]),
            false,
        );
    }
    legend(scene, &mut out);
    out.items
}

/// The colour map's legend: a bar beside the belt near the scanner spanning the heights the colours map
/// (so it stands as tall as material of those heights), labelled every `step` mm.
fn legend(scene: &SceneInfo, out: &mut FrameItems) {
    let (lo, hi) = scene.height_range_mm;
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return;
    }
    // Left of the belt a little downstream of the scanner, where the eye behind the scanner sees it
    // (and the viewer's notices, top right, do not cover it).
    let hw = scene.belt_half_width_mm.max(1.0) as f32;
    let (x1, z0) = (-hw * 1.08, -1.5 * hw);
    let (x0, z1) = (x1 - 0.3 * (hi - lo).max(50.0) as f32, z0 - 60.0);
    const SEGMENTS: usize = 20;
    let mut positions = Vec::with_capacity(4 * (SEGMENTS + 1));
    let mut colors = Vec::with_capacity(4 * (SEGMENTS + 1));
    for k in 0..=SEGMENTS {
        let t = k as f64 / SEGMENTS as f64;
        let y = (lo + t * (hi - lo)) as f32;
        let c = scene.colormap.color(t);
        // Front and side faces, so that the bar shows from the usual eye behind and above the scanner.
        positions.extend([[x0, y, z0], [x1, y, z0], [x1, y, z1], [x0, y, z1]]);
        colors.extend([c; 4]);
    }
    let mut triangles = Vec::new();
    for k in 0..SEGMENTS as u32 {
        let (a, b) = (4 * k, 4 * (k + 1));
        for (i, j) in [(0, 1), (1, 2), (2, 3), (3, 0)] {
            triangles.push([a + i, a + j, b + j]);
            triangles.push([a + i, b + j, b + i]);
        }
    }
    out.push(
        &entity::CONVEYOR_LEGEND,
        &Mesh3D::new(positions)
            .with_triangle_indices(triangles)
            .with_vertex_colors(colors),
        false,
    );
    let step = nice_step((hi - lo) / 3.0);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    let ticks: Vec<f64> = (first..=last).map(|k| k as f64 * step).collect();
    out.push(
        &entity::CONVEYOR_LEGEND_LABELS,
        &Points3D::new(ticks.iter().map(|&y| [x0 - 60.0, y as f32, z0]))
            .with_labels(ticks.iter().map(|&y| format!("{y:.0} mm")))
            .with_colors(ticks.iter().map(|&y| {
                let c = scene.colormap.color((y - lo) / (hi - lo));
                rerun::Color::from_rgb(c[0], c[1], c[2])
            }))
            .with_radii([Radius::new_ui_points(2.0)])
            .with_show_labels(true),
        false,
    );
}

/// 1, 2 or 5 × a power of ten, at least `raw`.
fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|s| *s >= raw - 1e-9)
        .unwrap_or(10.0 * p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legend_ticks_are_round_numbers() {
        assert_eq!(nice_step(50.0), 50.0);
        assert_eq!(nice_step(40.0), 50.0);
        assert_eq!(nice_step(70.0), 100.0);
        assert_eq!(nice_step(3.0), 5.0);
        assert_eq!(nice_step(0.0), 1.0);
    }

    #[test]
    fn the_legend_spans_the_colour_range() {
        let scene = SceneInfo::default();
        let items = drawing(&scene, 10_000.0);
        let paths: Vec<String> = items.iter().map(|i| i.path.to_string()).collect();
        assert!(
            paths.contains(&"/world/conveyor/legend".to_owned()),
            "{paths:?}"
        );
        assert!(paths.contains(&"/world/conveyor/legend/labels".to_owned()));
    }
}
