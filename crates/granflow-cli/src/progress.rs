//! A small progress bar for `granflow run`, drawn on stderr only when stderr
//! is a terminal (and `--quiet` is not given).
//!
//! ```text
//! [##########..........]  strain 2.500/5.000   50.0%  ETA 0:31  6.1e6 particle-steps/s
//! ```
//!
//! Redrawn at most [`REFRESH`] times per second; ETA and throughput are measured
//! from the first report.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

/// Shortest interval between two redraws (at most 5 per second).
pub const REFRESH: Duration = Duration::from_millis(200);

/// Width of the bar in characters.
const WIDTH: usize = 24;

/// Progress of a run towards its target strain.
#[derive(Debug)]
pub struct ProgressBar {
    enabled: bool,
    target_strain: f64,
    n_particles: usize,
    start: Instant,
    start_strain: f64,
    start_step: u64,
    last_draw: Option<Instant>,
    drawn: bool,
}

impl ProgressBar {
    /// A bar for a run of `n_particles` to `target_strain`; drawn only when
    /// `wanted` and stderr is a terminal.
    pub fn new(wanted: bool, target_strain: f64, n_particles: usize) -> Self {
        ProgressBar {
            enabled: wanted && std::io::stderr().is_terminal(),
            target_strain,
            n_particles,
            start: Instant::now(),
            start_strain: 0.0,
            start_step: 0,
            last_draw: None,
            drawn: false,
        }
    }

    /// Report that `step` steps and `strain` strain are reached; redraws when
    /// the last redraw is older than [`REFRESH`].
    pub fn update(&mut self, step: u64, strain: f64) {
        if !self.enabled {
            return;
        }
        let now = Instant::now();
        match self.last_draw {
            None => {
                // First report: the reference point of the rates.
                self.start = now;
                self.start_strain = strain;
                self.start_step = step;
                self.last_draw = Some(now);
                self.draw(step, strain, now);
            }
            Some(t) if now.duration_since(t) >= REFRESH => {
                self.last_draw = Some(now);
                self.draw(step, strain, now);
            }
            Some(_) => {}
        }
    }

    fn draw(&mut self, step: u64, strain: f64, now: Instant) {
        let frac = if self.target_strain > 0.0 {
            (strain / self.target_strain).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let filled = (frac * WIDTH as f64).round() as usize;
        let elapsed = now.duration_since(self.start).as_secs_f64();
        let done = strain - self.start_strain;
        let eta = if done > 0.0 && elapsed > 0.0 {
            let left = (self.target_strain - strain).max(0.0);
            format_duration(left / done * elapsed)
        } else {
            "--:--".to_string()
        };
        let rate = if elapsed > 0.0 {
            format!(
                "{:.2e} particle-steps/s",
                (step - self.start_step) as f64 * self.n_particles as f64 / elapsed
            )
        } else {
            String::new()
        };
        let line = format!(
            "\r[{}{}]  strain {:.3}/{:.3}  {:5.1}%  ETA {eta}  {rate}\x1b[K",
            "#".repeat(filled),
            ".".repeat(WIDTH - filled),
            strain,
            self.target_strain,
            100.0 * frac
        );
        let mut err = std::io::stderr().lock();
        let _ = err.write_all(line.as_bytes());
        let _ = err.flush();
        self.drawn = true;
    }

    /// Erase the bar (before the final output or an error message).
    pub fn finish(&mut self) {
        if self.enabled && self.drawn {
            let mut err = std::io::stderr().lock();
            let _ = err.write_all(b"\r\x1b[K");
            let _ = err.flush();
            self.drawn = false;
        }
    }
}

/// `h:mm:ss` or `m:ss`.
pub fn format_duration(seconds: f64) -> String {
    if !seconds.is_finite() {
        return "--:--".to_string();
    }
    let s = seconds.round() as u64;
    let (h, m, s) = (s / 3600, (s / 60) % 60, s % 60);
    if h > 0 {
        format!("{h}:{m:02}:{s:02}")
    } else {
        format!("{m}:{s:02}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_are_formatted() {
        assert_eq!(format_duration(0.4), "0:00");
        assert_eq!(format_duration(75.0), "1:15");
        assert_eq!(format_duration(3725.0), "1:02:05");
        assert_eq!(format_duration(f64::NAN), "--:--");
    }
}
