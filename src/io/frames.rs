//! The frame-sequence directory of `../shared/CONTRACT.md`: images plus `frames.csv`
//! (`file,timestamp_s,belt_speed_m_s`, rows in capture order).

use std::path::{Path, PathBuf};

use crate::image::Frame;

pub const FRAMES_CSV: &str = "frames.csv";
pub const CSV_HEADER: &str = "file,timestamp_s,belt_speed_m_s";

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
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRecord {
    /// The image, relative to the sequence directory.
    pub file: PathBuf,
    pub timestamp_s: f64,
    pub belt_speed_m_s: f64,
}

/// A parsed `frames.csv`: the good rows, and one warning per row that was skipped.
#[derive(Debug, Clone, Default)]
pub struct FrameList {
    pub dir: PathBuf,
    pub records: Vec<FrameRecord>,
    pub warnings: Vec<String>,
}

impl FrameList {
    pub fn path_of(&self, record: &FrameRecord) -> PathBuf {
        self.dir.join(&record.file)
    }
}

/// Reads `DIR/frames.csv`. A malformed row is skipped with a warning naming the file, line and reason;
/// a missing file or a missing header is an error.
pub fn read_frame_list(dir: &Path) -> Result<FrameList, FramesError> {
    let path = dir.join(FRAMES_CSV);
    let text = std::fs::read_to_string(&path).map_err(|source| FramesError::Read {
        path: path.clone(),
        source,
    })?;
    parse_frame_list(dir, &path, &text)
}

/// Parses the text of a `frames.csv` (`path` only names it in warnings and errors): the pure half of
/// [`read_frame_list`], and what the `frames_csv` fuzz target feeds.
pub fn parse_frame_list(dir: &Path, path: &Path, text: &str) -> Result<FrameList, FramesError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(FramesError::Format {
            path: path.to_owned(),
            reason: "empty file, expected a header".into(),
        });
    };
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    let find = |name: &str| columns.iter().position(|c| *c == name);
    let (Some(i_file), Some(i_t), Some(i_v)) =
        (find("file"), find("timestamp_s"), find("belt_speed_m_s"))
    else {
        return Err(FramesError::Format {
            path: path.to_owned(),
            reason: format!("header must name the columns {CSV_HEADER}, found `{header}`"),
        });
    };
    let mut list = FrameList {
        dir: dir.to_owned(),
        ..Default::default()
    };
    for (index, line) in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let line_no = index + 1;
        let field = |i: usize, name: &str| -> Result<&str, String> {
            match fields.get(i) {
                Some(s) if !s.is_empty() => Ok(*s),
                _ => Err(format!("missing field `{name}`")),
            }
        };
        let number = |i: usize, name: &str| -> Result<f64, String> {
            let s = field(i, name)?;
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(format!("field `{name}` is not a finite number: `{s}`")),
            }
        };
        let row = (|| -> Result<FrameRecord, String> {
            Ok(FrameRecord {
                file: PathBuf::from(field(i_file, "file")?),
                timestamp_s: number(i_t, "timestamp_s")?,
                belt_speed_m_s: number(i_v, "belt_speed_m_s")?,
            })
        })();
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

/// Writes `DIR/frames.csv` for the given rows.
pub fn write_frame_list(dir: &Path, records: &[FrameRecord]) -> Result<(), FramesError> {
    let path = dir.join(FRAMES_CSV);
    let mut text = String::with_capacity(64 * (records.len() + 1));
    text.push_str(CSV_HEADER);
    text.push('\n');
    for r in records {
        text.push_str(&format!(
            "{},{:.6},{:.6}\n",
            r.file.display(),
            r.timestamp_s,
            r.belt_speed_m_s
        ));
    }
    std::fs::write(&path, text).map_err(|source| FramesError::Write { path, source })
}

/// Decodes one image (PNG, JPEG, BMP, PGM/PPM) into a gray or RGB frame.
pub fn load_frame(path: &Path) -> Result<Frame, FramesError> {
    let bytes = std::fs::read(path).map_err(|source| FramesError::Read {
        path: path.to_owned(),
        source,
    })?;
    decode_frame(path, &bytes)
}

/// Decodes image bytes; `path` only names the source in errors.
pub fn decode_frame(path: &Path, bytes: &[u8]) -> Result<Frame, FramesError> {
    if bytes.is_empty() {
        return Err(FramesError::Decode {
            path: path.to_owned(),
            reason: "the file is empty (0 bytes)".into(),
        });
    }
    let img = ::image::load_from_memory(bytes).map_err(|e| FramesError::Decode {
        path: path.to_owned(),
        reason: e.to_string(),
    })?;
    if img.width() == 0 || img.height() == 0 {
        return Err(FramesError::Decode {
            path: path.to_owned(),
            reason: "the image has zero size".into(),
        });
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
        assert!(parse_frame_list(Path::new("."), Path::new("frames.csv"), "a.png,0,1\n").is_err());
        assert!(parse_frame_list(Path::new("."), Path::new("frames.csv"), "").is_err());
    }

    #[test]
    fn zero_byte_and_garbage_images_are_errors_not_panics() {
        assert!(decode_frame(Path::new("x.png"), &[]).is_err());
        assert!(decode_frame(Path::new("x.png"), b"not an image").is_err());
    }

    #[test]
    fn frames_round_trip_through_png() {
        let dir = tempfile::tempdir().expect("tempdir");
        let img =
            ::image::RgbImage::from_fn(7, 5, |x, y| ::image::Rgb([x as u8 * 30, y as u8 * 40, 7]));
        let path = dir.path().join("f.png");
        save_frame(&path, &Frame::Rgb(img.clone())).expect("saves");
        assert_eq!(load_frame(&path).expect("loads"), Frame::Rgb(img));
        let rec = vec![FrameRecord {
            file: "f.png".into(),
            timestamp_s: 0.25,
            belt_speed_m_s: 1.2,
        }];
        write_frame_list(dir.path(), &rec).expect("writes");
        assert_eq!(read_frame_list(dir.path()).expect("reads").records, rec);
    }
}
