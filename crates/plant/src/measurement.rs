//! What a closed period says to the plant: the measurement (`P/measurements`), the status
//! (`P/status`) and the alarm events (`P/events`), as the JSON payloads of docs/formats.md.

use chrono::{DateTime, Utc};
use serde::Serialize;

use crate::alarms::Alarm;
use crate::period::PeriodStats;
use crate::totals::{ClosedShift, Totals, rfc3339};

/// The measurement of one period (`P/measurements`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Measurement {
    /// The period's end.
    pub time: String,
    /// The period's length (s): `publish_every_s`, shorter for the first and the last.
    pub period_s: f64,
    pub frames: usize,
    pub volume_flow_m3_h: f64,
    pub mass_flow_t_h: Option<f64>,
    pub area_mm2: f64,
    pub load_offset_mm: f64,
    pub peak_height_mm: f64,
    pub belt_speed_m_s: f64,
    pub total_m3: f64,
    pub total_t: f64,
    pub shift_total_m3: f64,
    pub shift_total_t: f64,
    pub state: &'static str,
}

/// The volume flow (m³/h) of a period's material.
pub fn volume_flow_m3_h(stats: &PeriodStats, period_s: f64) -> f64 {
    stats.volume_m3 / period_s.max(1e-9) * 3600.0
}

/// Builds a period's measurement from its figures and the totals after it.
pub fn measurement(
    time: DateTime<Utc>,
    stats: &PeriodStats,
    period_s: f64,
    density_t_m3: Option<f64>,
    totals: &Totals,
    state: &'static str,
) -> Measurement {
    let flow = volume_flow_m3_h(stats, period_s);
    Measurement {
        time: rfc3339(time),
        period_s: (period_s * 1e6).round() / 1e6,
        frames: stats.frames,
        volume_flow_m3_h: flow,
        mass_flow_t_h: density_t_m3.map(|d| flow * d),
        area_mm2: stats.area_mm2,
        load_offset_mm: stats.load_offset_mm,
        peak_height_mm: stats.peak_height_mm,
        belt_speed_m_s: stats.belt_speed_m_s,
        total_m3: totals.total_m3,
        total_t: totals.total_t,
        shift_total_m3: totals.shift_total_m3,
        shift_total_t: totals.shift_total_t,
        state,
    }
}

#[derive(Debug, Clone, Serialize)]
struct StatusPayload<'a> {
    /// Null in the last will: the broker sends it whenever it notices the link gone, a time no one
    /// can write in advance.
    time: Option<String>,
    state: &'a str,
    alarms: Vec<&'static str>,
}

#[derive(Debug, Clone, Serialize)]
struct EventPayload<'a> {
    time: String,
    alarm: &'a str,
    raised: bool,
    detail: &'a str,
    /// `shift_closed`: the shift and its totals.
    #[serde(skip_serializing_if = "Option::is_none")]
    shift: Option<&'a ClosedShift>,
}

/// The `P/status` payload: the state and the alarms raised.
pub fn status(time: DateTime<Utc>, state: &str, raised: &[Alarm]) -> String {
    json(&StatusPayload {
        time: Some(rfc3339(time)),
        state,
        alarms: raised.iter().map(|a| a.name()).collect(),
    })
}

/// The `offline` status of a clean stop, at its time.
pub fn offline_status(time: DateTime<Utc>) -> String {
    status(time, "offline", &[])
}

/// The `offline` status left with the broker as the link's last will: its `time` is null.
pub fn will_status() -> String {
    json(&StatusPayload {
        time: None,
        state: "offline",
        alarms: Vec::new(),
    })
}

/// The `P/events` payload: an alarm (or the service's own event) raised or cleared.
pub fn event(time: DateTime<Utc>, alarm: &str, raised: bool, detail: &str) -> String {
    json(&EventPayload {
        time: rfc3339(time),
        alarm,
        raised,
        detail,
        shift: None,
    })
}

/// The `shift_closed` event: the shift that ended and its totaliser's final figures.
pub fn shift_closed_event(time: DateTime<Utc>, shift: &ClosedShift, detail: &str) -> String {
    json(&EventPayload {
        time: rfc3339(time),
        alarm: "shift_closed",
        raised: true,
        detail,
        shift: Some(shift),
    })
}

/// The `P/measurements` payload.
pub fn measurement_payload(m: &Measurement) -> String {
    json(m)
}

/// These payloads hold strings and finite or null numbers only: serde_json cannot fail on them.
fn json(value: &impl Serialize) -> String {
    serde_json::to_string(value).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::totals::TOTALS_FORMAT;

    #[test]
    fn a_measurement_is_flow_per_hour_and_mass_by_density() {
        let stats = PeriodStats {
            frames: 60,
            volume_m3: 0.25,
            ..PeriodStats::default()
        };
        let totals = Totals {
            format: TOTALS_FORMAT.into(),
            conveyor: "c1".into(),
            total_m3: 10.0,
            total_t: 16.0,
            shift_total_m3: 1.0,
            shift_total_t: 1.6,
            shift_started: None,
            updated: String::new(),
            closed_shifts: Vec::new(),
        };
        let m = measurement(Utc::now(), &stats, 0.5, Some(1.6), &totals, "ok");
        assert!((m.volume_flow_m3_h - 1800.0).abs() < 1e-9);
        assert!((m.mass_flow_t_h.expect("density") - 2880.0).abs() < 1e-9);
        let json: serde_json::Value =
            serde_json::from_str(&measurement_payload(&m)).expect("parse");
        for key in [
            "time",
            "frames",
            "volume_flow_m3_h",
            "mass_flow_t_h",
            "area_mm2",
            "load_offset_mm",
            "peak_height_mm",
            "belt_speed_m_s",
            "total_m3",
            "total_t",
            "shift_total_m3",
            "shift_total_t",
            "state",
        ] {
            assert!(json.get(key).is_some(), "{key} missing");
        }
    }

    #[test]
    fn status_and_event_payloads_carry_their_documented_keys() {
        let off: serde_json::Value =
            serde_json::from_str(&offline_status(Utc::now())).expect("status");
        assert_eq!(off["state"], "offline");
        assert_eq!(off["alarms"], serde_json::json!([]));
        assert!(
            off["time"].is_string(),
            "a clean stop knows its time: {off}"
        );
        let will: serde_json::Value = serde_json::from_str(&will_status()).expect("will");
        assert_eq!(
            (&will["state"], &will["time"]),
            (&serde_json::json!("offline"), &serde_json::Value::Null),
            "the will cannot know when the broker sends it"
        );
        let st: serde_json::Value = serde_json::from_str(&status(
            Utc::now(),
            "fault",
            &[Alarm::CameraLost, Alarm::BeltEmpty],
        ))
        .expect("status");
        assert_eq!(
            st["alarms"],
            serde_json::json!(["camera_lost", "belt_empty"])
        );
        let ev: serde_json::Value =
            serde_json::from_str(&event(Utc::now(), "flow_high", false, "volume flow 1.0"))
                .expect("event");
        assert_eq!(
            (&ev["alarm"], &ev["raised"], &ev["detail"]),
            (
                &serde_json::json!("flow_high"),
                &serde_json::json!(false),
                &serde_json::json!("volume flow 1.0")
            )
        );
        assert!(
            ev["time"].as_str().is_some_and(|t| t.ends_with('Z')),
            "{ev}"
        );
    }
}
