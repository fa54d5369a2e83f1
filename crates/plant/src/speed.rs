//! The belt speed from an MQTT topic (a PLC or an encoder gateway publishes it): the latest value
//! replaces the speed every frame of the source carries. Until the first value the speed is unknown
//! (NaN), and the pipeline refuses those frames' rows instead of guessing.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use flowtwin_core::frame::Roi;
use flowtwin_io::{FrameFault, FrameSource, FrameStream, SourceError, SourceFrame, StreamFrame};

/// A payload that is not a belt speed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpeedError {
    #[error("not UTF-8 text")]
    NotText,
    #[error("`{0}`: not a number nor JSON")]
    NotANumber(String),
    #[error("JSON without speed_m_s, belt_speed_m_s or value")]
    NoSpeed,
    #[error("{0} m/s: not a belt speed (0 to 30 m/s)")]
    OutOfRange(f64),
}

/// The fastest belt speed (m/s) a payload may carry.
const MAX_SPEED_M_S: f64 = 30.0;

/// The latest belt speed (m/s) a topic carried, shared between the MQTT link and the source.
#[derive(Debug, Clone)]
pub struct SpeedCell(Arc<AtomicU64>);

impl Default for SpeedCell {
    fn default() -> Self {
        SpeedCell(Arc::new(AtomicU64::new(f64::NAN.to_bits())))
    }
}

impl SpeedCell {
    pub fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }

    /// Takes a payload: a number (`2.5`) or JSON with `speed_m_s`, `belt_speed_m_s` or `value`.
    /// Returns the speed taken, or why not.
    pub fn set_from_payload(&self, payload: &[u8]) -> Result<f64, SpeedError> {
        let text = std::str::from_utf8(payload).map_err(|_| SpeedError::NotText)?;
        let v = match text.trim().parse::<f64>() {
            Ok(v) => v,
            Err(_) => {
                let json: serde_json::Value = serde_json::from_str(text).map_err(|_| {
                    // Enough of it to recognise, not a whole payload in the log.
                    SpeedError::NotANumber(text.chars().take(40).collect())
                })?;
                ["speed_m_s", "belt_speed_m_s", "value"]
                    .iter()
                    .find_map(|k| json.get(k).and_then(serde_json::Value::as_f64))
                    .ok_or(SpeedError::NoSpeed)?
            }
        };
        if !(v.is_finite() && (0.0..=MAX_SPEED_M_S).contains(&v)) {
            return Err(SpeedError::OutOfRange(v));
        }
        self.0.store(v.to_bits(), Ordering::Relaxed);
        Ok(v)
    }
}

/// A source whose frames take their belt speed from a [`SpeedCell`].
pub struct SpeedFromTopic {
    inner: Arc<dyn FrameSource>,
    speed: SpeedCell,
}

impl SpeedFromTopic {
    pub fn new(inner: Arc<dyn FrameSource>, speed: SpeedCell) -> SpeedFromTopic {
        SpeedFromTopic { inner, speed }
    }
}

impl FrameSource for SpeedFromTopic {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn frame_count(&self) -> Option<usize> {
        self.inner.frame_count()
    }
    fn stated_fps(&self) -> Option<f64> {
        self.inner.stated_fps()
    }
    fn meta(&self, k: usize) -> Option<(f64, f64)> {
        self.inner.meta(k).map(|(t, _)| (t, self.speed.get()))
    }
    fn load(&self, k: usize, roi: Roi) -> Result<SourceFrame, FrameFault> {
        self.inner.load(k, roi)
    }
    fn open_stream(&self) -> Result<Option<Box<dyn FrameStream>>, SourceError> {
        Ok(self.inner.open_stream()?.map(|s| {
            Box::new(SpeedStream {
                inner: s,
                speed: self.speed.clone(),
            }) as Box<dyn FrameStream>
        }))
    }
    fn crop(&self) -> Option<Roi> {
        self.inner.crop()
    }
}

struct SpeedStream {
    inner: Box<dyn FrameStream>,
    speed: SpeedCell,
}

impl FrameStream for SpeedStream {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn next_frame(&mut self) -> Option<StreamFrame> {
        self.inner.next_frame().map(|mut f| {
            f.belt_speed_m_s = self.speed.get();
            f
        })
    }
    fn close(&mut self) -> Vec<String> {
        self.inner.close()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payloads_a_plc_sends() {
        let c = SpeedCell::default();
        assert!(c.get().is_nan());
        assert_eq!(c.set_from_payload(b" 2.5\n"), Ok(2.5));
        assert_eq!(c.set_from_payload(br#"{"speed_m_s": 3.25}"#), Ok(3.25));
        assert_eq!(c.set_from_payload(br#"{"value": 0}"#), Ok(0.0));
        assert_eq!(
            c.set_from_payload(b"fast"),
            Err(SpeedError::NotANumber("fast".into()))
        );
        assert_eq!(c.set_from_payload(b"-1"), Err(SpeedError::OutOfRange(-1.0)));
        assert_eq!(
            c.set_from_payload(br#"{"speed": 1}"#),
            Err(SpeedError::NoSpeed)
        );
        assert_eq!(c.set_from_payload(&[0xff, 0x31]), Err(SpeedError::NotText));
        assert_eq!(c.get(), 0.0);
    }
}
