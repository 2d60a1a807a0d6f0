//! Median wall time of repeated runs.

use gilo_core::Result;
use std::time::Instant;

/// Runs `f` `runs` times (at least once) and returns the last result with the median wall time
/// in seconds (the upper median for an even count). The first error ends the runs.
pub fn median_seconds<T>(runs: usize, mut f: impl FnMut() -> Result<T>) -> Result<(T, f64)> {
    let mut timed = || {
        let start = Instant::now();
        f().map(|v| (v, start.elapsed().as_secs_f64()))
    };
    let (mut last, first) = timed()?;
    let mut times = vec![first];
    for _ in 1..runs {
        let (v, t) = timed()?;
        last = v;
        times.push(t);
    }
    times.sort_by(f64::total_cmp);
    Ok((last, times[times.len() / 2]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use gilo_core::GiloError;

    #[test]
    fn returns_the_last_value_and_counts_runs() {
        let mut calls = 0;
        let (v, t) = median_seconds(0, || {
            calls += 1;
            Ok(calls)
        })
        .unwrap();
        assert_eq!((v, calls), (1, 1));
        assert!(t >= 0.0);
        let mut n = 0;
        let e = median_seconds(5, || {
            n += 1;
            if n == 3 { Err(GiloError::Format("third".into())) } else { Ok(n) }
        });
        assert!(e.is_err() && n == 3);
    }
}
