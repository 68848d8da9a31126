//! What the benchmarks share: the median they report and the parser of
//! their `--runs` flag.

use std::time::Duration;

/// The median; for an even count the mean of the two middle values, so
/// that neither middle run decides alone.
pub fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// [`median`] of durations.
pub fn median_duration(xs: &[Duration]) -> Duration {
    let secs: Vec<f64> = xs.iter().map(Duration::as_secs_f64).collect();
    Duration::from_secs_f64(median(&secs).max(0.0))
}

/// `--runs`: a count of at least one (a median of no runs is no number).
pub fn runs(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(
            median_duration(&[Duration::from_millis(10), Duration::from_millis(30)]),
            Duration::from_millis(20)
        );
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn runs_must_be_positive() {
        assert_eq!(runs("5"), Ok(5));
        assert!(runs("0").is_err());
        assert!(runs("-1").is_err());
    }
}
