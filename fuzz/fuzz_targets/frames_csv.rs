//! `frames.csv` (`file,timestamp_s,belt_speed_m_s`): any text parses to rows and warnings
//! or to one error, never a panic; every row kept is finite, every row dropped is warned about with the
//! file and line.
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
            let rows = text.lines().filter(|l| !l.trim().is_empty()).count() - 1;
            assert!(list.records.len() <= rows);
            assert!(
                list.records.len() + list.warnings.len() >= rows,
                "a row vanished without a warning"
            );
            for r in &list.records {
                assert!(r.timestamp_s.is_finite() && r.belt_speed_m_s.is_finite());
                assert!(!r.file.as_os_str().is_empty());
            }
            for w in &list.warnings {
                assert!(w.contains("seq/frames.csv"), "{w}");
            }
        }
        Err(e) => assert!(e.to_string().contains("seq/frames.csv"), "{e}"),
    }
});
