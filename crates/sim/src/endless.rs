//! A simulated conveyor that never ends (`flowtwin serve`'s `sim:` sources): the scene is built in
//! chunks of a few minutes, each a [`Simulator`] of its own seed, played one after the other on one
//! clock. A chunk's material repeats along it with fresh particles every repetition, so no stretch of
//! belt is ever empty. One chunk is held, two for the moment the workers cross from one into the
//! next, so memory stays flat however long it runs.

use std::sync::{Arc, Mutex};

use flowtwin_core::frame::Roi;
use flowtwin_io::{FrameFault, FrameSource, SourceFrame};

use super::{SceneConfig, SimError, Simulator};

/// Frames in one chunk (10 minutes at 60 fps).
pub const CHUNK_FRAMES: usize = 36_000;
/// Frames into a chunk after which the previous one is dropped: the workers are then far past it
/// (the pipeline holds a few frames per worker in its queues).
const EVICT_AFTER: usize = 120;
/// The material's repetition along the belt when the preset places it once (mm).
const DEFAULT_REPEAT_MM: f64 = 28_000.0;

/// An endless simulated conveyor: frame `k` is frame `k mod CHUNK_FRAMES` of chunk
/// `k / CHUNK_FRAMES`, whose clock starts where the previous chunk's ended.
pub struct EndlessSim {
    name: String,
    config: SceneConfig,
    seed: u64,
    fps: f64,
    chunk_frames: usize,
    /// The chunks built, in order (at most two).
    chunks: Mutex<Vec<(usize, Arc<Simulator>)>>,
    calibration: flowtwin_core::geometry::calibration::Calibration,
}

impl std::fmt::Debug for EndlessSim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EndlessSim")
            .field("name", &self.name)
            .field("seed", &self.seed)
            .finish_non_exhaustive()
    }
}

impl EndlessSim {
    /// The named preset, endless, from `seed`.
    pub fn new(preset: &str, seed: u64) -> Result<EndlessSim, SimError> {
        EndlessSim::with_chunk(&SceneConfig::preset(preset)?, seed, CHUNK_FRAMES)
    }

    /// `config` played endlessly in chunks of `chunk_frames` frames.
    pub fn with_chunk(
        config: &SceneConfig,
        seed: u64,
        chunk_frames: usize,
    ) -> Result<EndlessSim, SimError> {
        let mut config = config.clone();
        config.frames = chunk_frames.max(2);
        if config.material.repeat_mm <= 0.0 {
            let (_, hi) = config.material.z_extent();
            config.material.repeat_mm = if hi.is_finite() && hi >= 1000.0 {
                hi
            } else {
                DEFAULT_REPEAT_MM
            };
        }
        let first = Arc::new(Simulator::new(&config, seed)?);
        Ok(EndlessSim {
            name: config.name.clone(),
            fps: config.motion.fps,
            chunk_frames: config.frames,
            calibration: first.calibration().clone(),
            config,
            seed,
            chunks: Mutex::new(vec![(0, first)]),
        })
    }

    /// Chunk 0's simulator (the camera, the belt to tare on), built again if it was dropped.
    pub fn first_chunk(&self) -> Result<Arc<Simulator>, SimError> {
        self.chunk(0, 0)
    }

    /// The calibration of the simulated camera (every chunk's).
    pub fn calibration(&self) -> &flowtwin_core::geometry::calibration::Calibration {
        &self.calibration
    }

    /// The chunks held now.
    pub fn chunks_held(&self) -> usize {
        self.chunks.lock().unwrap_or_else(|p| p.into_inner()).len()
    }

    /// Chunk `c`, asked for its frame `i`.
    fn chunk(&self, c: usize, i: usize) -> Result<Arc<Simulator>, SimError> {
        let mut chunks = self.chunks.lock().unwrap_or_else(|p| p.into_inner());
        if i >= EVICT_AFTER.min(self.chunk_frames / 2) && chunks.iter().any(|(j, _)| *j < c) {
            chunks.retain(|(j, _)| *j >= c);
            // The old chunk's tiles (tens of MB) go back to the system, not to the allocator's free
            // lists: the next chunk's are allocated while it still lives.
            flowtwin_pipeline::runtime::release_free_memory();
        }
        if let Some((_, s)) = chunks.iter().find(|(j, _)| *j == c) {
            return Ok(s.clone());
        }
        let seed = self.seed.wrapping_add(c as u64 * 0x9E37_79B9);
        let sim = Arc::new(Simulator::new(&self.config, seed)?);
        chunks.push((c, sim.clone()));
        chunks.sort_by_key(|(j, _)| *j);
        while chunks.len() > 2 {
            chunks.remove(0);
        }
        Ok(sim)
    }

    fn split(&self, k: usize) -> (usize, usize) {
        (k / self.chunk_frames, k % self.chunk_frames)
    }

    fn chunk_start_s(&self, c: usize) -> f64 {
        c as f64 * self.chunk_frames as f64 / self.fps
    }
}

impl FrameSource for EndlessSim {
    fn name(&self) -> &str {
        &self.name
    }

    fn frame_count(&self) -> Option<usize> {
        None
    }

    fn stated_fps(&self) -> Option<f64> {
        Some(self.fps)
    }

    fn meta(&self, k: usize) -> Option<(f64, f64)> {
        let (c, i) = self.split(k);
        let sim = self.chunk(c, i).ok()?;
        Some((
            self.chunk_start_s(c) + sim.timestamp_s(i),
            sim.belt_speed_m_s(i),
        ))
    }

    fn load(&self, k: usize, roi: Roi) -> Result<SourceFrame, FrameFault> {
        let (c, i) = self.split(k);
        let sim = self
            .chunk(c, i)
            .map_err(|e| FrameFault::unreadable(format!("frame {k}: {e}")))?;
        sim.load(i, roi)
            .map_err(|f| FrameFault::new(f.kind, format!("frame {k}: {}", f.message)))
    }

    fn crop(&self) -> Option<Roi> {
        Some(self.calibration.roi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_runs_on_across_chunks_and_two_are_kept() {
        let config = SceneConfig::preset("high-speed").expect("preset");
        let sim = EndlessSim::with_chunk(&config, 3, 10).expect("scene");
        assert_eq!(sim.frame_count(), None);
        let times: Vec<f64> = (0..35).map(|k| sim.meta(k).expect("endless").0).collect();
        for w in times.windows(2) {
            let dt = w[1] - w[0];
            assert!(dt > 0.0 && dt < 2.0 / 60.0, "dt {dt}");
        }
        assert!((times[30] - 30.0 / 60.0).abs() < 1e-3, "{}", times[30]);
        let roi = sim.calibration().roi;
        let f = sim.load(34, roi).expect("rendered");
        assert_eq!(f.frame.width(), roi.width);
        // Frame 34 is frame 4 of chunk 3: chunk 2 is still held; frame 6 of it drops chunk 2.
        assert_eq!(sim.chunks_held(), 2);
        sim.meta(36).expect("endless");
        assert_eq!(sim.chunks_held(), 1);
        // Another chunk is another stretch of material: the frames differ.
        let a = sim.load(3, roi).expect("chunk 0");
        let b = sim.load(13, roi).expect("chunk 1");
        assert_ne!(a.frame.as_bytes(), b.frame.as_bytes());
    }
}
