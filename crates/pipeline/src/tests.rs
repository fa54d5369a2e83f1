//! The pipeline over hand-made sources: frames in memory with a laser line at a known row, some of them
//! unreadable, some slow to load so that the workers finish out of order.

use std::sync::atomic::AtomicBool;
use std::time::Duration;

use nalgebra::Matrix3;

use super::*;
use flowtwin_core::frame::{Frame, Roi};
use flowtwin_io::export::FrameStatus;
use flowtwin_io::{FrameFault, FrameSource, FrameStream, SourceFrame, StreamFrame, StreamSource};

const W: u32 = 120;
const H: u32 = 60;

/// A gray frame with a 3-row laser line centred on row `row`, dark elsewhere.
fn line_frame(row: u32) -> Frame {
    Frame::Gray(::image::GrayImage::from_fn(W, H, |_, y| {
        ::image::Luma([if y.abs_diff(row) <= 1 { 240 } else { 10 }])
    }))
}

/// The line of frame `k` (it climbs a row a frame, so each output says which frame it came from).
fn row_of(k: usize) -> u32 {
    10 + k as u32
}

/// Pixels to millimetres: x = u, y = H − v (up), the whole frame the ROI.
fn calibration() -> Calibration {
    let h = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, H as f64, 0.0, 0.0, 1.0);
    Calibration::new(h, Roi::full(W, H), None).expect("a valid calibration")
}

fn config(workers: usize) -> PipelineConfig {
    let mut c = PipelineConfig::new(
        ImageParams::default(),
        GeometryParams::default(),
        calibration(),
    );
    c.workers = workers;
    c
}

/// `n` frames 1/60 s apart at 1.2 m/s (20 mm of belt a frame); `unreadable` frames fail to load.
struct MemorySource {
    n: usize,
    unreadable: Vec<usize>,
}

impl MemorySource {
    fn new(n: usize, unreadable: &[usize]) -> MemorySource {
        MemorySource {
            n,
            unreadable: unreadable.to_vec(),
        }
    }
}

impl FrameSource for MemorySource {
    fn name(&self) -> &str {
        "memory"
    }

    fn frame_count(&self) -> Option<usize> {
        Some(self.n)
    }

    fn stated_fps(&self) -> Option<f64> {
        Some(60.0)
    }

    fn meta(&self, k: usize) -> Option<(f64, f64)> {
        (k < self.n).then(|| (k as f64 / 60.0, 1.2))
    }

    fn load(&self, k: usize, roi: Roi) -> Result<SourceFrame, FrameFault> {
        // Early frames load slowest: the workers finish them after later ones.
        std::thread::sleep(Duration::from_millis(((self.n - k) % 4) as u64));
        if self.unreadable.contains(&k) {
            return Err(FrameFault::unreadable(format!("frame {k}: garbage")));
        }
        Ok(SourceFrame {
            frame: line_frame(row_of(k)),
            roi,
            remarks: Vec::new(),
        })
    }
}

fn run_all(source: &dyn FrameSource, config: &PipelineConfig) -> (RunSummary, Vec<FrameOutput>) {
    let stop = AtomicBool::new(false);
    let mut outs = Vec::new();
    let (summary, _) = run(source, config, &stop, |out| {
        outs.push(out);
        Flow::Continue
    })
    .expect("a run");
    (summary, outs)
}

#[test]
fn outputs_come_in_frame_order_with_their_own_line() {
    let source = MemorySource::new(24, &[]);
    let (summary, outs) = run_all(&source, &config(4));
    assert_eq!(summary.frames, 24);
    let order: Vec<u64> = outs.iter().map(|o| o.index).collect();
    assert_eq!(order, (0..24).collect::<Vec<_>>());
    for o in &outs {
        let k = o.index as usize;
        // The line's height on the plane is H − row: each output carries its own frame's line.
        let y = H as f64 - row_of(k) as f64;
        assert!(!o.profile.is_empty(), "frame {k}");
        assert!(
            o.profile.iter().all(|p| (p.y - y).abs() < 1.01),
            "frame {k}"
        );
        assert!(
            (o.z_mm - 20.0 * k as f64).abs() < 1e-6,
            "frame {k}: z {}",
            o.z_mm
        );
        assert_eq!(o.metrics.status, FrameStatus::Ok);
    }
    assert_eq!(summary.belt_travel_mm, outs[23].z_mm);
    assert!(!summary.stopped_early);
}

#[test]
fn an_unreadable_frame_is_skipped_and_the_belt_moves_on() {
    let source = MemorySource::new(10, &[3]);
    let (summary, outs) = run_all(&source, &config(2));
    assert_eq!(summary.frames, 10);
    let bad = &outs[3];
    assert!(bad.profile.is_empty());
    assert_eq!(bad.metrics.status, FrameStatus::Skipped("unreadable"));
    assert!(
        bad.warnings
            .iter()
            .any(|w| w.contains("frame 3: garbage; frame skipped")),
        "{:?}",
        bad.warnings
    );
    assert!(
        (bad.z_mm - 60.0).abs() < 1e-6,
        "the belt still moved: {}",
        bad.z_mm
    );
    assert_eq!(outs[4].metrics.status, FrameStatus::Ok);
}

#[test]
fn a_limit_and_a_stop_end_the_input_early() {
    let source = MemorySource::new(50, &[]);
    let mut limited = config(2);
    limited.limit = Some(7);
    let (summary, outs) = run_all(&source, &limited);
    assert_eq!((summary.frames, outs.len()), (7, 7));
    // The sink stops the run: what was read still comes out, in order, and the run says so.
    let stop = AtomicBool::new(false);
    let mut seen = Vec::new();
    let (summary, _) = run(&source, &config(2), &stop, |out| {
        seen.push(out.index);
        if out.index == 4 {
            Flow::Stop
        } else {
            Flow::Continue
        }
    })
    .expect("a run");
    assert_eq!(seen, [0, 1, 2, 3, 4]);
    assert!(summary.stopped_early);
    // A stop before the start reads nothing.
    let stopped = AtomicBool::new(true);
    let r = run(&source, &config(2), &stopped, |_| Flow::Continue);
    assert!(r.is_ok_and(|(s, _)| s.frames == 0 && s.stopped_early));
}

#[test]
fn an_empty_source_is_an_error() {
    let source = MemorySource::new(0, &[]);
    let stop = AtomicBool::new(false);
    let r = run(&source, &config(1), &stop, |_| Flow::Continue);
    assert!(matches!(r, Err(PipelineError::NoFrames)));
}

/// A stream of `n` frames, the first of them without a line.
struct Stream {
    k: usize,
    n: usize,
}

impl FrameStream for Stream {
    fn name(&self) -> &str {
        "stream"
    }

    fn next_frame(&mut self) -> Option<StreamFrame> {
        (self.k < self.n).then(|| {
            let k = self.k;
            self.k += 1;
            StreamFrame {
                frame: Ok(if k == 0 {
                    Frame::Gray(::image::GrayImage::new(W, H))
                } else {
                    line_frame(row_of(k))
                }),
                timestamp_s: k as f64 / 30.0,
                belt_speed_m_s: 0.6,
                warnings: if k == 2 {
                    vec!["frame 2: decoder hiccup".into()]
                } else {
                    Vec::new()
                },
            }
        })
    }

    fn close(&mut self) -> Vec<String> {
        vec!["stream: ended".into()]
    }
}

#[test]
fn a_stream_is_read_once_in_order_with_its_remarks() {
    let source = StreamSource::new(Box::new(Stream { k: 0, n: 6 }), Some(30.0));
    let (summary, outs) = run_all(&source, &config(3));
    assert_eq!(summary.frames, 6);
    assert_eq!(outs[0].metrics.status, FrameStatus::NoLine);
    assert_eq!(outs[5].metrics.status, FrameStatus::Ok);
    assert!((outs[5].z_mm - 100.0).abs() < 1e-6, "{}", outs[5].z_mm);
    assert!(
        outs[2]
            .warnings
            .iter()
            .any(|w| w == "frame 2: decoder hiccup")
    );
    assert!(
        summary
            .closing_warnings
            .iter()
            .any(|w| w == "stream: ended")
    );
    let stop = AtomicBool::new(false);
    let again = run(&source, &config(1), &stop, |_| Flow::Continue);
    assert!(matches!(again, Err(PipelineError::Source(_))));
}
