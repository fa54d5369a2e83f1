//! The frame-sequence directory (docs/formats.md): images plus `frames.csv`
//! (`file,timestamp_s,belt_speed_m_s`, rows in capture order).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::source::{FrameFault, FrameSource, InputFault, SourceFrame};
use flowtwin_core::frame::{Frame, Roi};
use flowtwin_core::table::{self, Column, Header, Row, Rules, Table, decimals};

pub(crate) const FRAMES_CSV: &str = "frames.csv";

#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot decode the image: {reason}")]
    Decode { path: PathBuf, reason: String },
    #[error("{path}: cannot encode the image: {reason}")]
    Encode { path: PathBuf, reason: String },
    #[error("{path}: {reason}")]
    Format { path: PathBuf, reason: String },
}

/// One row of `frames.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// The image, relative to the sequence directory.
    #[serde(serialize_with = "display_path")]
    pub file: PathBuf,
    #[serde(serialize_with = "decimals::<6, _>")]
    pub timestamp_s: f64,
    #[serde(serialize_with = "decimals::<6, _>")]
    pub belt_speed_m_s: f64,
}

impl Row for FrameRecord {
    const COLUMNS: &'static [Column] = &[
        Column::text("file"),
        Column::number("timestamp_s"),
        Column::number("belt_speed_m_s"),
    ];
}

/// A path as text, as `Path::display` shows it (a name that is not UTF-8 is written lossily).
fn display_path<S: serde::Serializer>(p: &Path, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&p.display())
}

/// A parsed `frames.csv` (or a directory of images with constant timing): the good rows, one warning
/// per row that was skipped, and the shape every frame is expected to have.
#[derive(Debug, Clone, Default)]
pub struct FrameList {
    pub dir: PathBuf,
    pub records: Vec<FrameRecord>,
    pub warnings: Vec<String>,
    /// The size and layout of the sequence's frames (of its first readable image), once probed.
    pub reference: Option<ImageShape>,
    /// The frame rate the timestamps were made from (a directory of images without `frames.csv`).
    pub fps: Option<f64>,
}

/// An image's size and pixel layout, read from its header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageShape {
    pub width: u32,
    pub height: u32,
    /// 1 (gray) or 3 (RGB): the layout the frame decodes to (see `Frame::from_dynamic`).
    pub channels: usize,
    /// The file format, when known.
    pub format: Option<::image::ImageFormat>,
}

impl ImageShape {
    /// The shape of a decoded frame (format unknown).
    fn of_frame(frame: &Frame) -> ImageShape {
        ImageShape {
            width: frame.width(),
            height: frame.height(),
            channels: frame.channels(),
            format: None,
        }
    }

    /// `1280x720 RGB PNG`.
    pub fn describe(&self) -> String {
        let layout = if self.channels == 1 { "gray" } else { "RGB" };
        match self.format {
            Some(f) => format!("{}x{} {layout} {}", self.width, self.height, format_name(f)),
            None => format!("{}x{} {layout}", self.width, self.height),
        }
    }
}

/// `PNG`, `JPEG`, `PNM`, … for messages.
fn format_name(f: ::image::ImageFormat) -> String {
    use ::image::ImageFormat as F;
    match f {
        F::Png => "PNG".into(),
        F::Jpeg => "JPEG".into(),
        F::Bmp => "BMP".into(),
        F::Pnm => "PNM".into(),
        other => format!("{other:?}").to_ascii_uppercase(),
    }
}

impl FrameList {
    pub fn path_of(&self, record: &FrameRecord) -> PathBuf {
        self.dir.join(&record.file)
    }

    /// Decodes frame `k` and checks it against the sequence's [`FrameList::reference`]: another size
    /// is a fault (the frame is skipped), another pixel layout or file format a remark (it is used).
    fn load_checked(&self, k: usize) -> Result<(Frame, Vec<FrameFault>), FrameFault> {
        let Some(record) = self.records.get(k) else {
            return Err(FrameFault::unreadable(format!(
                "frame {k}: not in the list"
            )));
        };
        let path = self.path_of(record);
        let (frame, format) = load_frame_and_format(&path)
            .map_err(|e| FrameFault::unreadable(format!("frame {k}: {e}")))?;
        let mut remarks = Vec::new();
        if let Some(reference) = &self.reference {
            let shape = ImageShape {
                format,
                ..ImageShape::of_frame(&frame)
            };
            if (shape.width, shape.height) != (reference.width, reference.height) {
                return Err(FrameFault::new(
                    InputFault::OtherSize,
                    format!(
                        "frame {k}: {}: {}x{}, the sequence's frames are {}x{}",
                        path.display(),
                        shape.width,
                        shape.height,
                        reference.width,
                        reference.height
                    ),
                ));
            }
            let other_format = matches!((format, reference.format), (Some(a), Some(b)) if a != b);
            if shape.channels != reference.channels || other_format {
                remarks.push(FrameFault::new(
                    InputFault::OtherLayout,
                    format!(
                        "frame {k}: {}: {}, the sequence's frames are {}; processed as it is",
                        path.display(),
                        shape.describe(),
                        reference.describe()
                    ),
                ));
            }
        }
        Ok((frame, remarks))
    }
}

impl FrameSource for FrameList {
    fn name(&self) -> &str {
        self.dir.to_str().unwrap_or("the frame sequence")
    }

    fn frame_count(&self) -> Option<usize> {
        Some(self.records.len())
    }

    fn stated_fps(&self) -> Option<f64> {
        self.fps
    }

    fn meta(&self, k: usize) -> Option<(f64, f64)> {
        self.records
            .get(k)
            .map(|r| (r.timestamp_s, r.belt_speed_m_s))
    }

    fn load(&self, k: usize, roi: Roi) -> Result<SourceFrame, FrameFault> {
        let (frame, remarks) = self.load_checked(k)?;
        Ok(SourceFrame {
            frame,
            roi,
            remarks,
        })
    }
}

/// What a frame list may refer to.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct ListOptions {
    /// Let `file` entries name images outside the sequence directory (absolute paths, `..`). Off by
    /// default: a sequence from elsewhere must not make the run read any file it names.
    pub allow_outside_paths: bool,
}

/// The largest `frames.csv` or other index read (bytes): far more than a day of frames.
pub(crate) const MAX_INDEX_BYTES: u64 = 256 << 20;

/// Reads `DIR/frames.csv`. A malformed row is skipped with a warning naming the file, line and reason;
/// a missing file or a missing header is an error.
pub fn read_frame_list(dir: &Path) -> Result<FrameList, FramesError> {
    read_frame_list_with(dir, ListOptions::default())
}

/// [`read_frame_list`] with options.
pub(crate) fn read_frame_list_with(
    dir: &Path,
    opts: ListOptions,
) -> Result<FrameList, FramesError> {
    let path = dir.join(FRAMES_CSV);
    let text = read_regular(&path, MAX_INDEX_BYTES).and_then(|bytes| {
        String::from_utf8(bytes).map_err(|_| FramesError::Format {
            path: path.clone(),
            reason: "not UTF-8 text".into(),
        })
    })?;
    parse_frame_list_with(dir, &path, &text, opts)
}

/// Parses the text of a `frames.csv` (`path` only names it in warnings and errors): the pure half of
/// [`read_frame_list`], and what the `frames_csv` fuzz target feeds.
pub fn parse_frame_list(dir: &Path, path: &Path, text: &str) -> Result<FrameList, FramesError> {
    parse_frame_list_with(dir, path, text, ListOptions::default())
}

/// Why a `file` entry may not be read: it leaves the sequence directory.
fn outside(file: &Path) -> Option<&'static str> {
    if file.is_absolute() || file.has_root() {
        return Some("an absolute path");
    }
    file.components()
        .any(|c| {
            matches!(
                c,
                std::path::Component::ParentDir | std::path::Component::Prefix(_)
            )
        })
        .then_some("a path out of the sequence directory (`..`)")
}

/// [`parse_frame_list`] with options.
fn parse_frame_list_with(
    dir: &Path,
    path: &Path,
    text: &str,
    opts: ListOptions,
) -> Result<FrameList, FramesError> {
    let rules = Rules {
        header: Header::Required,
        comments: false,
    };
    let table = Table::<FrameRecord>::new(text, rules).map_err(|e| FramesError::Format {
        path: path.to_owned(),
        reason: e.to_string(),
    })?;
    let mut list = FrameList {
        dir: dir.to_owned(),
        ..Default::default()
    };
    let mut seen_files = std::collections::HashSet::new();
    for (line_no, row) in table {
        let row = row.and_then(|r| match outside(&r.file) {
            Some(why) if !opts.allow_outside_paths => Err(format!(
                "`{}` is {why}; give --allow-outside-paths to read it",
                r.file.display()
            )),
            _ => Ok(r),
        });
        let row = row.and_then(|r| {
            if seen_files.insert(r.file.clone()) {
                Ok(r)
            } else {
                Err(format!("`{}` is listed again", r.file.display()))
            }
        });
        match row {
            Ok(r) => list.records.push(r),
            Err(reason) => list.warnings.push(format!(
                "{}:{line_no}: row skipped: {reason}",
                path.display()
            )),
        }
    }
    Ok(list)
}

/// The extensions of the images a sequence may hold (lower case).
const IMAGE_EXTENSIONS: [&str; 7] = ["png", "jpg", "jpeg", "bmp", "pgm", "ppm", "pnm"];

/// Compares names as people number files: runs of digits by their value (`f2` before `f10`).
fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    let (mut a, mut b) = (a, b);
    loop {
        let (Some(ca), Some(cb)) = (a.chars().next(), b.chars().next()) else {
            return a.len().cmp(&b.len());
        };
        if ca.is_ascii_digit() && cb.is_ascii_digit() {
            let ea = a.find(|c: char| !c.is_ascii_digit()).unwrap_or(a.len());
            let eb = b.find(|c: char| !c.is_ascii_digit()).unwrap_or(b.len());
            let (da, db) = (
                a[..ea].trim_start_matches('0'),
                b[..eb].trim_start_matches('0'),
            );
            let ord = da.len().cmp(&db.len()).then_with(|| da.cmp(db));
            if ord != std::cmp::Ordering::Equal {
                return ord;
            }
            (a, b) = (&a[ea..], &b[eb..]);
        } else {
            if ca != cb {
                return ca.cmp(&cb);
            }
            (a, b) = (&a[ca.len_utf8()..], &b[cb.len_utf8()..]);
        }
    }
}

/// The image files of `dir` (by extension), in natural order of their names.
fn list_images(dir: &Path) -> Result<Vec<PathBuf>, FramesError> {
    let entries = std::fs::read_dir(dir).map_err(|source| FramesError::Read {
        path: dir.to_owned(),
        source,
    })?;
    let mut names: Vec<String> = Vec::new();
    for e in entries {
        let e = e.map_err(|source| FramesError::Read {
            path: dir.to_owned(),
            source,
        })?;
        let name = e.file_name().to_string_lossy().into_owned();
        let ext = Path::new(&name)
            .extension()
            .map(|x| x.to_string_lossy().to_ascii_lowercase());
        if ext.is_some_and(|x| IMAGE_EXTENSIONS.contains(&x.as_str())) && !e.path().is_dir() {
            names.push(name);
        }
    }
    names.sort_by(|a, b| natural_cmp(a, b));
    Ok(names.into_iter().map(PathBuf::from).collect())
}

/// The number in a file name's stem that counts frames: its last run of digits.
fn frame_number(name: &Path) -> Option<u64> {
    let stem = name.file_stem()?.to_string_lossy();
    let end = stem.rfind(|c: char| c.is_ascii_digit())? + 1;
    let start = stem[..end]
        .rfind(|c: char| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    stem[start..end].parse().ok()
}

/// A frame list for a directory of images without `frames.csv`: the images in natural order, taken at
/// `fps` frames per second. When every name carries a distinct increasing frame number
/// (`img_0007.png`), frame `n` is at `(n − n₀) / fps`, so a missing number is a gap in time; otherwise
/// the k-th image is at `k / fps`. Speeds come from `speed` at those times.
pub(crate) fn frame_list_from_images(
    dir: &Path,
    fps: f64,
    speed: &crate::speed::SpeedModel,
) -> Result<FrameList, FramesError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(FramesError::Format {
            path: dir.to_owned(),
            reason: format!("--fps {fps}: must be a positive number of frames per second"),
        });
    }
    let files = list_images(dir)?;
    if files.is_empty() {
        return Err(FramesError::Format {
            path: dir.to_owned(),
            reason: format!(
                "no frames.csv and no image ({}) in the directory",
                IMAGE_EXTENSIONS.join(", ")
            ),
        });
    }
    let numbers: Option<Vec<u64>> = files.iter().map(|f| frame_number(f)).collect();
    let numbered = numbers
        .as_ref()
        .filter(|n| n.windows(2).all(|w| w[1] > w[0]));
    let mut list = FrameList {
        dir: dir.to_owned(),
        fps: Some(fps),
        ..Default::default()
    };
    let mut coverage = crate::speed::CoverageWarner::default();
    for (k, file) in files.into_iter().enumerate() {
        let t = match numbered {
            Some(n) => (n[k] - n[0]) as f64 / fps,
            None => k as f64 / fps,
        };
        let (v, note) = coverage.check(speed, k, t);
        list.warnings.extend(note);
        list.records.push(FrameRecord {
            file,
            timestamp_s: t,
            belt_speed_m_s: v,
        });
    }
    Ok(list)
}

/// Replaces the listed belt speeds with `speed` at each frame's timestamp (a speed log overriding
/// the one in `frames.csv`).
pub(crate) fn apply_speed(list: &mut FrameList, speed: &crate::speed::SpeedModel) {
    let mut coverage = crate::speed::CoverageWarner::default();
    for (k, r) in list.records.iter_mut().enumerate() {
        let (v, note) = coverage.check(speed, k, r.timestamp_s);
        r.belt_speed_m_s = v;
        list.warnings.extend(note);
    }
}

/// Reads an image's size, layout and format from its header (without decoding the pixels).
fn probe_image(path: &Path) -> Result<ImageShape, FramesError> {
    use ::image::ImageDecoder;
    let decode_err = |reason: String| FramesError::Decode {
        path: path.to_owned(),
        reason,
    };
    check_regular(path, MAX_IMAGE_BYTES)?;
    let reader = ::image::ImageReader::open(path)
        .map_err(|source| FramesError::Read {
            path: path.to_owned(),
            source,
        })?
        .with_guessed_format()
        .map_err(|source| FramesError::Read {
            path: path.to_owned(),
            source,
        })?;
    let format = reader.format();
    let decoder = reader
        .into_decoder()
        .map_err(|e| decode_err(e.to_string()))?;
    let (width, height) = decoder.dimensions();
    if width == 0 || height == 0 {
        return Err(decode_err("the image has zero size".into()));
    }
    if width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(decode_err(format!(
            "{width}x{height}, larger than the {MAX_IMAGE_SIDE}x{MAX_IMAGE_SIDE} pixels an image may have"
        )));
    }
    use ::image::ColorType as C;
    let channels = match decoder.color_type() {
        C::L8 | C::L16 | C::La8 | C::La16 => 1,
        _ => 3,
    };
    Ok(ImageShape {
        width,
        height,
        channels,
        format,
    })
}

/// Probes the listed images in order and takes the shape most of the first readable ones share
/// (of up to [`REFERENCE_VOTES`]; the earliest wins a tie) as the sequence's: one odd image at the
/// start does not decide the size every other frame is held to. Returns the warnings for the images
/// that could not be probed on the way (at most `max_tries` are tried).
pub fn probe_reference(list: &mut FrameList, max_tries: usize) -> Vec<String> {
    let mut notes = Vec::new();
    let mut shapes: Vec<ImageShape> = Vec::new();
    for (k, r) in list.records.iter().enumerate().take(max_tries.max(1)) {
        match probe_image(&list.dir.join(&r.file)) {
            Ok(shape) => shapes.push(shape),
            Err(e) => notes.push(format!("frame {k}: {e}")),
        }
        if shapes.len() == REFERENCE_VOTES {
            break;
        }
    }
    let votes = |s: &ImageShape| {
        shapes
            .iter()
            .filter(|o| (o.width, o.height) == (s.width, s.height))
            .count()
    };
    let best = shapes.iter().map(votes).max().unwrap_or(0);
    list.reference = shapes.iter().find(|s| votes(s) == best).cloned();
    notes
}

/// The images whose shapes vote for the sequence's size.
const REFERENCE_VOTES: usize = 5;

/// The file format a decoded image's bytes are in.
fn guess_format(bytes: &[u8]) -> Option<::image::ImageFormat> {
    ::image::guess_format(bytes).ok()
}

/// Writes `DIR/frames.csv` for the given rows.
pub fn write_frame_list(dir: &Path, records: &[FrameRecord]) -> Result<(), FramesError> {
    let path = dir.join(FRAMES_CSV);
    let mut w = table::writer(Vec::with_capacity(64 * (records.len() + 1)), false);
    let written = w
        .write_record(FrameRecord::COLUMNS.iter().map(|c| c.name))
        .and_then(|()| records.iter().try_for_each(|r| w.serialize(r)));
    let text = written
        .map_err(table::into_io)
        .and_then(|()| w.into_inner().map_err(|e| e.into_error()));
    text.and_then(|text| std::fs::write(&path, text))
        .map_err(|source| FramesError::Write { path, source })
}

/// Decodes one image (PNG, JPEG, BMP, PGM/PPM) into a gray or RGB frame.
pub fn load_frame(path: &Path) -> Result<Frame, FramesError> {
    load_frame_and_format(path).map(|(f, _)| f)
}

/// The largest image file read (bytes): a 1280×720 frame is 1–3 MB, a raw 8K one under 100 MB.
const MAX_IMAGE_BYTES: u64 = 256 << 20;
/// The largest width or height an image may have (pixels): checked from its header, before the
/// pixels are decoded.
const MAX_IMAGE_SIDE: u32 = 16_384;
/// The most memory one decoded image may take (bytes).
const MAX_DECODED_BYTES: u64 = 1 << 30;

/// Reads a regular file of at most `max` bytes. A FIFO, a device, a directory or a larger file is
/// refused before anything is read: a path from a sequence's index must not hang or flood the run.
pub(crate) fn read_regular(path: &Path, max: u64) -> Result<Vec<u8>, FramesError> {
    let read_err = |source| FramesError::Read {
        path: path.to_owned(),
        source,
    };
    let meta = check_regular(path, max)?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    use std::io::Read;
    std::fs::File::open(path)
        .and_then(|f| f.take(max + 1).read_to_end(&mut bytes))
        .map_err(read_err)?;
    if bytes.len() as u64 > max {
        return Err(FramesError::Format {
            path: path.to_owned(),
            reason: format!("grew past {} MiB while it was read: not read", max >> 20),
        });
    }
    Ok(bytes)
}

/// A regular file of at most `max` bytes, or why not (nothing is opened).
fn check_regular(path: &Path, max: u64) -> Result<std::fs::Metadata, FramesError> {
    let meta = std::fs::metadata(path).map_err(|source| FramesError::Read {
        path: path.to_owned(),
        source,
    })?;
    if !meta.is_file() {
        let what = if meta.is_dir() {
            "a directory"
        } else {
            "not a regular file (a FIFO, a socket or a device)"
        };
        return Err(FramesError::Format {
            path: path.to_owned(),
            reason: format!("{what}: not read"),
        });
    }
    if meta.len() > max {
        return Err(FramesError::Format {
            path: path.to_owned(),
            reason: format!(
                "{} bytes, more than the {} MiB such a file may have: not read",
                meta.len(),
                max >> 20
            ),
        });
    }
    Ok(meta)
}

/// Decodes one image and says which file format it was in.
fn load_frame_and_format(
    path: &Path,
) -> Result<(Frame, Option<::image::ImageFormat>), FramesError> {
    let bytes = read_regular(path, MAX_IMAGE_BYTES)?;
    let format = guess_format(&bytes);
    decode_frame(path, &bytes).map(|f| (f, format))
}

/// Decodes image bytes; `path` only names the source in errors. An image larger than
/// [`MAX_IMAGE_SIDE`] on a side is refused from its header, before its pixels are decoded.
pub fn decode_frame(path: &Path, bytes: &[u8]) -> Result<Frame, FramesError> {
    let decode_err = |reason: String| FramesError::Decode {
        path: path.to_owned(),
        reason,
    };
    if bytes.is_empty() {
        return Err(decode_err("the file is empty (0 bytes)".into()));
    }
    let mut reader = ::image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| decode_err(e.to_string()))?;
    let mut limits = ::image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE);
    limits.max_image_height = Some(MAX_IMAGE_SIDE);
    limits.max_alloc = Some(MAX_DECODED_BYTES);
    reader.limits(limits);
    let img = reader.decode().map_err(|e| match e {
        ::image::ImageError::Limits(_) => decode_err(format!(
            "larger than the {MAX_IMAGE_SIDE}x{MAX_IMAGE_SIDE} pixels an image may have: not decoded"
        )),
        e => decode_err(e.to_string()),
    })?;
    if img.width() == 0 || img.height() == 0 {
        return Err(decode_err("the image has zero size".into()));
    }
    Ok(Frame::from_dynamic(img))
}

/// Encodes a frame to the format its extension names (PNG recommended: lossless).
pub fn save_frame(path: &Path, frame: &Frame) -> Result<(), FramesError> {
    let result = match frame {
        Frame::Gray(g) => g.save(path),
        Frame::Rgb(c) => c.save(path),
    };
    result.map_err(|e| FramesError::Encode {
        path: path.to_owned(),
        reason: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_rows_are_skipped_with_a_warning_naming_the_line() {
        let text = "file,timestamp_s,belt_speed_m_s\na.png,0.0,1.2\nb.png,,1.2\nc.png,x,1.2\nd.png,0.05,1.2\n";
        let list =
            parse_frame_list(Path::new("d"), Path::new("d/frames.csv"), text).expect("parses");
        assert_eq!(list.records.len(), 2);
        assert_eq!(list.records[1].file, PathBuf::from("d.png"));
        assert_eq!(list.warnings.len(), 2);
        assert!(
            list.warnings[0].contains("frames.csv:3") && list.warnings[0].contains("timestamp_s")
        );
        assert!(list.warnings[1].contains("frames.csv:4") && list.warnings[1].contains("`x`"));
    }

    #[test]
    fn a_file_listed_twice_is_skipped_the_second_time() {
        let text = "file,timestamp_s,belt_speed_m_s\na.png,0.0,1.2\na.png,0.1,1.2\n";
        let list =
            parse_frame_list(Path::new("d"), Path::new("d/frames.csv"), text).expect("parses");
        assert_eq!(list.records.len(), 1);
        assert!(list.warnings[0].contains("frames.csv:3") && list.warnings[0].contains("again"));
    }

    #[test]
    fn natural_order_counts_digit_runs() {
        let mut v = vec![
            "f10.png", "f2.png", "f1.png", "f02b.png", "e9.png", "f010.png",
        ];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(
            v,
            [
                "e9.png", "f1.png", "f2.png", "f02b.png", "f10.png", "f010.png"
            ]
        );
        assert_eq!(frame_number(Path::new("cam1_img_0042.png")), Some(42));
        assert_eq!(frame_number(Path::new("img.png")), None);
    }

    #[test]
    fn images_without_a_csv_get_times_from_their_numbers() {
        use crate::speed::SpeedModel;
        let dir = tempfile::tempdir().expect("tempdir");
        let img = Frame::Gray(::image::GrayImage::new(4, 3));
        for n in [0, 1, 2, 5, 10] {
            save_frame(&dir.path().join(format!("img_{n}.png")), &img).expect("saves");
        }
        std::fs::write(dir.path().join("notes.txt"), "x").unwrap();
        let list = frame_list_from_images(dir.path(), 10.0, &SpeedModel::Constant(2.0)).unwrap();
        let t: Vec<f64> = list.records.iter().map(|r| r.timestamp_s).collect();
        assert_eq!(t, [0.0, 0.1, 0.2, 0.5, 1.0]);
        assert_eq!(list.records[3].file, PathBuf::from("img_5.png"));
        assert!(list.records.iter().all(|r| r.belt_speed_m_s == 2.0));
        // Unnumbered names: one frame interval apart in natural order.
        std::fs::write(dir.path().join("extra.png"), b"").unwrap();
        let list = frame_list_from_images(dir.path(), 10.0, &SpeedModel::Constant(2.0)).unwrap();
        assert_eq!(list.records.len(), 6);
        assert!((list.records[5].timestamp_s - 0.5).abs() < 1e-12);
        let mut list = list;
        let notes = probe_reference(&mut list, 3);
        assert_eq!(notes.len(), 1, "extra.png is empty: {notes:?}");
        assert_eq!(
            list.reference.as_ref().map(|s| s.describe()),
            Some("4x3 gray PNG".to_owned())
        );
    }

    #[test]
    fn columns_may_come_in_any_order() {
        let text = "timestamp_s,belt_speed_m_s,file\n0.5,2.0,a.png\n";
        let list = parse_frame_list(Path::new("."), Path::new("frames.csv"), text).expect("parses");
        assert_eq!(
            list.records[0],
            FrameRecord {
                file: "a.png".into(),
                timestamp_s: 0.5,
                belt_speed_m_s: 2.0
            }
        );
    }

    #[test]
    fn a_missing_header_is_an_error() {
        let reason = |text| match parse_frame_list(Path::new("."), Path::new("frames.csv"), text) {
            Err(FramesError::Format { reason, .. }) => reason,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            reason("a.png,0,1\n"),
            "header must name the columns file,timestamp_s,belt_speed_m_s, found `a.png,0,1`"
        );
        assert_eq!(
            reason(" \n"),
            "empty file, expected the header file,timestamp_s,belt_speed_m_s"
        );
    }

    #[test]
    fn a_bom_quotes_and_white_space_are_read_as_a_spreadsheet_writes_them() {
        let text =
            "\u{feff}\"file\", timestamp_s ,belt_speed_m_s,note\r\n\"a, 1.png\", 0.5 ,\"2\",x\r\n";
        let list = parse_frame_list(Path::new("."), Path::new("frames.csv"), text).expect("parses");
        assert_eq!(list.warnings, Vec::<String>::new());
        assert_eq!(
            list.records,
            [FrameRecord {
                file: "a, 1.png".into(),
                timestamp_s: 0.5,
                belt_speed_m_s: 2.0
            }]
        );
    }

    #[test]
    fn zero_byte_and_garbage_images_are_errors_not_panics() {
        for bytes in [&b""[..], b"not an image"] {
            let e = decode_frame(Path::new("x.png"), bytes);
            assert!(matches!(e, Err(FramesError::Decode { .. })), "{e:?}");
        }
    }

    #[test]
    fn frames_round_trip_through_png() {
        let dir = tempfile::tempdir().expect("tempdir");
        let img =
            ::image::RgbImage::from_fn(7, 5, |x, y| ::image::Rgb([x as u8 * 30, y as u8 * 40, 7]));
        let path = dir.path().join("f.png");
        save_frame(&path, &Frame::Rgb(img.clone())).expect("saves");
        assert_eq!(load_frame(&path).expect("loads"), Frame::Rgb(img));
        let rec = vec![
            FrameRecord {
                file: "f.png".into(),
                timestamp_s: 0.25,
                belt_speed_m_s: 1.2,
            },
            FrameRecord {
                file: "g, \"2\".png".into(),
                timestamp_s: 0.5,
                belt_speed_m_s: 1.2,
            },
        ];
        write_frame_list(dir.path(), &rec).expect("writes");
        let text = std::fs::read_to_string(dir.path().join(FRAMES_CSV)).expect("written");
        assert_eq!(
            text,
            "file,timestamp_s,belt_speed_m_s\nf.png,0.250000,1.200000\n\"g, \"\"2\"\".png\",0.500000,1.200000\n"
        );
        assert_eq!(read_frame_list(dir.path()).expect("reads").records, rec);
    }
}
