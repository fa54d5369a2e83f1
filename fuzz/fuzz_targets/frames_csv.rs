//! `frames.csv` (`file,timestamp_s,belt_speed_m_s`): any text parses to rows and warnings
//! or to one error, never a panic; every row kept is finite, every row dropped is warned about with the
//! file and a line of the text.
#![no_main]

use std::path::Path;

use flowtwin_io::frames::parse_frame_list;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return; // read_frame_list refuses a file that is not UTF-8 before parsing
    };
    let path = Path::new("seq/frames.csv");
    match parse_frame_list(Path::new("seq"), path, text) {
        Ok(list) => {
            let lines = text.lines().count();
            let rows = text.lines().filter(|l| !l.trim().is_empty()).count().saturating_sub(1);
            assert!(list.records.len() <= rows);
            // A quoted field may hold a line end (RFC 4180), making two lines one row; without a quote
            // every line after the header is a row of its own.
            if !text.contains('"') {
                assert!(
                    list.records.len() + list.warnings.len() >= rows,
                    "a row vanished without a warning"
                );
            }
            for (r, next) in list.records.iter().zip(list.records.iter().skip(1)) {
                assert_ne!(r.file, next.file, "a file listed twice is kept once");
            }
            for r in &list.records {
                assert!(r.timestamp_s.is_finite() && r.belt_speed_m_s.is_finite());
                assert!(!r.file.as_os_str().is_empty());
            }
            for w in &list.warnings {
                let line = w
                    .strip_prefix("seq/frames.csv:")
                    .and_then(|rest| rest.split(':').next())
                    .and_then(|n| n.parse::<usize>().ok());
                assert!(line.is_some_and(|l| (2..=lines).contains(&l)), "{w}");
            }
        }
        Err(e) => assert!(e.to_string().contains("seq/frames.csv"), "{e}"),
    }
});
