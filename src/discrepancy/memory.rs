//! The memory a discrepancy run will need, estimated before it starts from
//! the measured run's size and the robot's, against the memory this
//! machine has available: a run too large is refused up front rather than
//! failing, or swapping, hours in.
//!
//! The figures come from `cargo bench --bench discrepancy_memory` (a
//! measured run of 1e5 rows, 3 channels, on the 5-guider, 3-cable robot):
//! the workflow holds up to about a dozen runs sampled at the measured
//! times at once (the nominal run, its coarse correction, the base and
//! augmented runs, the time-shifted nominal, the partial-window rerun's
//! own), each of them every guider's [x, y, z, θ] and every cable's
//! [length, tension] per sample, and a few residual vectors per sample and
//! channel. The peak resident set of that run was about 1.4 times the bytes
//! it allocated (the allocator's own overhead), which the constants include.

use super::measured::Measured;

/// Runs sampled at the measured times that the workflow holds at once, at
/// most (a margin over the bench's count included).
pub const RUNS_HELD: u64 = 12;

/// Bytes per sample of one such run besides its values: its two per-sample
/// lists (24 bytes each) and their allocations' overhead (16 bytes each).
pub const RUN_SAMPLE_OVERHEAD: u64 = 80;

/// Bytes per sample and measured channel besides the runs: the measured
/// value (16), the residuals and their whitened copies (8 each, a few).
pub const PER_SAMPLE_CHANNEL: u64 = 64;

/// The bytes a discrepancy run on `samples` measured samples of `channels`
/// channels, for a robot of `guiders` guiders and `cables` cables, needs at
/// its peak (an estimate; see the module's figures).
pub fn workflow_bytes(samples: usize, channels: usize, guiders: usize, cables: usize) -> u64 {
    let per_run = guiders as u64 * 32 + cables as u64 * 16 + RUN_SAMPLE_OVERHEAD;
    let per_sample = RUNS_HELD * per_run + channels as u64 * PER_SAMPLE_CHANNEL;
    (samples as u64).saturating_mul(per_sample)
}

/// The memory available to a new process, bytes: `MemAvailable` of
/// `/proc/meminfo`. None when it cannot be read (not Linux, no /proc).
pub fn available_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    mem_available(&text)
}

/// `MemAvailable` of a `/proc/meminfo` text, bytes.
fn mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut words = line.split_whitespace().skip(1);
    let value: u64 = words.next()?.parse().ok()?;
    match words.next() {
        Some("kB") | None => value.checked_mul(1024),
        Some(_) => None,
    }
}

/// A run the machine cannot hold.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "the measured run has {samples} samples of {channels} channels: the workflow would need about {} of memory, but {} is available: expected a run of at most about {max_samples} samples (a lower sample rate: resample the measured file, or a shorter run)",
    gib(*needed),
    gib(*available)
)]
pub struct TooLarge {
    pub samples: usize,
    pub channels: usize,
    /// Bytes the run would need (estimated).
    pub needed: u64,
    /// Bytes available.
    pub available: u64,
    /// Most samples of as many channels that fit.
    pub max_samples: u64,
}

/// Bytes as GiB (or MiB below 1 GiB), for messages.
fn gib(b: u64) -> String {
    let g = b as f64 / (1u64 << 30) as f64;
    if g >= 1.0 {
        format!("{g:.1} GiB")
    } else {
        format!("{:.0} MiB", b as f64 / (1u64 << 20) as f64)
    }
}

/// Refuses a run on `m` for a robot of `guiders` guiders and `cables`
/// cables that needs more than `available` bytes (None: unknown, every run
/// passes).
pub fn check_fits(
    m: &Measured,
    guiders: usize,
    cables: usize,
    available: Option<u64>,
) -> Result<(), TooLarge> {
    let (samples, channels) = (m.times.len(), m.channels.len());
    let needed = workflow_bytes(samples, channels, guiders, cables);
    match available {
        Some(available) if needed > available => {
            let per_sample = workflow_bytes(1, channels, guiders, cables).max(1);
            Err(TooLarge {
                samples,
                channels,
                needed,
                available,
                max_samples: available / per_sample,
            })
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::discrepancy::measured::{Channel, Quantity};

    fn measured(samples: usize, channels: usize) -> Measured {
        Measured {
            times: (0..samples).map(|k| k as f64 * 1e-3).collect(),
            channels: (0..channels)
                .map(|i| Channel {
                    guider: 5,
                    quantity: [Quantity::X, Quantity::Y, Quantity::Z][i % 3],
                    values: vec![Some(0.0); samples],
                    resolution: None,
                })
                .collect(),
        }
    }

    /// The estimate for the bench's run (5 guiders, 3 cables, 3 channels):
    /// 12 runs of 5·32 + 3·16 + 80 = 288 bytes and 3·64 bytes per sample,
    /// 3648 bytes per sample (reference: that sum by hand).
    #[test]
    fn the_estimate_is_the_documented_sum() {
        assert_eq!(workflow_bytes(1, 3, 5, 3), 3648);
        assert_eq!(workflow_bytes(1_000_000, 3, 5, 3), 3_648_000_000);
        assert_eq!(workflow_bytes(usize::MAX, 3, 5, 3), u64::MAX);
    }

    /// A run refused when it needs more than the available memory (the
    /// figure injected), with the sizes and what would fit; passed when it
    /// fits or when the available memory is unknown.
    #[test]
    fn a_run_larger_than_the_available_memory_is_refused() {
        let m = measured(1000, 3);
        // 1000 samples need 3.648 MB.
        let e = check_fits(&m, 5, 3, Some(3_000_000)).expect_err("too large");
        assert_eq!(e.needed, 3_648_000);
        assert_eq!(e.max_samples, 822);
        let msg = e.to_string();
        assert!(msg.contains("1000 samples of 3 channels"), "{msg}");
        assert!(msg.contains("at most about 822 samples"), "{msg}");
        check_fits(&m, 5, 3, Some(3_648_000)).expect("exactly fits");
        check_fits(&m, 5, 3, None).expect("unknown: not checked");
    }

    /// `MemAvailable` is read in kB from a meminfo text (reference: a
    /// Linux /proc/meminfo excerpt); a text without it gives None.
    #[test]
    fn mem_available_is_read_from_meminfo() {
        let text = "MemTotal:       16318412 kB\nMemFree:          512000 kB\nMemAvailable:    8123456 kB\n";
        assert_eq!(mem_available(text), Some(8_123_456 * 1024));
        assert_eq!(mem_available("MemTotal: 1 kB\n"), None);
        assert_eq!(mem_available("MemAvailable: lots kB\n"), None);
    }
}
