//! Snapshot comparison of rendered images against reference PNGs.
//!
//! A pixel *differs* when any of its R, G, B, A channels differs from the
//! reference by more than [`Tolerance::channel_threshold`]; the comparison
//! fails when the share of differing pixels exceeds
//! [`Tolerance::max_differing_fraction`].
//!
//! # Why these tolerances
//!
//! References are made with lavapipe (Mesa's software Vulkan rasteriser).
//! Images are **not** bit-identical across rasterisers:
//! - shading is computed in `f32` by LLVM-compiled code (lavapipe) or by a GPU
//!   shader compiler; fused multiply-adds, `pow` approximations and
//!   interpolation order differ, giving errors of a few LSBs per channel in
//!   smooth regions. The per-channel threshold (default 24 of 255) absorbs those,
//!   while a colour change of anything we draw (a guider recoloured, a cable
//!   slack vs taut, locked vs compliant chambers) is far above it.
//! - edges differ: multisample positions, coverage rules and line
//!   rasterisation differ between lavapipe versions and GPUs, so a pixel on a
//!   silhouette may be fully one colour on one and blended on another. These
//!   pixels do exceed the threshold. With 4x MSAA a single flipped sample
//!   changes a pixel by a quarter of the edge contrast, so only steep edges
//!   where a sample lies almost exactly on the edge count; that is a handful
//!   of pixels per image. The default share (0.2 %, 154 pixels of a 320x240
//!   image) leaves room for those while a moved guider, a few degrees of extra
//!   bend or one missing cable (about 0.45 % of a 320x240 image) change more
//!   (the `render_snapshots` tests check that such changes *are* caught).
//! - grid lines are drawn light, so that a line pixel with half coverage
//!   differs from the background by less than the threshold: line
//!   rasterisation, the least specified part, hardly counts.
//! - compare on the same kind of adapter where possible: the tests pick
//!   lavapipe first (`AdapterPreference::Software`).
//!
//! # Workflow
//!
//! On failure the new image is written as `<name>.new.png` and a diff image
//! (differing pixels red over a faded reference) as `<name>.diff.png` next to
//! the reference; both are git-ignored. With `UPDATE_SNAPSHOTS=1` the
//! reference is (re)written instead and the comparison passes.

use std::path::{Path, PathBuf};

use image::{Rgba, RgbaImage};

/// Environment variable that makes [`assert_snapshot`] rewrite references.
pub const UPDATE_ENV: &str = "UPDATE_SNAPSHOTS";

/// How different two images may be and still match.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// A pixel differs when any channel differs by more than this (0..=255).
    pub channel_threshold: u8,
    /// Largest allowed share of differing pixels (0..=1).
    pub max_differing_fraction: f64,
}

impl Default for Tolerance {
    /// 24/255 per channel, 0.2 % of the pixels; see the module docs for why.
    fn default() -> Self {
        Self {
            channel_threshold: 24,
            max_differing_fraction: 0.002,
        }
    }
}

/// The result of comparing two images.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// Pixels over the channel threshold.
    pub differing_pixels: u64,
    /// All pixels.
    pub total_pixels: u64,
    /// The largest channel difference seen (0..=255).
    pub max_channel_difference: u8,
    /// Whether the images match under the tolerance used.
    pub matches: bool,
}

impl Comparison {
    /// Share of differing pixels (0..=1).
    pub fn differing_fraction(&self) -> f64 {
        self.differing_pixels as f64 / self.total_pixels.max(1) as f64
    }
}

/// Errors of snapshot comparison.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// The reference could not be read.
    #[error(
        "cannot read reference {path}: {source} (run with {UPDATE_ENV}=1 to create it; the new image is at {new})"
    )]
    MissingReference {
        /// Reference path.
        path: PathBuf,
        /// Where the new image was written.
        new: PathBuf,
        /// The decode error.
        source: image::ImageError,
    },
    /// The image sizes differ.
    #[error("size mismatch for {path}: reference {reference:?}, new {new:?}")]
    SizeMismatch {
        /// Reference path.
        path: PathBuf,
        /// Reference size.
        reference: (u32, u32),
        /// New size.
        new: (u32, u32),
    },
    /// Too many pixels differ.
    #[error(
        "{path}: {} of {} pixels ({:.3} %) differ by more than {} (max channel difference {}); allowed {:.3} %. \
         See {new} and {diff}; run with {UPDATE_ENV}=1 to accept",
        comparison.differing_pixels, comparison.total_pixels, comparison.differing_fraction() * 100.0,
        tolerance.channel_threshold, comparison.max_channel_difference,
        tolerance.max_differing_fraction * 100.0, new = new.display(), diff = diff.display(), path = path.display()
    )]
    Mismatch {
        /// Reference path.
        path: PathBuf,
        /// Where the new image was written.
        new: PathBuf,
        /// Where the diff image was written.
        diff: PathBuf,
        /// The measured difference.
        comparison: Comparison,
        /// The tolerance applied.
        tolerance: Tolerance,
    },
    /// Writing an image failed.
    #[error("cannot write {path}: {err}")]
    Write {
        /// Path written.
        path: PathBuf,
        /// The encode / IO error (in the message, not a separate source).
        err: image::ImageError,
    },
}

/// Compares two images of the same size under `tolerance`.
///
/// # Panics
/// If the sizes differ (check first; [`assert_snapshot`] does).
pub fn compare_images(new: &RgbaImage, reference: &RgbaImage, tolerance: &Tolerance) -> Comparison {
    assert_eq!(
        new.dimensions(),
        reference.dimensions(),
        "image sizes differ"
    );
    let mut differing = 0u64;
    let mut max_diff = 0u8;
    for (a, b) in new.pixels().zip(reference.pixels()) {
        let d = channel_difference(a, b);
        max_diff = max_diff.max(d);
        if d > tolerance.channel_threshold {
            differing += 1;
        }
    }
    let total = new.width() as u64 * new.height() as u64;
    let fraction = differing as f64 / total.max(1) as f64;
    Comparison {
        differing_pixels: differing,
        total_pixels: total,
        max_channel_difference: max_diff,
        matches: fraction <= tolerance.max_differing_fraction,
    }
}

fn channel_difference(a: &Rgba<u8>, b: &Rgba<u8>) -> u8 {
    a.0.iter()
        .zip(b.0.iter())
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap_or(0)
}

/// A diff image: differing pixels in red, others a faded grey of the reference.
pub fn diff_image(new: &RgbaImage, reference: &RgbaImage, tolerance: &Tolerance) -> RgbaImage {
    RgbaImage::from_fn(new.width(), new.height(), |x, y| {
        let a = new.get_pixel(x, y);
        let b = reference.get_pixel(x, y);
        if channel_difference(a, b) > tolerance.channel_threshold {
            Rgba([255, 0, 0, 255])
        } else {
            let l = (b.0[0] as u32 + b.0[1] as u32 + b.0[2] as u32) / 3;
            let l = (128 + l / 2) as u8;
            Rgba([l, l, l, 255])
        }
    })
}

/// `dir/name.png` -> `dir/name.<suffix>.png`.
fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!("{stem}.{suffix}.png"))
}

fn save(img: &RgbaImage, path: &Path) -> Result<(), CompareError> {
    if let Some(dir) = path.parent() {
        let _ = std::fs::create_dir_all(dir);
    }
    img.save(path).map_err(|err| CompareError::Write {
        path: path.to_path_buf(),
        err,
    })
}

/// Compares `new` with the reference PNG at `reference_path`.
///
/// - `UPDATE_SNAPSHOTS=1` (or `true`): writes `new` as the reference, returns Ok.
/// - match: removes stale `.new.png`/`.diff.png`, returns the comparison.
/// - mismatch / missing reference: writes `<name>.new.png` (and `<name>.diff.png`), returns Err.
pub fn assert_snapshot(
    new: &RgbaImage,
    reference_path: &Path,
    tolerance: &Tolerance,
) -> Result<Comparison, CompareError> {
    let new_path = sibling(reference_path, "new");
    let diff_path = sibling(reference_path, "diff");
    let update =
        std::env::var(UPDATE_ENV).is_ok_and(|v| v == "1" || v.eq_ignore_ascii_case("true"));
    if update {
        save(new, reference_path)?;
        let _ = std::fs::remove_file(&new_path);
        let _ = std::fs::remove_file(&diff_path);
        return Ok(Comparison {
            differing_pixels: 0,
            total_pixels: new.width() as u64 * new.height() as u64,
            max_channel_difference: 0,
            matches: true,
        });
    }
    let reference = match image::open(reference_path) {
        Ok(img) => img.to_rgba8(),
        Err(source) => {
            save(new, &new_path)?;
            return Err(CompareError::MissingReference {
                path: reference_path.to_path_buf(),
                new: new_path,
                source,
            });
        }
    };
    if reference.dimensions() != new.dimensions() {
        save(new, &new_path)?;
        return Err(CompareError::SizeMismatch {
            path: reference_path.to_path_buf(),
            reference: reference.dimensions(),
            new: new.dimensions(),
        });
    }
    let comparison = compare_images(new, &reference, tolerance);
    if comparison.matches {
        let _ = std::fs::remove_file(&new_path);
        let _ = std::fs::remove_file(&diff_path);
        Ok(comparison)
    } else {
        save(new, &new_path)?;
        save(&diff_image(new, &reference, tolerance), &diff_path)?;
        Err(CompareError::Mismatch {
            path: reference_path.to_path_buf(),
            new: new_path,
            diff: diff_path,
            comparison,
            tolerance: *tolerance,
        })
    }
}
