//! A call with a time limit: run on a thread of its own, so that a panic is
//! caught and told apart from a result, and a call that does not return in
//! time is reported instead of hanging the test (the thread is left running;
//! the test fails anyway).

use std::sync::mpsc;
use std::time::{Duration, Instant};

/// How a call run by `within` ended.
#[derive(Debug)]
pub enum Outcome<T> {
    /// It returned this, after this long.
    Returned(T, Duration),
    /// It panicked with this message.
    Panicked(String),
    /// It had not returned when the limit ran out.
    TimedOut(Duration),
}

/// Runs `f` on a new thread and waits at most `limit` for it.
pub fn within<T: Send + 'static>(
    limit: Duration,
    f: impl FnOnce() -> T + Send + 'static,
) -> Outcome<T> {
    let (tx, rx) = mpsc::channel();
    let start = Instant::now();
    std::thread::Builder::new()
        .name("timed call".into())
        .spawn(move || {
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
            let _ = tx.send(r);
        })
        .expect("cannot start a thread");
    match rx.recv_timeout(limit) {
        Ok(Ok(v)) => Outcome::Returned(v, start.elapsed()),
        Ok(Err(payload)) => Outcome::Panicked(panic_message(payload.as_ref())),
        Err(mpsc::RecvTimeoutError::Timeout) => Outcome::TimedOut(limit),
        Err(mpsc::RecvTimeoutError::Disconnected) => {
            Outcome::Panicked("the thread ended without a result".into())
        }
    }
}

/// The text of a panic's payload (`panic!` with a message gives a String or a &str).
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn returns_panics_and_timeouts_are_told_apart() {
        let limit = Duration::from_secs(5);
        assert!(matches!(within(limit, || 7), Outcome::Returned(7, _)));
        match within(limit, || -> u8 { panic!("boom {}", 1) }) {
            Outcome::Panicked(m) => assert_eq!(m, "boom 1"),
            o => panic!("{o:?}"),
        }
        let o = within(Duration::from_millis(50), || {
            std::thread::sleep(Duration::from_secs(2))
        });
        assert!(matches!(o, Outcome::TimedOut(_)), "{o:?}");
    }
}
