//! PNG pictures of the report (plotters, drawn into a buffer and written with the `image` crate): the
//! triangle aspect-ratio histograms of Figs. 9 and 11.

use std::path::Path;
use std::sync::OnceLock;

use plotters::prelude::*;

use flowtwin_core::geometry::quality::HISTOGRAM_EDGES;

/// DejaVu Sans cut down to ASCII and a few symbols (`assets/fonts/LICENSE-DejaVu.txt`).
static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans-subset.ttf");
const FAMILY: &str = "sans-serif";

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("{path}: cannot draw the plot: {reason}")]
    Draw { path: String, reason: String },
    #[error("{path}: cannot write the picture: {reason}")]
    Write { path: String, reason: String },
}

fn register_font() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
            .map_err(|_| "the embedded font cannot be read".to_string())
    })
    .clone()
}

/// One series of a histogram: its name and its counts per bin.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    pub counts: Vec<usize>,
}

/// Colours by series name: the paper's red, Harris blue, the project's green; others from a palette.
fn color(name: &str, i: usize) -> RGBColor {
    const PALETTE: [RGBColor; 5] = [
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(127, 127, 127),
        RGBColor(23, 190, 207),
    ];
    match name {
        "paper@paper" => RGBColor(214, 39, 40),
        "harris@paper" => RGBColor(31, 119, 180),
        "subpixel@ours" => RGBColor(44, 160, 44),
        _ => PALETTE[i % PALETTE.len()],
    }
}

fn bin_label(k: usize) -> String {
    let (a, b) = (HISTOGRAM_EDGES[k], HISTOGRAM_EDGES[k + 1]);
    if b.is_infinite() {
        format!("≥{a}")
    } else if k == 0 {
        format!("{a:.2}–{b}")
    } else {
        format!("{a}–{b}")
    }
}

/// The shares (%) of a series per bin.
pub fn shares_pct(counts: &[usize]) -> Vec<f64> {
    let n: usize = counts.iter().sum();
    counts
        .iter()
        .map(|&c| {
            if n > 0 {
                100.0 * c as f64 / n as f64
            } else {
                0.0
            }
        })
        .collect()
}

/// A grouped bar chart of the aspect-ratio histograms (share of each series' triangles per bin of
/// [`HISTOGRAM_EDGES`]), with note lines under the title (e.g. the shares, ours and the paper's).
pub fn aspect_ratio_png(
    path: &Path,
    title: &str,
    notes: &[String],
    series: &[Series],
) -> Result<(), PlotError> {
    let (w, h) = (1100u32, 640u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    let where_ = path.display().to_string();
    let draw_err = |e: String| PlotError::Draw {
        path: where_.clone(),
        reason: e,
    };
    register_font().map_err(draw_err)?;
    draw(&mut buf, (w, h), title, notes, series).map_err(draw_err)?;
    let img = ::image::RgbImage::from_raw(w, h, buf).ok_or_else(|| PlotError::Write {
        path: where_.clone(),
        reason: "buffer size".into(),
    })?;
    img.save(path).map_err(|e| PlotError::Write {
        path: where_.clone(),
        reason: e.to_string(),
    })
}

fn draw(
    buf: &mut [u8],
    size: (u32, u32),
    title: &str,
    notes: &[String],
    series: &[Series],
) -> Result<(), String> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    let bins = HISTOGRAM_EDGES.len() - 1;
    let shares: Vec<Vec<f64>> = series.iter().map(|s| shares_pct(&s.counts)).collect();
    let top = shares
        .iter()
        .flatten()
        .fold(0.0f64, |m, &v| m.max(v))
        .max(1.0);
    let y_max = (top * 1.15 / 10.0).ceil() * 10.0;
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (title_area, chart_area) = root.split_vertically(44 + 22 * notes.len() as u32);
    title_area
        .draw(&Text::new(
            title.to_string(),
            (20, 10),
            (FAMILY, 24).into_font(),
        ))
        .map_err(|x| e(&x))?;
    for (i, note) in notes.iter().enumerate() {
        title_area
            .draw(&Text::new(
                note.clone(),
                (20, 44 + 22 * i as i32),
                (FAMILY, 16).into_font().color(&RGBColor(80, 80, 80)),
            ))
            .map_err(|x| e(&x))?;
    }
    let mut chart = ChartBuilder::on(&chart_area)
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.5f64..(bins as f64 - 0.5), 0f64..y_max)
        .map_err(|x| e(&x))?;
    let label = |x: &f64| {
        let k = x.round();
        if (x - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < bins {
            bin_label(k as usize)
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .y_max_light_lines(1)
        .x_labels(bins + 1)
        .x_label_formatter(&label)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .x_desc("aspect ratio (longest edge / shortest altitude)")
        .y_desc("share of triangles (%)")
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 16))
        .draw()
        .map_err(|x| e(&x))?;
    let n = series.len().max(1) as f64;
    let width = 0.8 / n;
    for (i, (s, v)) in series.iter().zip(&shares).enumerate() {
        let c = color(&s.name, i);
        let offset = -0.4 + i as f64 * width;
        chart
            .draw_series(v.iter().enumerate().map(|(k, &share)| {
                let x0 = k as f64 + offset;
                Rectangle::new([(x0, 0.0), (x0 + width * 0.92, share)], c.filled())
            }))
            .map_err(|x| e(&x))?
            .label(s.name.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], c.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FAMILY, 16))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_sum_to_100() {
        let s = shares_pct(&[1, 3, 0, 4]);
        assert_eq!(s, vec![12.5, 37.5, 0.0, 50.0]);
        assert_eq!(shares_pct(&[0, 0]), vec![0.0, 0.0]);
    }

    /// The picture is a real PNG of the stated size, with the series' colours in it.
    #[test]
    fn a_histogram_png_is_drawn() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("h.png");
        let bins = HISTOGRAM_EDGES.len() - 1;
        let series = [
            Series {
                name: "paper@paper".into(),
                counts: (0..bins).map(|k| 10 * (k + 1)).collect(),
            },
            Series {
                name: "subpixel@ours".into(),
                counts: (0..bins).map(|k| 100 / (k + 1)).collect(),
            },
        ];
        aspect_ratio_png(
            &path,
            "Fig. 11",
            &["published: 50% below 2".to_string()],
            &series,
        )
        .expect("drawn");
        let img = ::image::open(&path).expect("decodes").to_rgb8();
        assert_eq!(img.dimensions(), (1100, 640));
        let has = |c: [u8; 3]| img.pixels().any(|p| p.0 == c);
        assert!(has([214, 39, 40]) && has([44, 160, 44]) && has([255, 255, 255]));
        // Text was drawn: dark anti-aliased pixels in the title band (not only black axis lines).
        let title_dark = (0..60)
            .flat_map(|y| (0..400).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0[0] < 128)
            .count();
        assert!(title_dark > 50, "{title_dark}");
    }
}
