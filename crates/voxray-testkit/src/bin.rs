//! Running the `voxray` binary (or another program) from a test and checking
//! how it ended: success, or a failure with a message and without a panic.

use std::process::{Command, Output, Stdio};

/// The `voxray` binary (or any command-line program) as tests run it: with no
/// standard input, checking the outcome. Tests in voxray-cli make one with
/// `Bin::new(env!("CARGO_BIN_EXE_voxray"))`.
#[derive(Clone, Copy, Debug)]
pub struct Bin(&'static str);

/// Bytes a program wrote, as text (lossy).
pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

impl Bin {
    /// The program at `path` (for voxray, `env!("CARGO_BIN_EXE_voxray")`).
    pub const fn new(path: &'static str) -> Bin {
        Bin(path)
    }

    /// The program's path.
    pub fn path(&self) -> &'static str {
        self.0
    }

    /// A command for the program with `args` and no standard input, to add
    /// environment variables to before running it. What it derives and
    /// keeps (pyramids of raw files) goes to a cache folder under the
    /// temporary folder unless `VOXRAY_CACHE_DIR` names one, never into the
    /// user's own.
    pub fn command(&self, args: &[&str]) -> Command {
        let mut c = Command::new(self.0);
        c.args(args).stdin(Stdio::null());
        if std::env::var_os("VOXRAY_CACHE_DIR").is_none() {
            c.env(
                "VOXRAY_CACHE_DIR",
                std::env::temp_dir().join("voxray-test-cache"),
            );
        }
        c
    }

    /// Runs the program with `args`; its output, whatever the exit.
    pub fn run(&self, args: &[&str]) -> Output {
        self.command(args)
            .output()
            .unwrap_or_else(|e| panic!("cannot run {}: {e}", self.0))
    }

    /// Runs the program with `args`, killing it if it runs past `limit` (the
    /// test then fails, naming the hang, and leaves no process behind).
    pub fn run_within(&self, args: &[&str], limit: std::time::Duration) -> Output {
        let mut child = self
            .command(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot run {}: {e}", self.0));
        let start = std::time::Instant::now();
        while child
            .try_wait()
            .expect("the child can be waited for")
            .is_none()
        {
            if start.elapsed() > limit {
                let _ = child.kill();
                let _ = child.wait();
                panic!("{} {args:?} did not return within {limit:?}", self.0);
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        child.wait_with_output().expect("the child's output")
    }

    /// Runs the program, which must succeed without a panic; returns stdout.
    pub fn ok(&self, args: &[&str]) -> String {
        succeeded(&format!("{args:?}"), &self.run(args))
    }

    /// Runs the program, which must fail with an exit code (not a signal, not
    /// a panic's 101), say "error" on stderr and contain each of `needles`
    /// there. Returns stderr.
    pub fn fails(&self, args: &[&str], needles: &[&str]) -> String {
        failed(&format!("{args:?}"), &self.run(args), needles)
    }
}

/// `Bin::ok`'s checks of a finished run (`what` names it in messages).
pub fn succeeded(what: &str, out: &Output) -> String {
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(
        out.status.success(),
        "{what} failed ({}):\nstdout: {stdout}\nstderr: {stderr}",
        out.status
    );
    assert!(!stderr.contains("panicked"), "{what} panicked: {stderr}");
    stdout
}

/// `Bin::fails`'s checks of a finished run (`what` names it in messages).
pub fn failed(what: &str, out: &Output, needles: &[&str]) -> String {
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(
        !out.status.success(),
        "{what} should fail:\nstdout: {stdout}\nstderr: {stderr}"
    );
    assert!(
        !stderr.contains("panicked") && !stdout.contains("panicked"),
        "{what} panicked: {stderr}"
    );
    assert_ne!(
        out.status.code(),
        Some(101),
        "{what} exited as from a panic: {stderr}"
    );
    assert!(
        out.status.code().is_some(),
        "{what} was killed by a signal: {stderr}"
    );
    assert!(
        stderr.to_lowercase().contains("error"),
        "{what}: stderr should say error: {stderr}"
    );
    for n in needles {
        assert!(
            stderr.contains(n),
            "{what}: stderr should contain '{n}': {stderr}"
        );
    }
    stderr
}

#[cfg(test)]
mod tests {
    use super::*;

    const SH: Bin = Bin::new("sh");

    #[test]
    fn ok_returns_stdout_and_fails_returns_stderr() {
        assert_eq!(SH.ok(&["-c", "echo hi"]), "hi\n");
        let e = SH.fails(&["-c", "echo 'error: no' >&2; exit 3"], &["no"]);
        assert!(e.contains("error: no"));
    }

    #[test]
    #[should_panic(expected = "exited as from a panic")]
    fn exit_101_is_a_panic() {
        SH.fails(&["-c", "echo error >&2; exit 101"], &[]);
    }

    #[test]
    #[should_panic(expected = "should contain 'missing'")]
    fn a_missing_needle_fails() {
        SH.fails(&["-c", "echo error >&2; exit 1"], &["missing"]);
    }
}
