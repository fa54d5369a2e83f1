//! Summary statistics shared by `features`, `bench` and `eval`: mean ± sample standard deviation, and the
//! order statistics (median, percentiles) the benchmarks quote.

use serde::Serialize;

/// Mean and sample standard deviation (`n − 1` in the denominator; 0 for fewer than two values).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Stat {
    pub mean: f64,
    pub std: f64,
}

impl Stat {
    /// Of `values`; zero for none.
    pub fn of(values: &[f64]) -> Stat {
        if values.is_empty() {
            return Stat::default();
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = if values.len() > 1 {
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        Stat {
            mean,
            std: var.sqrt(),
        }
    }

    /// Both figures multiplied by `k` (a unit change).
    pub fn scaled(self, k: f64) -> Stat {
        Stat {
            mean: self.mean * k,
            std: self.std * k.abs(),
        }
    }
}

impl std::fmt::Display for Stat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = f.precision().unwrap_or(2);
        write!(f, "{:.p$} ± {:.p$}", self.mean, self.std)
    }
}

/// The `q`-quantile (0–1) of `values` by the nearest rank `round((n − 1) q)`; 0 for none. NaNs sort last.
pub fn percentile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let q = if q.is_nan() { 0.5 } else { q.clamp(0.0, 1.0) };
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// [`percentile`] at 0.5.
pub fn median(values: &[f64]) -> f64 {
    percentile(values, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sample_std_by_hand() {
        // 2, 4, 4, 4, 5, 5, 7, 9: mean 5, squared deviations sum to 32, sample variance 32 / 7.
        let s = Stat::of(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(s.mean, 5.0);
        assert!((s.std - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!(
            Stat::of(&[3.0]),
            Stat {
                mean: 3.0,
                std: 0.0
            }
        );
        assert_eq!(Stat::of(&[]), Stat::default());
        assert_eq!(
            format!(
                "{:.1}",
                Stat {
                    mean: 1.25,
                    std: 0.5
                }
            ),
            "1.2 ± 0.5"
        );
        let ms = Stat {
            mean: 2.0,
            std: 0.5,
        }
        .scaled(1000.0);
        assert_eq!((ms.mean, ms.std), (2000.0, 500.0));
    }

    #[test]
    fn nearest_rank_percentiles() {
        let v = [5.0, 1.0, 4.0, 2.0, 3.0];
        assert_eq!(median(&v), 3.0);
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert_eq!(percentile(&v, 1.0), 5.0);
        // 10 values: rank round(9 · 0.9) = 8 → the 9th smallest.
        let w: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(percentile(&w, 0.9), 9.0);
        // Even count: rank round(4.5) = 5 (the upper middle), as `flowtwin bench` always reported.
        assert_eq!(median(&w), 6.0);
        assert_eq!(median(&[]), 0.0);
    }
}
