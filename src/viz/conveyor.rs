//! The static drawing of the conveyor in world coordinates: the belt's outline from the scanner
//! (z = 0) to the discharge (z = −length), metre marks, the scanner's laser line and the discharge.

use rerun::archetypes::{LineStrips3D, ViewCoordinates};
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
    out.items
}
