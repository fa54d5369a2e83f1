//! Every option value is checked here, as clap parses it: the one place a bad value is refused, with
//! one line naming the value and why (`main` puts the flag in front: `--zd -3: must be …`).

use std::marker::PhantomData;

use clap::builder::{PossibleValue, TypedValueParser};
use clap::error::{ContextKind, ContextValue, ErrorKind};
use flowtwin_core::choice::Choice;
use flowtwin_core::frame::Roi;

/// One of a [`Choice`]'s names (`--method`, `--line-choice`, …), listed with their help lines in
/// `--help`.
pub fn choice<T: Choice + Send + Sync>() -> ChoiceParser<T> {
    ChoiceParser(PhantomData)
}

/// The value parser of [`choice`].
#[derive(Debug, Clone, Copy)]
pub struct ChoiceParser<T>(PhantomData<T>);

impl<T: Choice + Send + Sync> TypedValueParser for ChoiceParser<T> {
    type Value = T;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<T, clap::Error> {
        let text = value.to_string_lossy();
        T::from_name(&text).ok_or_else(|| {
            let mut err = clap::Error::new(ErrorKind::InvalidValue).with_cmd(cmd);
            if let Some(arg) = arg {
                err.insert(
                    ContextKind::InvalidArg,
                    ContextValue::String(arg.to_string()),
                );
            }
            err.insert(
                ContextKind::InvalidValue,
                ContextValue::String(text.into_owned()),
            );
            let names = T::ALL.iter().map(|v| v.name().to_owned()).collect();
            err.insert(ContextKind::ValidValue, ContextValue::Strings(names));
            err
        })
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = PossibleValue> + '_>> {
        Some(Box::new(
            T::ALL
                .iter()
                .map(|v| PossibleValue::new(v.name()).help(v.help())),
        ))
    }
}

/// A gray level, 0–255 (`--threshold`).
pub fn gray_level(s: &str) -> Result<u8, String> {
    match s.trim().parse::<i64>() {
        Ok(v) if (0..=255).contains(&v) => Ok(v as u8),
        Ok(_) => Err("outside 0–255 (a gray level)".into()),
        Err(_) => Err("not a whole number from 0 to 255".into()),
    }
}

/// A whole number of pixels ≥ 0 (`--c2`, `--c32`).
pub fn pixels(s: &str) -> Result<u32, String> {
    match s.trim().parse::<i64>() {
        Ok(v) if v >= 0 && v <= i64::from(u32::MAX) => Ok(v as u32),
        Ok(_) => Err("must be a whole number of pixels ≥ 0".into()),
        Err(_) => Err("not a whole number of pixels".into()),
    }
}

/// A count ≥ 1 (`--workers`, `--image-every`, `--repeat`, `--frames N`, `--scenes`).
pub fn at_least_one(s: &str) -> Result<usize, String> {
    match s.trim().parse::<i64>() {
        Ok(v) if v >= 1 => Ok(v as usize),
        Ok(_) => Err("must be at least 1".into()),
        Err(_) => Err("not a whole number".into()),
    }
}

fn number(s: &str) -> Result<f64, String> {
    s.trim()
        .parse::<f64>()
        .map_err(|_| "not a number".to_string())
}

/// A finite number > 0 (lengths, rates, densities).
pub fn positive(s: &str) -> Result<f64, String> {
    match number(s)? {
        v if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err("must be a positive number".into()),
    }
}

/// A finite number ≥ 0 (tolerances, belt speed).
pub fn non_negative(s: &str) -> Result<f64, String> {
    match number(s)? {
        v if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err("must be a finite number ≥ 0".into()),
    }
}

/// The fastest camera a frame rate may state (frames per second).
pub const MAX_FPS: f64 = 100_000.0;
/// The fastest belt a speed may state (m/s): the fastest conveyors run at 10–15 m/s.
pub const MAX_BELT_SPEED: f64 = 50.0;

/// Frames per second: a positive number up to [`MAX_FPS`].
pub fn fps(s: &str) -> Result<f64, String> {
    match positive(s) {
        Ok(v) if v <= MAX_FPS => Ok(v),
        _ => Err(format!(
            "must be a positive number of frames per second, at most {MAX_FPS}"
        )),
    }
}

/// A belt speed in m/s, from 0 (a belt running backwards builds nothing) to [`MAX_BELT_SPEED`].
pub fn belt_speed(s: &str) -> Result<f64, String> {
    match non_negative(s) {
        Ok(v) if v <= MAX_BELT_SPEED => Ok(v),
        _ => Err(format!(
            "must be a belt speed from 0 to {MAX_BELT_SPEED} m/s (a belt running backwards builds nothing)"
        )),
    }
}

/// A length in mm > 0 (`--zd`, `--step`).
pub fn positive_mm(s: &str) -> Result<f64, String> {
    positive(s).map_err(|_| "must be a positive number of mm".into())
}

/// A length in mm ≥ 0 (`--cf`; `--max-span`, where 0 joins every row).
pub fn mm(s: &str) -> Result<f64, String> {
    non_negative(s).map_err(|_| "must be a number of mm ≥ 0".into())
}

/// A length in metres > 0 (`--keep-m`, `--conveyor-m`).
pub fn metres(s: &str) -> Result<f64, String> {
    positive(s).map_err(|_| "must be a positive number of metres".into())
}

/// Minutes ≥ 0 (`--save-every`, where 0 means never).
pub fn minutes(s: &str) -> Result<f64, String> {
    non_negative(s).map_err(|_| "must be a number of minutes ≥ 0".into())
}

/// Seconds > 0, at most a year (`serve --duration`).
pub fn seconds(s: &str) -> Result<f64, String> {
    positive(s)
        .ok()
        .filter(|v| *v <= 3.2e7)
        .ok_or_else(|| "must be a positive number of seconds (at most a year)".into())
}

/// The bulk densities `--density` takes (kg/m³): from a light coal to beyond the densest ore (the
/// site file's `density_kg_m3` takes the same).
pub const DENSITY_KG_M3: (f64, f64) = (50.0, 20_000.0);

/// A bulk density in kg/m³, within [`DENSITY_KG_M3`]; one that looks like t/m³ is named so.
pub fn density(s: &str) -> Result<f64, String> {
    let v = positive(s).map_err(|_| "must be a positive number of kg/m³".to_string())?;
    let (lo, hi) = DENSITY_KG_M3;
    if (lo..=hi).contains(&v) {
        return Ok(v);
    }
    if (lo / 1000.0..=hi / 1000.0).contains(&v) {
        let kg = (v * 1e6).round() / 1e3;
        return Err(format!(
            "{v} kg/m³ is not a bulk density: it looks like t/m³; --density takes kg/m³ ({kg} for {v} t/m³)"
        ));
    }
    // Short, also for 1e308.
    let shown = if v.to_string().len() > 24 {
        format!("{v:e}")
    } else {
        v.to_string()
    };
    Err(format!(
        "{shown} kg/m³ is not a bulk density: --density takes {lo} to {hi} kg/m³ (rock is 1200–3000)"
    ))
}

/// `LOW,HIGH` with LOW < HIGH (`--height-range`).
pub fn range(s: &str) -> Result<(f64, f64), String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .map_err(|_| format!("`{p}` is not a number"))
        })
        .collect::<Result<_, _>>()?;
    match v[..] {
        [a, b] if a.is_finite() && b.is_finite() && a < b => Ok((a, b)),
        _ => Err("expected LOW,HIGH with LOW < HIGH".into()),
    }
}

/// `X,Y,WIDTH,HEIGHT` in full-frame pixels, WIDTH and HEIGHT > 0 (`--roi`).
pub fn roi(s: &str) -> Result<Roi, String> {
    let v: Vec<u32> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<u32>()
                .map_err(|_| format!("`{}` is not a whole number", p.trim()))
        })
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, width, height] if width > 0 && height > 0 => Ok(Roi {
            x,
            y,
            width,
            height,
        }),
        [_, _, _, _] => Err("the ROI's width and height must be positive".into()),
        _ => Err("expected X,Y,WIDTH,HEIGHT".into()),
    }
}

/// `WIDTHxHEIGHT` (`--video-size`).
pub fn frame_size(s: &str) -> Result<(u32, u32), String> {
    flowtwin_io::video::parse_size(s).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_in_range_pass_and_the_rest_say_why() {
        assert_eq!(gray_level("60"), Ok(60));
        assert!(gray_level("-5").unwrap_err().contains("0–255"));
        assert_eq!(pixels("0"), Ok(0));
        assert!(pixels("1.5").unwrap_err().contains("whole number"));
        assert_eq!(at_least_one("3"), Ok(3));
        assert!(at_least_one("0").unwrap_err().contains("at least 1"));
        assert!(
            positive_mm("-3")
                .unwrap_err()
                .contains("positive number of mm")
        );
        assert!(positive("inf").unwrap_err().contains("positive"));
        assert!(positive("NaN").unwrap_err().contains("positive"));
        assert_eq!(mm("0"), Ok(0.0));
        assert!(belt_speed("-2").unwrap_err().contains("backwards"));
        assert!(belt_speed("300").unwrap_err().contains("m/s"));
        assert!(fps("1e308").unwrap_err().contains("frames"));
        assert_eq!(fps("60"), Ok(60.0));
        assert_eq!(density("1600"), Ok(1600.0));
        assert_eq!(
            density("1.6"),
            Err("1.6 kg/m³ is not a bulk density: it looks like t/m³; --density takes kg/m³ (1600 for 1.6 t/m³)".into())
        );
        assert!(density("0.8").unwrap_err().contains("(800 for 0.8 t/m³)"));
        assert!(density("30").unwrap_err().contains("50 to 20000 kg/m³"));
        assert!(density("25000").unwrap_err().contains("50 to 20000 kg/m³"));
        assert!(density("1e308").unwrap_err().starts_with("1e308 kg/m³"));
        assert!(density("-1600").unwrap_err().contains("positive"));
        assert_eq!(range("0,150"), Ok((0.0, 150.0)));
        assert!(range("5,5").unwrap_err().contains("LOW,HIGH"));
        assert!(range("a,b").unwrap_err().contains("`a` is not a number"));
        assert_eq!(roi("215,150,850,500"), Ok(Roi::PAPER));
        assert!(roi("1,2,0,4").unwrap_err().contains("positive"));
        assert!(roi("1,2,3").unwrap_err().contains("X,Y,WIDTH,HEIGHT"));
    }
}
