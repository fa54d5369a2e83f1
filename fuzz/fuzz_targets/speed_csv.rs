//! The belt-speed log (`--speed-csv`, `timestamp_s,belt_speed_m_s`): any text parses to a log and
//! warnings or to one error naming the file, never a panic; the log's times strictly increase, and the
//! speed it gives at any time lies between the samples' smallest and largest speeds.
#![no_main]

use std::path::Path;

use flowtwin_io::speed::parse_speed_csv;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return; // read_speed_csv refuses a file that is not UTF-8 before parsing
    };
    let path = Path::new("log/speed.csv");
    match parse_speed_csv(path, text) {
        Ok((log, warnings)) => {
            let s = log.samples();
            assert!(!s.is_empty());
            assert!(s.windows(2).all(|w| w[1].0 > w[0].0), "times must increase");
            let lo = s.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
            let hi = s.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
            // Probe the ends, every sample, the midpoints and outside.
            let mut probes = vec![s[0].0 - 1.0, s[s.len() - 1].0 + 1.0];
            for w in s.windows(2) {
                probes.push(w[0].0);
                probes.push(0.5 * (w[0].0 + w[1].0));
            }
            for t in probes.into_iter().filter(|t| t.is_finite()) {
                let (v, _) = log.at(t);
                assert!(v >= lo - 1e-9 * lo.abs().max(1.0) && v <= hi + 1e-9 * hi.abs().max(1.0), "{v} outside [{lo}, {hi}] at {t}");
            }
            for w in &warnings {
                assert!(w.contains("log/speed.csv"), "{w}");
            }
        }
        Err(e) => assert!(e.to_string().contains("log/speed.csv"), "{e}"),
    }
});
