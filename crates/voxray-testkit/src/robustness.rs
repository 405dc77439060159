//! The renderers' robustness property, shared by the CPU's and the GPU's
//! tests: for random cases (`arbitrary::case`), every call returns within a
//! time limit with an image of the asked size (finite pixels, alpha in
//! [0, 1]) or an error, never a panic or a hang; and a renderer renders
//! exactly what `RenderSettings::resolve_frame` accepts (save for errors of
//! its own that the caller allows, such as a device's limits).

use crate::arbitrary::{self, Case};
use crate::timeout::{within, Outcome};
use proptest::test_runner::{TestCaseError, TestRunner};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use voxray_core::{Camera, Error, Image, RenderSettings, View, Volume};

/// How to run the property.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// Cases (`PROPTEST_CASES` overrides).
    pub cases: u32,
    /// The time one call may take.
    pub limit: Duration,
    /// A valid case's image is made smaller until it takes at most this
    /// many samples (`Case::within_budget`), so the limit is far above the
    /// work of any valid case and only a hang comes near it.
    pub budget: u64,
}

/// A renderer as the property calls it.
pub trait Render:
    Fn(&Volume, &RenderSettings, &Camera, u32, u32) -> voxray_core::Result<Image>
{
}
impl<F: Fn(&Volume, &RenderSettings, &Camera, u32, u32) -> voxray_core::Result<Image>> Render
    for F
{
}

enum Verdict {
    Rendered,
    /// Refused, as `resolve_frame` does, or for a reason of the renderer's own.
    Refused {
        own: bool,
        message: String,
    },
}

/// One case: the camera made as the case says (where `orbit` or `look_at`
/// refuses it, the default view, so that the settings and the size are
/// still tried), then `resolve_frame` and the renderer, all on a timed thread.
fn run_case(
    case: Case,
    limit: Duration,
    render: Arc<dyn Render + Send + Sync>,
    may_refuse: fn(&Error) -> bool,
) -> Result<Verdict, String> {
    let Case {
        volume,
        settings,
        camera,
        width,
        height,
    } = case;
    let outcome = within(limit, move || {
        let cam = camera.build(&volume, width, height).unwrap_or_else(|_| {
            Camera::orbit(volume.box_size(), &View::default(), 1.0)
                .expect("the default view of a valid volume")
        });
        let valid = settings.resolve_frame(&volume, &cam, width, height);
        let rendered = render(&volume, &settings, &cam, width, height);
        (valid.map(|_| ()), rendered)
    });
    match outcome {
        Outcome::Returned((valid, Ok(img)), _) => {
            if let Err(e) = valid {
                return Err(format!("rendered what resolve_frame refuses ({e})"));
            }
            if (img.width, img.height) != (width, height)
                || img.pixels.len() as u64 != width as u64 * height as u64
            {
                return Err(format!(
                    "asked for {width}×{height}, got {}×{} ({} pixels)",
                    img.width,
                    img.height,
                    img.pixels.len()
                ));
            }
            if let Some(p) = img
                .pixels
                .iter()
                .find(|p| p.iter().any(|c| !c.is_finite()) || !(0.0..=1.0).contains(&p[3]))
            {
                return Err(format!(
                    "a pixel with a channel that is not a number, or alpha outside [0, 1]: {p:?}"
                ));
            }
            Ok(Verdict::Rendered)
        }
        Outcome::Returned((valid, Err(e)), _) => match valid {
            Err(_) => Ok(Verdict::Refused {
                own: false,
                message: e.to_string(),
            }),
            Ok(()) if may_refuse(&e) => Ok(Verdict::Refused {
                own: true,
                message: e.to_string(),
            }),
            Ok(()) => Err(format!(
                "resolve_frame accepts it, the renderer refuses: {e}"
            )),
        },
        Outcome::Panicked(m) => Err(format!("panicked: {m}")),
        Outcome::TimedOut(t) => Err(format!("no answer within {t:?}: a hang")),
    }
}

/// Runs the property on `render`, printing how many cases rendered and why
/// the others were refused; panics with proptest's smallest failing case.
/// `may_refuse` tells which errors of the renderer's own (where
/// `resolve_frame` accepts the frame) are allowed.
pub fn check(
    what: &str,
    options: Options,
    render: impl Render + Send + Sync + 'static,
    may_refuse: fn(&Error) -> bool,
) {
    let render: Arc<dyn Render + Send + Sync> = Arc::new(render);
    let tally = Mutex::new((0usize, BTreeMap::<(bool, String), usize>::new()));
    let start = Instant::now();
    let mut runner = TestRunner::new(arbitrary::config(options.cases));
    let result = runner.run(&arbitrary::case(), |case| {
        let case = case.within_budget(options.budget);
        match run_case(case, options.limit, render.clone(), may_refuse) {
            Ok(Verdict::Rendered) => tally.lock().unwrap().0 += 1,
            Ok(Verdict::Refused { own, message }) => {
                // By the message's words before its first number or colon.
                let key: String = message
                    .chars()
                    .take_while(|c| !c.is_ascii_digit() && *c != ':')
                    .collect();
                *tally.lock().unwrap().1.entry((own, key)).or_default() += 1;
            }
            Err(e) => return Err(TestCaseError::fail(e)),
        }
        Ok(())
    });
    let (rendered, refused) = tally.into_inner().unwrap();
    let cases = runner.config().cases;
    let refused_total = refused.values().sum::<usize>();
    println!(
        "{what}: {cases} cases, {} calls (with any shrinking) in {:.1} s: {rendered} rendered, {refused_total} refused",
        rendered + refused_total,
        start.elapsed().as_secs_f64(),
    );
    for ((own, why), n) in &refused {
        let by = if *own { " (the renderer's own)" } else { "" };
        println!("  {n:5} × {}…{by}", why.trim_end());
    }
    if let Err(e) = result {
        panic!("{what}: {e}");
    }
    assert!(
        rendered >= cases as usize / 10,
        "{what}: only {rendered} of {cases} cases rendered: too few for the test to mean much"
    );
}
