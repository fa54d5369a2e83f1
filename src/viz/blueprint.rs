//! The default viewer layout, built with rerun's Rust blueprint API.
//!
//! ```text
//! ┌──────────────────────────────┬──────────────────────────────────────────┐
//! │ Camera (ROI): camera/**      │ Digital twin (3-D): world/**             │
//! │  roi image, skeleton,        │  conveyor drawing, the moving belt       │
//! │  features, polyline          │  with its mesh chunks and profiles       │
//! ├──────────┬──────────┬────────┴──────────┬───────────────────────────────┤
//! │ Flow     │ Cross-   │ Stage timings |   │ Log (warnings)                │
//! │          │ section  │ Counts (tabs)     │                               │
//! └──────────┴──────────┴───────────────────┴───────────────────────────────┘
//! ```

use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial2DView,
    Spatial3DView, Tabs, TextLogView, TimePanel, TimeSeriesView, Vertical,
};

use super::layers::{Layer, Layers};
use super::paths;

/// The layout of a recording with the given layers: the views of layers that are not logged are left out.
pub fn default_blueprint(layers: Layers) -> Blueprint {
    blueprint_under(layers, "")
}

/// The same layout for a recording whose entities are all under `prefix` (empty: none).
pub fn blueprint_under(layers: Layers, prefix: &str) -> Blueprint {
    let at = |path: &str| match prefix {
        "" => path.to_owned(),
        p => format!("{p}/{path}"),
    };
    let metric = |path: &str| format!("/{}", at(path));
    let camera_layers = [
        Layer::Roi,
        Layer::Binary,
        Layer::Skeleton,
        Layer::Features,
        Layer::Polyline,
    ];
    let has_camera = camera_layers.iter().any(|l| layers.contains(*l));

    let mut top: Vec<ContainerLike> = Vec::new();
    if has_camera {
        top.push(
            Spatial2DView::new("Camera (ROI pixels)")
                .with_origin(at("camera"))
                .with_contents(["$origin/**"])
                .into(),
        );
    }
    top.push(
        Spatial3DView::new("Digital twin")
            .with_origin(at("world"))
            .with_contents(["$origin/**"])
            .into(),
    );
    let top_shares: Vec<f32> = if has_camera {
        vec![1.0, 1.5]
    } else {
        vec![1.0]
    };

    let mut bottom: Vec<ContainerLike> = Vec::new();
    if layers.contains(Layer::Metrics) {
        bottom.push(
            TimeSeriesView::new("Flow")
                .with_origin(at("metrics"))
                .with_contents([
                    metric(paths::METRIC_VOLUME_FLOW),
                    metric(paths::METRIC_MASS_FLOW),
                ])
                .into(),
        );
        bottom.push(
            TimeSeriesView::new("Cross-section")
                .with_origin(at("metrics"))
                .with_contents([
                    metric(paths::METRIC_AREA),
                    metric(paths::METRIC_PEAK_HEIGHT),
                    metric(paths::METRIC_LOAD_OFFSET),
                ])
                .into(),
        );
        bottom.push(
            Tabs::new([
                TimeSeriesView::new("Stage timings (µs)")
                    .with_origin(at("metrics"))
                    .with_contents([
                        metric(paths::METRIC_IMAGE_US),
                        metric(paths::METRIC_GEOMETRY_US),
                    ])
                    .into(),
                TimeSeriesView::new("Counts")
                    .with_origin(at("metrics"))
                    .with_contents([
                        metric(paths::METRIC_SKELETON),
                        metric(paths::METRIC_FEATURES),
                        metric(paths::METRIC_INTERPOLATED),
                        metric(paths::METRIC_TRIANGLES),
                    ])
                    .into(),
                TimeSeriesView::new("Volume")
                    .with_origin(at("metrics"))
                    .with_contents([metric(paths::METRIC_CUMULATIVE)])
                    .into(),
            ])
            .into(),
        );
    }
    if layers.contains(Layer::Log) {
        bottom.push(
            TextLogView::new("Warnings")
                .with_origin(at(paths::LOG))
                .with_contents(["$origin/**"])
                .into(),
        );
    }

    let root: ContainerLike = if bottom.is_empty() {
        Horizontal::new(top).with_column_shares(top_shares).into()
    } else {
        Vertical::new([
            Horizontal::new(top).with_column_shares(top_shares).into(),
            Horizontal::new(bottom).into(),
        ])
        .with_row_shares([2.6, 1.0])
        .into()
    };

    Blueprint::new(root)
        .with_auto_views(false)
        .with_auto_layout(false)
        .with_blueprint_panel(
            BlueprintPanel::new().with_state(rerun::blueprint::components::PanelState::Collapsed),
        )
        .with_selection_panel(
            SelectionPanel::new().with_state(rerun::blueprint::components::PanelState::Collapsed),
        )
        .with_time_panel(
            TimePanel::new()
                .with_timeline(paths::TIMELINE_FRAME)
                .with_play_state(rerun::blueprint::components::PlayState::Following)
                .with_state(rerun::blueprint::components::PanelState::Collapsed),
        )
}
