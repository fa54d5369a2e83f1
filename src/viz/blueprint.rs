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
    Blueprint, BlueprintActivation, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel,
    Spatial2DView, Spatial3DView, Tabs, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::external::re_sdk_types::blueprint::archetypes::EyeControls3D;
use rerun::log::LogMsg;
use rerun::{EntityPath, RecordingStream, RecordingStreamBuilder};

use super::layers::{Layer, Layers};
use super::paths;

/// Where the 3-D view's eye starts (world coordinates, mm): behind and above the scanner, looking down
/// the belt, so that the loaded belt leaving the scanner fills the view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eye {
    pub position: [f32; 3],
    pub look_target: [f32; 3],
}

impl Eye {
    /// For a belt `half_width_mm` wide each side of the centre, its surface at height `belt_y_mm`, on a
    /// conveyor `length_mm` long: the eye 1.6 half-widths behind the scanner and 2.2 above the belt,
    /// looking at a point 4 half-widths (at most half the conveyor) down the belt.
    pub fn behind_scanner(half_width_mm: f64, belt_y_mm: f64, length_mm: f64) -> Eye {
        let hw = half_width_mm.max(50.0);
        let reach = (3.0 * hw).min(0.5 * length_mm.max(1.0));
        Eye {
            position: [0.0, (belt_y_mm + 1.5 * hw) as f32, (0.6 * hw) as f32],
            look_target: [0.0, belt_y_mm as f32, -reach as f32],
        }
    }

    fn controls(&self) -> EyeControls3D {
        EyeControls3D::new()
            .with_position(self.position)
            .with_look_target(self.look_target)
            .with_eye_up([0.0, 1.0, 0.0])
    }
}

/// The layout of a recording with the given layers: the views of layers that are not logged are left out.
pub fn default_blueprint(layers: Layers) -> Blueprint {
    blueprint_under(layers, "")
}

/// The same layout for a recording whose entities are all under `prefix` (empty: none).
pub fn blueprint_under(layers: Layers, prefix: &str) -> Blueprint {
    layout_under(layers, prefix).0
}

/// Sends the layout to `rec` as its active and default blueprint, the 3-D view's eye placed at `eye`.
///
/// Rerun's blueprint builder has no setter for a 3-D view's eye, but a view's properties are entities
/// under its blueprint path: the blueprint's messages are captured, the `EyeControls3D` is logged into
/// the same blueprint store, and both are sent together.
pub(crate) fn send(
    rec: &RecordingStream,
    layers: Layers,
    prefix: &str,
    eye: Option<Eye>,
) -> Result<(), rerun::RecordingStreamError> {
    let (blueprint, twin) = layout_under(layers, prefix);
    let (capture, storage) = RecordingStreamBuilder::new(paths::APPLICATION_ID).memory()?;
    blueprint.send(
        &capture,
        BlueprintActivation {
            make_active: true,
            make_default: true,
        },
    )?;
    let mut msgs = Vec::new();
    let mut activation = None;
    for msg in storage.take() {
        match msg {
            LogMsg::BlueprintActivationCommand(cmd) => activation = Some(cmd),
            m if m.store_id().kind() == rerun::StoreKind::Blueprint => msgs.push(m),
            _ => {}
        }
    }
    let Some(activation) = activation else {
        return Ok(());
    };
    if let Some(eye) = eye {
        let store = activation.blueprint_id.clone();
        let (bp, bp_storage) = RecordingStreamBuilder::new(paths::APPLICATION_ID)
            .recording_id(store.recording_id().clone())
            .blueprint()
            .memory()?;
        bp.set_time_sequence("blueprint", 0);
        bp.log(
            twin.join(&EntityPath::from("EyeControls3D")),
            &eye.controls(),
        )?;
        msgs.extend(
            bp_storage
                .take()
                .into_iter()
                .filter(|m| matches!(m, LogMsg::ArrowMsg(id, _) if *id == store)),
        );
    }
    rec.send_blueprint(msgs, activation);
    Ok(())
}

/// The layout and the blueprint path of its 3-D view.
fn layout_under(layers: Layers, prefix: &str) -> (Blueprint, EntityPath) {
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
    let twin: ContainerLike = Spatial3DView::new("Digital twin")
        .with_origin(at("world"))
        .with_contents(["$origin/**"])
        .into();
    let twin_path = match &twin {
        ContainerLike::View(v) => v.blueprint_path(),
        _ => EntityPath::root(),
    };
    top.push(twin);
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

    let blueprint = Blueprint::new(root)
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
        );
    (blueprint, twin_path)
}
