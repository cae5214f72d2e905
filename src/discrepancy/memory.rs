//! The memory a discrepancy run will need, estimated before it starts from
//! the measured run's size, what it measures and the search's size, against
//! the memory this machine has available: a run too large is refused up
//! front rather than failing, or swapping, hours in.
//!
//! What the workflow holds per sample (`cargo bench --bench
//! discrepancy_memory` measures it):
//! - up to about a dozen runs sampled at the measured times at once (the
//!   nominal run, its coarse correction, the base and augmented runs, the
//!   time-shifted nominal, the partial-window rerun's own, one being made
//!   per worker), each only the measured guiders' [x, y, z, θ] (32 bytes
//!   each) and the measured cables' [length, tension] (16 bytes each);
//! - per measured value, one screening column entry (4 bytes, single
//!   precision) per parameter searched, library and dictionary;
//! - per measured value, the value itself and a few residual vectors.
//!
//! The constants are upper bounds of those counts; the estimate is scaled
//! by the allocator's overhead (peak resident set over live heap bytes,
//! 1.4 in the bench).

use super::measured::Measured;

/// Runs sampled at the measured times that the workflow holds at once, at
/// most (a margin over the bench's count included).
pub const RUNS_HELD: u64 = 12;

/// Bytes per measured value and screening column.
pub const PER_COLUMN: u64 = 4;

/// Bytes per measured value besides the runs and the columns: the
/// measured value (16), the residuals and their whitened copies (8 each, a
/// few).
pub const PER_SAMPLE_CHANNEL: u64 = 64;

/// Resident bytes per live heap byte (the allocator's overhead), as a
/// ratio of integers: 7/5.
pub const OVERHEAD: (u64, u64) = (7, 5);

/// What a run holds per sample: the measured guiders and cables, the
/// measured channels, the screening columns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size {
    /// Samples (rows).
    pub samples: usize,
    /// Measured channels.
    pub channels: usize,
    /// Guiders with a measured channel.
    pub guiders: usize,
    /// Cables with a measured channel.
    pub cables: usize,
    /// Screening columns ([`crate::discrepancy::workflow::screening_columns`]).
    pub columns: usize,
}

impl Size {
    /// The size of a run on `m` with `columns` screening columns.
    pub fn of(m: &Measured, columns: usize) -> Self {
        let mut guiders: Vec<usize> = Vec::new();
        let mut cables: Vec<usize> = Vec::new();
        for c in &m.channels {
            let list = if c.quantity.is_cable() {
                &mut cables
            } else {
                &mut guiders
            };
            if !list.contains(&c.guider) {
                list.push(c.guider);
            }
        }
        Self {
            samples: m.times.len(),
            channels: m.channels.len(),
            guiders: guiders.len(),
            cables: cables.len(),
            columns,
        }
    }
}

/// The bytes a discrepancy run of `size` needs at its peak (an estimate;
/// see the module's figures).
pub fn workflow_bytes(size: &Size) -> u64 {
    let per_run = size.guiders as u64 * 32 + size.cables as u64 * 16;
    let per_cell = size.columns as u64 * PER_COLUMN + PER_SAMPLE_CHANNEL;
    let per_sample = RUNS_HELD * per_run + size.channels as u64 * per_cell;
    (size.samples as u64)
        .saturating_mul(per_sample)
        .saturating_mul(OVERHEAD.0)
        / OVERHEAD.1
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
    "the measured run has {samples} samples of {channels} channels: the workflow would need about {} of memory, but {} is available: expected a run of at most about {max_samples} samples (a lower sample rate: resample the measured file, or a shorter run; fewer candidate effects, or no discovery, need less)",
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

/// Refuses a run of `size` that needs more than `available` bytes (None:
/// unknown, every run passes).
pub fn check_fits(size: &Size, available: Option<u64>) -> Result<(), TooLarge> {
    let needed = workflow_bytes(size);
    match available {
        Some(available) if needed > available => {
            let per_sample = workflow_bytes(&Size {
                samples: 1,
                ..*size
            })
            .max(1);
            Err(TooLarge {
                samples: size.samples,
                channels: size.channels,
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

    /// The estimate for the bench's run (the top guider's 3 channels, 42
    /// columns): 12 runs of 32 bytes and 3 · (42 · 4 + 64) bytes per
    /// sample, 1080, times 7/5: 1512 (reference: that sum by hand).
    #[test]
    fn the_estimate_is_the_documented_sum() {
        let size = |samples| Size {
            samples,
            channels: 3,
            guiders: 1,
            cables: 0,
            columns: 42,
        };
        assert_eq!(workflow_bytes(&size(1)), 1512);
        assert_eq!(workflow_bytes(&size(1_000_000)), 1_512_000_000);
        assert_eq!(workflow_bytes(&size(usize::MAX)), u64::MAX / 5);
        let m = measured(10, 3);
        assert_eq!(Size::of(&m, 42), size(10), "one guider, three channels");
    }

    /// A run refused when it needs more than the available memory (the
    /// figure injected), with the sizes and what would fit; passed when it
    /// fits or when the available memory is unknown.
    #[test]
    fn a_run_larger_than_the_available_memory_is_refused() {
        let m = measured(1000, 3);
        let size = Size::of(&m, 42);
        // 1000 samples need 1.512 MB.
        let e = check_fits(&size, Some(1_000_000)).expect_err("too large");
        assert_eq!(e.needed, 1_512_000);
        assert_eq!(e.max_samples, 661);
        let msg = e.to_string();
        assert!(msg.contains("1000 samples of 3 channels"), "{msg}");
        assert!(msg.contains("at most about 661 samples"), "{msg}");
        check_fits(&size, Some(1_512_000)).expect("exactly fits");
        check_fits(&size, None).expect("unknown: not checked");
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
