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
    /// conveyor `length_mm` long: the eye 0.4 half-widths behind the scanner and 1.1 above the belt,
    /// looking at the belt 1.2 half-widths past the scanner (at most half the conveyor). The belt then
    /// spans the view's width at its bottom edge and the first metres of the twin fill the view.
    pub fn behind_scanner(half_width_mm: f64, belt_y_mm: f64, length_mm: f64) -> Eye {
        let hw = half_width_mm.max(50.0);
        let reach = (1.2 * hw).min(0.5 * length_mm.max(1.0));
        Eye {
            position: [0.0, (belt_y_mm + 1.1 * hw) as f32, (0.4 * hw) as f32],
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

/// A blueprint as the messages that carry it, built once and sent to every stream of a recording (each
/// part of a long file, the live view): rerun builds a blueprint's messages on a memory stream of its
/// own that is never freed, so building them once per part would leak a stream (two threads) a part.
#[derive(Debug)]
pub(crate) struct Messages {
    msgs: Vec<LogMsg>,
    activation: rerun::external::re_log_types::BlueprintActivationCommand,
}

impl Messages {
    /// Sends the blueprint to `rec`, active and default.
    pub fn send(&self, rec: &RecordingStream) {
        rec.send_blueprint(self.msgs.clone(), self.activation.clone());
    }
}

/// The layout of one conveyor's recording (entities under `prefix`), or with `plant` the plant layout
/// of those conveyors' prefixes, each 3-D view's eye placed at `eye`.
///
/// Rerun's blueprint builder has no setter for a 3-D view's eye, but a view's properties are entities
/// under its blueprint path: the blueprint's messages are captured, the `EyeControls3D` is logged into
/// the same blueprint store, and both are sent together.
pub(crate) fn messages(
    layers: Layers,
    prefix: &str,
    plant: &[String],
    eye: Option<Eye>,
) -> Result<Option<Messages>, rerun::RecordingStreamError> {
    let (blueprint, views) = if plant.is_empty() {
        let (b, twin) = layout_under(layers, prefix);
        (b, vec![twin])
    } else {
        plant_layout(layers, plant)
    };
    let (capture, storage) = RecordingStreamBuilder::new(paths::APPLICATION_ID).memory()?;
    blueprint.send(
        &capture,
        BlueprintActivation {
            make_active: true,
            make_default: true,
        },
    )?;
    let captured = storage.take();
    // A memory stream and its storage hold each other: let go of the sink so that both are freed.
    capture.disconnect();
    let mut msgs = Vec::new();
    let mut activation = None;
    for msg in captured {
        match msg {
            LogMsg::BlueprintActivationCommand(cmd) => activation = Some(cmd),
            m if m.store_id().kind() == rerun::StoreKind::Blueprint => msgs.push(m),
            _ => {}
        }
    }
    let Some(activation) = activation else {
        return Ok(None);
    };
    if let Some(eye) = eye {
        let store = activation.blueprint_id.clone();
        let (bp, bp_storage) = RecordingStreamBuilder::new(paths::APPLICATION_ID)
            .recording_id(store.recording_id().clone())
            .blueprint()
            .memory()?;
        bp.set_time_sequence("blueprint", 0);
        for view in &views {
            bp.log(
                view.join(&EntityPath::from("EyeControls3D")),
                &eye.controls(),
            )?;
        }
        let eyes = bp_storage.take();
        bp.disconnect();
        msgs.extend(
            eyes.into_iter()
                .filter(|m| matches!(m, LogMsg::ArrowMsg(id, _) if *id == store)),
        );
    }
    Ok(Some(Messages { msgs, activation }))
}

/// The plant layout: the conveyors' 3-D twins side by side over one chart of their volume (and mass)
/// flows and one log of their warnings and alarms.
fn plant_layout(layers: Layers, prefixes: &[String]) -> (Blueprint, Vec<EntityPath>) {
    let mut twins = Vec::new();
    let mut views: Vec<ContainerLike> = Vec::new();
    for p in prefixes {
        let p = p.trim_matches('/');
        let view: ContainerLike = Spatial3DView::new(p)
            .with_origin(format!("{p}/world"))
            .with_contents(["$origin/**"])
            .into();
        if let ContainerLike::View(v) = &view {
            twins.push(v.blueprint_path());
        }
        views.push(view);
    }
    let mut bottom: Vec<ContainerLike> = Vec::new();
    if layers.contains(Layer::Metrics) {
        let flows: Vec<String> = prefixes
            .iter()
            .flat_map(|p| {
                let p = p.trim_matches('/');
                [
                    format!("/{p}/{}", paths::METRIC_VOLUME_FLOW),
                    format!("/{p}/{}", paths::METRIC_MASS_FLOW),
                ]
            })
            .collect();
        bottom.push(
            TimeSeriesView::new("Flows")
                .with_origin("/")
                .with_contents(flows)
                .into(),
        );
    }
    if layers.contains(Layer::Log) {
        let logs: Vec<String> = prefixes
            .iter()
            .map(|p| format!("/{}/{}", p.trim_matches('/'), paths::LOG))
            .collect();
        bottom.push(
            TextLogView::new("Warnings and alarms")
                .with_origin("/")
                .with_contents(logs)
                .into(),
        );
    }
    let top: ContainerLike = Horizontal::new(views).into();
    let root: ContainerLike = if bottom.is_empty() {
        top
    } else {
        Vertical::new([top, Horizontal::new(bottom).into()])
            .with_row_shares([2.2, 1.0])
            .into()
    };
    (panels(Blueprint::new(root)), twins)
}

/// Our panels: the blueprint and selection panels collapsed, the time panel collapsed and following
/// the `frame` timeline.
fn panels(blueprint: Blueprint) -> Blueprint {
    blueprint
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

/// The layout and the blueprint path of its 3-D view: the camera's ROI (when a camera layer is
/// logged) beside the twin, the series and the warnings below.
fn layout_under(layers: Layers, prefix: &str) -> (Blueprint, EntityPath) {
    let at = |path: &str| match prefix {
        "" => path.to_owned(),
        p => format!("{p}/{path}"),
    };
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
        bottom.extend(metric_views(&at));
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

    let blueprint = panels(Blueprint::new(root));
    (blueprint, twin_path)
}

/// The time-series views of the metrics: flow, cross-section, and a tab of timings, counts and
/// volume. `at` puts a path under the layout's prefix.
fn metric_views(at: &dyn Fn(&str) -> String) -> [ContainerLike; 3] {
    let series = |name: &str, metrics: &[&str]| -> ContainerLike {
        TimeSeriesView::new(name)
            .with_origin(at("metrics"))
            .with_contents(metrics.iter().map(|m| format!("/{}", at(m))))
            .into()
    };
    [
        series(
            "Flow",
            &[paths::METRIC_VOLUME_FLOW, paths::METRIC_MASS_FLOW],
        ),
        series(
            "Cross-section",
            &[
                paths::METRIC_AREA,
                paths::METRIC_PEAK_HEIGHT,
                paths::METRIC_LOAD_OFFSET,
            ],
        ),
        Tabs::new([
            series(
                "Stage timings (µs)",
                &[paths::METRIC_IMAGE_US, paths::METRIC_GEOMETRY_US],
            ),
            series(
                "Counts",
                &[
                    paths::METRIC_SKELETON,
                    paths::METRIC_FEATURES,
                    paths::METRIC_INTERPOLATED,
                    paths::METRIC_TRIANGLES,
                ],
            ),
            series("Volume", &[paths::METRIC_CUMULATIVE]),
        ])
        .into(),
    ]
}
