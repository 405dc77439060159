//! A set of golden images checked together, so that one run reports every
//! image that differs (each with its rendered, expected and difference PNGs,
//! by `voxray_core::image::check_golden`), not just the first.

use std::path::{Path, PathBuf};
use voxray_core::image::{check_golden, Tolerance};
use voxray_core::Image;

/// Golden images checked as a set: `check` each, then `finish` fails once,
/// naming every image that differed.
pub struct Goldens {
    dir: PathBuf,
    failures_dir: PathBuf,
    tol: Tolerance,
    failures: Vec<String>,
    checked: usize,
}

/// Whether this run (re)writes the goldens (`VOXRAY_BLESS=1`).
pub fn blessing() -> bool {
    std::env::var("VOXRAY_BLESS").as_deref() == Ok("1")
}

impl Goldens {
    /// Goldens `<dir>/<name>.png`, failures written to `failures_dir`
    /// (a test's `CARGO_TARGET_TMPDIR`/golden-failures).
    pub fn new(dir: impl AsRef<Path>, failures_dir: impl AsRef<Path>, tol: Tolerance) -> Goldens {
        Goldens {
            dir: dir.as_ref().to_path_buf(),
            failures_dir: failures_dir.as_ref().to_path_buf(),
            tol,
            failures: Vec::new(),
            checked: 0,
        }
    }

    /// The golden file of `name`: `<dir>/<name>.png`.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(format!("{name}.png"))
    }

    /// Compares `image` with the golden `name`, printing how close it came;
    /// a difference past the tolerance is kept for `finish`.
    pub fn check(&mut self, name: &str, image: &Image) {
        self.checked += 1;
        match check_golden(image, &self.path(name), &self.failures_dir, self.tol) {
            Ok(_) if blessing() => println!("{name}: blessed"),
            Ok(c) => println!(
                "{name}: largest difference {}/255, {:.4}% of pixels past {}/255, mean {:.5}",
                c.max_delta,
                c.share_over * 100.0,
                self.tol.channel_delta,
                c.mean_abs
            ),
            Err(e) => self.failures.push(e),
        }
    }

    /// Fails with every difference found, if any.
    pub fn finish(self) {
        assert!(self.checked > 0, "no golden image was checked");
        assert!(
            self.failures.is_empty(),
            "{} of {} golden images differ:\n{}",
            self.failures.len(),
            self.checked,
            self.failures.join("\n")
        );
    }
}
