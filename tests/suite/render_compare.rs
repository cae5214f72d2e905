//! The snapshot comparison itself, on synthetic images (no adapter needed).

use image::{Rgba, RgbaImage};
use srcbot::render::{CompareError, Tolerance, assert_snapshot, compare_images};

fn flat(w: u32, h: u32, v: u8) -> RgbaImage {
    RgbaImage::from_pixel(w, h, Rgba([v, v, v, 255]))
}

#[test]
fn render_compare_threshold_and_share() {
    let tol = Tolerance::default();
    let a = flat(100, 100, 100);
    // Small shading differences everywhere are tolerated.
    let b = flat(100, 100, 100 + tol.channel_threshold);
    assert!(compare_images(&b, &a, &tol).matches);
    // A few very different pixels (edge flips) are tolerated ...
    let mut c = a.clone();
    for x in 0..20 {
        c.put_pixel(x, 0, Rgba([255, 0, 0, 255]));
    }
    let r = compare_images(&c, &a, &tol);
    assert_eq!(r.differing_pixels, 20);
    assert!(r.matches);
    // ... but not a region.
    for x in 0..100 {
        c.put_pixel(x, 1, Rgba([255, 0, 0, 255]));
    }
    assert!(!compare_images(&c, &a, &tol).matches);
}

#[test]
fn render_compare_writes_new_and_diff_on_failure() {
    let dir = std::env::temp_dir().join(format!("srcbot-compare-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let reference = dir.join("thing.png");
    flat(32, 32, 10).save(&reference).unwrap();
    let tol = Tolerance::default();
    // Matching: Ok, no side files.
    assert!(assert_snapshot(&flat(32, 32, 12), &reference, &tol).is_ok());
    assert!(!dir.join("thing.new.png").exists());
    // Mismatch: Err, .new.png and .diff.png written next to the reference.
    if std::env::var("UPDATE_SNAPSHOTS").is_err() {
        let err = assert_snapshot(&flat(32, 32, 200), &reference, &tol).unwrap_err();
        assert!(matches!(err, CompareError::Mismatch { .. }), "{err}");
        assert!(dir.join("thing.new.png").exists());
        assert!(dir.join("thing.diff.png").exists());
        // Missing reference: Err naming UPDATE_SNAPSHOTS.
        let err = assert_snapshot(&flat(8, 8, 0), &dir.join("missing.png"), &tol).unwrap_err();
        assert!(err.to_string().contains("UPDATE_SNAPSHOTS"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
