//! The `.rrd` writer behind every file flowtwin records: rerun's own encoder on a thread of ours that
//! outlives its first write error.
//!
//! rerun 0.36's `FileSink` thread returns on the first failed write (a full disk). A flush queued
//! behind the failed message is then never answered, and its reply channel never closes either (the
//! queue is not freed while the sink still holds its sending end), so that flush, and dropping the
//! recording, wait forever: a run on a full disk hung instead of stopping. This writer keeps reading
//! its queue after an error, drops what it cannot write, answers every flush with the error and keeps
//! the error for the recorder to read at once ([`WriterState::failure`]).

use std::fs::File;
use std::io::Write;
use std::path::Path;
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use rerun::external::re_build_info::CrateVersion;
use rerun::external::re_log_encoding::{Encoder, EncodingOptions};
use rerun::log::LogMsg;
use rerun::sink::{LogSink, SinkFlushError};
use rerun::{RecordingStream, RecordingStreamBuilder};

/// Messages the writer's queue holds before `send` waits: rerun's own file sink's depth.
const QUEUE: usize = 1024;

enum Command {
    Write(LogMsg),
    Flush(Sender<Result<(), String>>),
}

/// The writer's first error, shared with whoever records into it; unset while all is well.
#[derive(Debug, Clone, Default)]
pub struct WriterState(Arc<OnceLock<String>>);

impl WriterState {
    /// Why the file stopped being written, if it did.
    pub fn failure(&self) -> Option<&str> {
        self.0.get().map(String::as_str)
    }

    fn fail(&self, reason: String) {
        // The first error is the cause; the later ones follow from it.
        self.0.set(reason).ok();
    }
}

/// A [`LogSink`] that encodes into one `.rrd` file on its own thread; dropping it writes the footer
/// (unless writing already failed) and waits for the thread.
pub(crate) struct RrdWriter {
    tx: Option<Sender<Command>>,
    thread: Option<JoinHandle<()>>,
    state: WriterState,
}

impl RrdWriter {
    /// Creates (truncates) `path` and writes the stream header.
    pub fn create(path: &Path) -> std::io::Result<RrdWriter> {
        Self::new(File::create(path)?)
    }

    /// Writes the stream header to `out` and starts the thread that writes the rest.
    pub fn new<W: Write + Send + 'static>(out: W) -> std::io::Result<RrdWriter> {
        // Compressed, as rerun saves its own files.
        let encoder = Encoder::new_eager(
            CrateVersion::LOCAL,
            EncodingOptions::PROTOBUF_COMPRESSED,
            out,
        )
        .map_err(std::io::Error::other)?;
        let (tx, rx) = crossbeam_channel::bounded(QUEUE);
        let state = WriterState::default();
        let thread = std::thread::Builder::new()
            .name("rrd-writer".into())
            .spawn({
                let state = state.clone();
                move || write_queue(encoder, &rx, &state)
            })?;
        Ok(RrdWriter {
            tx: Some(tx),
            thread: Some(thread),
            state,
        })
    }

    /// The writer's state, to be read while and after it writes.
    pub fn state(&self) -> WriterState {
        self.state.clone()
    }
}

/// Why [`save`] could not start a recording or [`close`] could not finish one; the callers add the
/// path.
#[derive(Debug, thiserror::Error)]
pub enum RrdFileError {
    /// The file could not be created, or its header not written.
    #[error("{0}")]
    Create(std::io::Error),
    /// rerun refused the recording stream.
    #[error("{0}")]
    Stream(rerun::RecordingStreamError),
    /// The last messages were not written within the wait.
    #[error("{0}")]
    Flush(SinkFlushError),
    /// Writing failed (the writer's first error: a full disk, a closed pipe).
    #[error("{0}")]
    Write(String),
}

/// A recording stream from `builder` that writes to `path` alone, with its writer's state.
pub fn save(
    builder: RecordingStreamBuilder,
    path: &Path,
) -> Result<(RecordingStream, WriterState), RrdFileError> {
    let writer = RrdWriter::create(path).map_err(RrdFileError::Create)?;
    let state = writer.state();
    let sinks: Vec<Box<dyn LogSink>> = vec![Box::new(writer)];
    let rec = builder.set_sinks(sinks).map_err(RrdFileError::Stream)?;
    Ok((rec, state))
}

/// Ends a recording made by [`save`]: flushes it (waiting at most `wait`), drops it so that the writer
/// writes the footer and stops, and says why the file is incomplete if it is (the flush's or the
/// writer's error). The file is then whole, ready to be committed.
pub fn close(
    rec: RecordingStream,
    writer: &WriterState,
    wait: Duration,
) -> Result<(), RrdFileError> {
    let flushed = rec.flush_with_timeout(wait);
    // Dropping the last handle joins the writer thread, which writes the footer.
    drop(rec);
    flushed.map_err(RrdFileError::Flush)?;
    writer
        .failure()
        .map_or(Ok(()), |reason| Err(RrdFileError::Write(reason.to_owned())))
}

fn write_queue<W: Write>(mut encoder: Encoder<W>, rx: &Receiver<Command>, state: &WriterState) {
    // The queue ends when the sink is dropped.
    for cmd in rx {
        match cmd {
            Command::Write(msg) => {
                if state.failure().is_none()
                    && let Err(e) = encoder.append(&msg)
                {
                    state.fail(e.to_string());
                }
            }
            Command::Flush(done) => {
                if state.failure().is_none()
                    && let Err(e) = encoder.flush_blocking()
                {
                    state.fail(e.to_string());
                }
                let answer = state.failure().map_or(Ok(()), |f| Err(f.to_owned()));
                done.send(answer).ok();
            }
        }
    }
    if state.failure().is_none() {
        if let Err(e) = encoder.finish().and_then(|()| encoder.flush_blocking()) {
            state.fail(e.to_string());
        }
    } else {
        // A stream that broke off gets no footer: the encoder would try one when dropped.
        encoder.into_inner().ok();
    }
}

impl LogSink for RrdWriter {
    fn send(&self, msg: LogMsg) {
        if let Some(tx) = &self.tx {
            // The thread reads until the sink is dropped, so a send only fails after that.
            tx.send(Command::Write(msg)).ok();
        }
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), SinkFlushError> {
        let ended = || SinkFlushError::Failed {
            message: "the file writer's thread has ended".into(),
        };
        let tx = self.tx.as_ref().ok_or_else(ended)?;
        let (done, answer) = crossbeam_channel::bounded(1);
        tx.send(Command::Flush(done)).map_err(|_| ended())?;
        match answer.recv_timeout(timeout) {
            Ok(Ok(())) => Ok(()),
            Ok(Err(message)) => Err(SinkFlushError::Failed { message }),
            Err(RecvTimeoutError::Timeout) => Err(SinkFlushError::Timeout),
            Err(RecvTimeoutError::Disconnected) => Err(ended()),
        }
    }
}

impl Drop for RrdWriter {
    fn drop(&mut self) {
        drop(self.tx.take());
        if let Some(thread) = self.thread.take()
            && thread.join().is_err()
        {
            self.state.fail("the file writer's thread panicked".into());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rerun::external::re_log_encoding::DecoderApp;

    fn stream(writer: RrdWriter) -> RecordingStream {
        let sinks: Vec<Box<dyn LogSink>> = vec![Box::new(writer)];
        RecordingStreamBuilder::new("flowtwin-test")
            .recording_id("writer")
            .set_sinks(sinks)
            .expect("stream")
    }

    fn log_points(rec: &RecordingStream, frames: std::ops::Range<i64>) {
        for i in frames {
            rec.set_time_sequence("frame", i);
            let pts: Vec<[f32; 3]> = (0..500).map(|j| [i as f32, j as f32, 1.0]).collect();
            rec.log("p", &rerun::Points3D::new(pts)).expect("log");
        }
    }

    /// Takes `room` bytes, then fails every write as a full disk does.
    struct Disk {
        room: usize,
    }

    impl Write for Disk {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if self.room == 0 {
                return Err(std::io::Error::from_raw_os_error(28)); // ENOSPC
            }
            let n = buf.len().min(self.room);
            self.room -= n;
            Ok(n)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_written_file_reads_back_with_every_frame_and_its_footer() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("w.rrd");
        let (rec, state) = save(RecordingStreamBuilder::new("flowtwin-test"), &path).expect("save");
        log_points(&rec, 0..20);
        rec.flush_blocking().expect("flush");
        drop(rec);
        assert_eq!(state.failure(), None);
        let file = std::io::BufReader::new(File::open(&path).expect("open"));
        let mut rows = 0;
        for msg in DecoderApp::decode_eager(file).expect("an rrd") {
            if let LogMsg::ArrowMsg(_, arrow) = msg.expect("a message") {
                let chunk = rerun::log::Chunk::from_arrow_msg(&arrow).expect("a chunk");
                if chunk.entity_path().to_string().trim_start_matches('/') == "p" {
                    rows += chunk.num_rows();
                }
            }
        }
        assert_eq!(rows, 20, "every frame logged is in the file");
        // The stream footer ends the file: its fixed part is the fourcc, `FOOT` and a u32 count.
        let bytes = std::fs::read(&path).expect("read");
        assert_eq!(&bytes[bytes.len() - 8..bytes.len() - 4], b"FOOT");
    }

    #[test]
    fn a_full_disk_answers_every_flush_and_the_drop_with_its_error() {
        let writer = RrdWriter::new(Disk { room: 4096 }).expect("the header fits");
        let state = writer.state();
        let rec = stream(writer);
        // Far more than the room, and more messages than the queue holds, so that flushes wait
        // behind the failing writes: the case that hung rerun's own sink.
        for round in 0..4 {
            log_points(&rec, round * 50..round * 50 + 50);
            let flushed = rec.flush_with_timeout(Duration::from_secs(60));
            assert!(
                flushed.is_err(),
                "round {round}: a flush on a full disk succeeded"
            );
        }
        drop(rec);
        let failure = state.failure().expect("the failure is kept");
        assert!(failure.contains("os error 28"), "{failure}");
    }
}
