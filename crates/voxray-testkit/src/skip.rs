//! Prerequisites a machine may lack. A test asks for one; where it is
//! missing the test prints why it skips and returns, unless an environment
//! variable (set by `.ci/run`) says the prerequisite is required, which makes
//! its absence a failure.

use std::fmt::Display;
use std::path::PathBuf;

/// Set to 1 where a GPU adapter must exist (CI, with lavapipe).
pub const REQUIRE_GPU: &str = "VOXRAY_REQUIRE_GPU";
/// Set to 1 where `xvfb-run` must exist.
pub const REQUIRE_XVFB: &str = "VOXRAY_REQUIRE_XVFB";
/// Set to 1 where the shared data must be found.
pub const REQUIRE_SHARED_DATA: &str = "VOXRAY_REQUIRE_SHARED_DATA";

/// Whether the environment variable `flag` is 1.
pub fn required(flag: &str) -> bool {
    std::env::var(flag).as_deref() == Ok("1")
}

/// A prerequisite is missing for `reason`: panics when `flag` is 1, else
/// prints that the test skips.
pub fn missing(flag: &str, reason: impl Display) {
    if required(flag) {
        panic!("{flag}=1 but {reason}");
    }
    eprintln!("skipping: {reason}");
}

/// The GPU context that `make` opens (`voxray_gpu::GpuContext::new`), or
/// None with a printed reason; a failure when `VOXRAY_REQUIRE_GPU=1`.
pub fn gpu<T, E: Display>(make: impl FnOnce() -> Result<T, E>) -> Option<T> {
    available(REQUIRE_GPU, "no GPU adapter", make)
}

/// What `make` gives, or None with "`what`: the error" printed (a failure
/// when `flag` is 1).
pub fn available<T, E: Display>(
    flag: &str,
    what: &str,
    make: impl FnOnce() -> Result<T, E>,
) -> Option<T> {
    match make() {
        Ok(c) => Some(c),
        Err(e) => {
            missing(flag, format_args!("{what}: {e}"));
            None
        }
    }
}

/// The shared data folder (`voxray_core::shared_data_dir`: `VOXRAY_SHARED_DATA`,
/// else `../shared/data` beside the workspace), or None with a printed
/// reason. A `VOXRAY_SHARED_DATA` that names no folder is always a failure:
/// someone meant the data to be there.
pub fn shared_data() -> Option<PathBuf> {
    if let Some(d) = voxray_core::shared_data_dir() {
        return Some(d);
    }
    if let Ok(p) = std::env::var("VOXRAY_SHARED_DATA") {
        panic!("VOXRAY_SHARED_DATA={p} is not a folder");
    }
    missing(
        REQUIRE_SHARED_DATA,
        "shared data not found (set VOXRAY_SHARED_DATA to the shared/data folder)",
    );
    None
}

/// The shared volume `volumes/<name>.nrrd`, or None with a printed reason
/// where the shared data is missing. A shared folder without that volume is
/// a failure.
pub fn shared_volume(name: &str) -> Option<PathBuf> {
    let p = shared_data()?.join("volumes").join(format!("{name}.nrrd"));
    assert!(p.is_file(), "the shared data has no {}", p.display());
    Some(p)
}

/// Whether `program` is on the PATH; where it is not, prints why the test
/// skips (a failure when `flag` is 1). `hint` says where to get it.
pub fn program(program: &str, flag: &str, hint: &str) -> bool {
    let found = std::process::Command::new("sh")
        .args(["-c", &format!("command -v {program}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        missing(flag, format_args!("{program} is not installed ({hint})"));
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    const NEVER_SET: &str = "VOXRAY_TESTKIT_NEVER_SET";

    #[test]
    fn a_missing_prerequisite_skips_unless_required() {
        assert_eq!(available(NEVER_SET, "x", || Err::<(), _>("none")), None);
        assert_eq!(available(NEVER_SET, "x", || Ok::<_, String>(3)), Some(3));
        assert!(program("sh", NEVER_SET, "coreutils"));
        assert!(!program("voxray-no-such-program", NEVER_SET, "nowhere"));
    }

    #[test]
    #[should_panic(expected = "VOXRAY_TESTKIT_REQUIRED=1 but no adapter: none")]
    fn a_required_prerequisite_fails() {
        std::env::set_var("VOXRAY_TESTKIT_REQUIRED", "1");
        available("VOXRAY_TESTKIT_REQUIRED", "no adapter", || {
            Err::<(), _>("none")
        });
    }
}
