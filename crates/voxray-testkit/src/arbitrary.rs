//! Proptest strategies for the renderers' robustness tests: every field of
//! `RenderSettings`, orbit views, cameras built field by field or by
//! `look_at`, image sizes and small volumes of every scalar type, each value
//! mostly ordinary and now and then nasty (NaN, ±∞, ±0, subnormal, tiny,
//! huge, negative, reversed windows, degenerate vectors).
//!
//! A [`Case`] is one call of a renderer. How nasty its values are is drawn
//! per case, so that some cases are valid throughout (and render) while
//! others break one field or many (and must give an error).

use proptest::prelude::*;
use proptest::strategy::{BoxedStrategy, Union};
use proptest::test_runner::{Config, RngSeed};
use voxray_core::tf::{ColorPoint, OpacityPoint};
use voxray_core::{
    Camera, Interpolation, Mode, Phong, Projection, RenderSettings, Result, ScalarType,
    TransferFunction, Vec3, View, Volume, VoxelData,
};

/// The seed the robustness tests use unless `PROPTEST_RNG_SEED` says
/// otherwise: the same cases on every run, so a failure in CI is one anybody
/// can repeat.
pub const SEED: u64 = 0x766f_7872_6179;

/// A proptest configuration of `cases` cases (`PROPTEST_CASES` overrides),
/// the fixed seed (`PROPTEST_RNG_SEED` overrides), no failure files, and a
/// bounded shrink (each shrinking step of a hang costs a time-out).
pub fn config(cases: u32) -> Config {
    let env = Config::default();
    Config {
        cases: if std::env::var("PROPTEST_CASES").is_ok() {
            env.cases
        } else {
            cases
        },
        rng_seed: match env.rng_seed {
            RngSeed::Random => RngSeed::Fixed(SEED),
            s => s,
        },
        failure_persistence: None,
        max_shrink_iters: 32,
        ..env
    }
}

/// Values that break arithmetic: NaN, ±∞, ±0, the extremes, subnormals,
/// tiny, huge and negative numbers, and any bit pattern at all.
pub fn nasty_f32() -> BoxedStrategy<f32> {
    prop_oneof![
        3 => prop::sample::select(vec![
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -0.0,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            1e-45,
            1e-30,
            -1e-30,
            1e-7,
            1e30,
            -1e30,
            1e10,
            -1e10,
            16_777_217.0,
            -1.0,
            -0.5,
            1.0 + f32::EPSILON,
            1e6,
        ]),
        1 => any::<f32>(),
    ]
    .boxed()
}

/// `typical` most of the time; a nasty value with weight `nasty` (of 16 for
/// the typical one; 0 never).
fn or_nasty(typical: impl Strategy<Value = f32> + 'static, nasty: u32) -> BoxedStrategy<f32> {
    if nasty == 0 {
        typical.boxed()
    } else {
        Union::new_weighted(vec![(16, typical.boxed()), (nasty, nasty_f32())]).boxed()
    }
}

fn vec3(c: BoxedStrategy<f32>) -> impl Strategy<Value = Vec3> {
    (c.clone(), c.clone(), c).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// A value window: ordinary, zero-width, reversed (lo > hi), or nasty ends.
fn range(nasty: u32) -> BoxedStrategy<Option<(f32, f32)>> {
    let end = || or_nasty(-300.0f32..300.0, nasty);
    prop_oneof![
        2 => Just(None),
        4 => (end(), end()).prop_map(|(a, b)| Some((a.min(b), a.max(b)))),
        1 => end().prop_map(|a| Some((a, a))),
        1 => (end(), end()).prop_map(|(a, b)| Some((a.max(b), a.min(b)))),
    ]
    .boxed()
}

fn unit(nasty: u32) -> BoxedStrategy<f32> {
    or_nasty(
        prop_oneof![8 => 0.0f32..=1.0, 1 => Just(0.0), 1 => Just(1.0), 1 => -0.1f32..1.1],
        nasty,
    )
}

fn color(nasty: u32) -> impl Strategy<Value = [f32; 3]> {
    (unit(nasty), unit(nasty), unit(nasty)).prop_map(|(r, g, b)| [r, g, b])
}

/// A transfer function: none, a preset, or points of any kind (unsorted,
/// none at all, outside [0, 1], nasty).
fn transfer_function(nasty: u32) -> BoxedStrategy<Option<TransferFunction>> {
    let x = move || or_nasty(-0.2f32..1.2, nasty);
    let colors = prop::collection::vec(
        (x(), color(nasty)).prop_map(|(x, rgb)| ColorPoint { x, rgb }),
        0..4,
    );
    let opacity = prop::collection::vec(
        (x(), unit(nasty), unit(nasty), unit(nasty)).prop_map(|(x, alpha, midpoint, sharpness)| {
            OpacityPoint {
                x,
                alpha,
                midpoint,
                sharpness,
            }
        }),
        0..4,
    );
    prop_oneof![
        3 => Just(None),
        2 => prop::sample::select(voxray_core::tf::preset_names())
            .prop_map(voxray_core::tf::preset),
        2 => (colors, opacity).prop_map(|(colors, opacity)| Some(TransferFunction {
            name: "random".into(),
            colors,
            opacity,
        })),
    ]
    .boxed()
}

/// Render settings with every field drawn; `nasty` weighs the nasty values
/// of each number against 16 for an ordinary one.
pub fn settings(nasty: u32) -> impl Strategy<Value = RenderSettings> {
    let step = or_nasty(
        prop_oneof![
            6 => 0.2f32..3.0,
            2 => 0.01f32..0.2,
            1 => 3.0f32..1000.0,
            1 => prop::sample::select(vec![
                voxray_core::settings::MIN_STEP,
                voxray_core::settings::MAX_STEP,
                0.009_999,
                1000.001,
            ]),
        ],
        nasty,
    );
    let modes = (
        prop::sample::select(Mode::ALL.to_vec()),
        prop::sample::select(vec![
            Interpolation::Linear,
            Interpolation::Nearest,
            Interpolation::Cubic,
        ]),
        step,
        range(nasty),
        range(nasty),
        transfer_function(nasty),
        any::<bool>(),
        or_nasty(prop_oneof![4 => 0.2f32..4.0, 1 => 4.0f32..1001.0], nasty),
        or_nasty(prop_oneof![3 => 0.5f32..=1.0, 1 => 0.0f32..0.5], nasty),
    );
    let phong = (
        or_nasty(0.0f32..1.5, nasty),
        or_nasty(0.0f32..1.5, nasty),
        or_nasty(0.0f32..1.5, nasty),
        or_nasty(
            prop_oneof![4 => 1.0f32..200.0, 1 => 0.0f32..10_001.0],
            nasty,
        ),
    )
        .prop_map(|(ambient, diffuse, specular, shininess)| Phong {
            ambient,
            diffuse,
            specular,
            shininess,
        });
    let rest = (
        any::<bool>(),
        phong,
        prop::option::of(or_nasty(-300.0f32..300.0, nasty)),
        prop::option::of(color(nasty)),
        color(nasty),
        prop::option::of(any::<u64>()),
        any::<bool>(),
    );
    // Mostly none or a few clip planes, sometimes more than the 6 allowed,
    // zero normals among them; mostly no crop box, else one inside any
    // volume (every axis has 2 voxels at least) or one past its edges.
    let coordinate = || or_nasty(prop_oneof![4 => -1.0f32..1.0, 1 => prop::sample::select(vec![0.0f32])], nasty);
    let plane = (coordinate(), coordinate(), coordinate(), or_nasty(-100.0f32..100.0, nasty))
        .prop_map(|(x, y, z, d)| [x, y, z, d]);
    let planes = prop_oneof![
        6 => Just(Vec::new()),
        3 => prop::collection::vec(plane.clone(), 1..=2),
        1 => prop::collection::vec(plane, 6..=8),
    ];
    let inside = (0.0f32..0.5, 0.2f32..0.5).prop_map(|(lo, w)| (lo, lo + w));
    let index = || or_nasty(prop_oneof![4 => 0.0f32..40.0, 1 => -5.0f32..300.0], nasty);
    let crop = prop_oneof![
        6 => Just(None),
        2 => [inside.clone(), inside.clone(), inside].prop_map(Some),
        1 => [(index(), index()), (index(), index()), (index(), index())].prop_map(Some),
    ];
    // Pre-integration builds a table per step (tens of milliseconds): now and then.
    let clip = (planes, crop, prop::bool::weighted(0.1), any::<bool>());
    (modes, rest, clip).prop_map(
        |(
            (
                mode,
                interpolation,
                step,
                window,
                clip_range,
                transfer_function,
                opacity_correction,
                alpha_exponent,
                early_termination,
            ),
            (shade, phong, iso_value, iso_color, background, jitter, empty_space_skipping),
            (clip_planes, crop, preintegrated, cap),
        )| RenderSettings {
            mode,
            interpolation,
            step,
            window,
            clip_range,
            transfer_function,
            opacity_correction,
            alpha_exponent,
            early_termination,
            shade,
            preintegrated,
            phong,
            iso_value,
            iso_color,
            background,
            jitter,
            empty_space_skipping,
            clip_planes,
            crop: crop.map(|c| c.map(|(a, b)| [a, b])),
            cap,
            // Channels need a renderer that holds several (tests/channels.rs).
            channels: Vec::new(),
        },
    )
}

/// An orbit view: any angle (the poles included), zoom and field of view.
pub fn view(nasty: u32) -> impl Strategy<Value = View> {
    (
        or_nasty(
            prop_oneof![4 => -720.0f32..720.0, 1 => prop::sample::select(vec![0.0, 90.0, -90.0, 180.0, 1e6])],
            nasty,
        ),
        or_nasty(
            prop_oneof![4 => -180.0f32..180.0, 1 => prop::sample::select(vec![90.0, -90.0, 89.999, 270.0])],
            nasty,
        ),
        or_nasty(
            prop_oneof![4 => 0.2f32..5.0, 1 => prop::sample::select(vec![0.001, 1000.0, 0.0009, 1001.0])],
            nasty,
        ),
        prop::sample::select(vec![Projection::Perspective, Projection::Orthographic]),
        or_nasty(
            prop_oneof![4 => 5.0f32..120.0, 1 => prop::sample::select(vec![1.0, 179.0, 0.5, 180.0])],
            nasty,
        ),
        prop::option::of(prop::sample::select(voxray_core::PatientView::ALL.to_vec())),
    )
        .prop_map(|(azimuth, elevation, zoom, projection, fov, anatomical)| View {
            azimuth,
            elevation,
            zoom,
            projection,
            fov,
            anatomical,
        })
}

/// How a case's camera is made.
#[derive(Clone, Debug)]
pub enum CameraSpec {
    /// `Camera::for_volume` (the orbit camera, or with `view.anatomical` the
    /// patient-space one) at the image's aspect or at `aspect`.
    Orbit {
        /// The view: azimuth, elevation, zoom, projection, side of the patient.
        view: View,
        /// Width / height; None: the image's own.
        aspect: Option<f32>,
    },
    /// `Camera::look_at`.
    LookAt {
        /// The eye, in world units.
        eye: Vec3,
        /// The point looked at.
        focal: Vec3,
        /// The view up (need not be perpendicular to the view).
        up: Vec3,
        /// Vertical field of view in degrees.
        fov: f32,
    },
    /// A camera struct built field by field: whatever its values.
    Fields(Camera),
}

impl CameraSpec {
    /// The camera for `volume` in a `width`×`height` image (an error where
    /// `orbit` or `look_at` refuses the values; a `Fields` camera is passed on
    /// as it is, for the renderer to refuse).
    pub fn build(&self, volume: &Volume, width: u32, height: u32) -> Result<Camera> {
        match *self {
            // `for_volume`: the patient-space views too (`view.anatomical`).
            CameraSpec::Orbit { view, aspect } => Camera::for_volume(
                volume,
                &view,
                aspect.unwrap_or(width as f32 / height as f32),
            ),
            CameraSpec::LookAt {
                eye,
                focal,
                up,
                fov,
            } => Camera::look_at(eye, focal, up, fov),
            CameraSpec::Fields(c) => Ok(c),
        }
    }
}

/// A unit vector of any direction (axis-aligned ones more often).
fn direction() -> impl Strategy<Value = Vec3> {
    prop_oneof![
        3 => (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0)
            .prop_filter("not zero", |(x, y, z)| x * x + y * y + z * z > 1e-3)
            .prop_map(|(x, y, z)| Vec3::new(x, y, z).normalize()),
        1 => prop::sample::select(vec![
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, -1.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
        ]),
    ]
}

/// A camera struct: an orthonormal basis (valid), a basis with one vector
/// spoiled (zero, parallel to another, unnormalised, nasty), or vectors of
/// any kind; an eye near or far; any image-plane scale.
fn camera_fields(nasty: u32) -> impl Strategy<Value = Camera> {
    let coord = || or_nasty(-50.0f32..50.0, nasty.max(1));
    let eye = prop_oneof![
        4 => vec3(coord()),
        1 => prop::sample::select(vec![Vec3::splat(1e14), Vec3::splat(-1e15), Vec3::new(1e30, 0.0, 0.0)]),
    ];
    let basis = || {
        (direction(), direction()).prop_filter_map("parallel", |(f, a)| {
            let r = f.cross(a);
            (r.length() > 1e-2).then(|| {
                let r = r.normalize();
                (f, r, r.cross(f))
            })
        })
    };
    let any_vec = || vec3(or_nasty(-2.0f32..2.0, nasty.max(1)));
    let spoiled =
        (basis(), 0..3usize, 0..4usize, any_vec()).prop_map(|((f, r, u), which, how, v)| {
            let mut b = [f, r, u];
            b[which] = match how {
                0 => Vec3::ZERO,
                1 => b[(which + 1) % 3],
                2 => b[which] * 1.01,
                _ => v,
            };
            (b[0], b[1], b[2])
        });
    let vectors = prop_oneof![
        4 => basis(),
        2 => spoiled,
        1 => (any_vec(), any_vec(), any_vec()),
    ];
    (
        eye,
        vectors,
        prop::sample::select(vec![Projection::Perspective, Projection::Orthographic]),
        or_nasty(
            prop_oneof![4 => 0.05f32..2.0, 1 => 2.0f32..100.0],
            nasty.max(1),
        ),
    )
        .prop_map(
            |(eye, (forward, right, up), projection, half_height)| Camera {
                eye,
                forward,
                right,
                up,
                projection,
                half_height,
            },
        )
}

/// A camera made any of the three ways.
pub fn camera(nasty: u32) -> impl Strategy<Value = CameraSpec> {
    let aspect = prop_oneof![
        6 => Just(None),
        1 => prop::option::of(or_nasty(0.1f32..10.0, nasty.max(1))),
    ];
    let coord = || or_nasty(-30.0f32..30.0, nasty);
    prop_oneof![
        5 => (view(nasty), aspect).prop_map(|(view, aspect)| CameraSpec::Orbit { view, aspect }),
        1 => (vec3(coord()), vec3(coord()), vec3(coord()), or_nasty(5.0f32..120.0, nasty))
            .prop_map(|(eye, focal, up, fov)| CameraSpec::LookAt { eye, focal, up, fov }),
        2 => camera_fields(nasty).prop_map(CameraSpec::Fields),
    ]
}

/// One side of an image: 0, 1, small, odd, a few hundred, the largest
/// allowed, just past it, and absurd.
pub fn image_side() -> impl Strategy<Value = u32> {
    prop_oneof![
        12 => 1u32..=48,
        4 => (0u32..150).prop_map(|k| 2 * k + 1),
        4 => 49u32..=320,
        1 => Just(1u32),
        1 => prop::sample::select(vec![
            0,
            voxray_core::settings::MAX_IMAGE_SIDE,
            voxray_core::settings::MAX_IMAGE_SIDE + 1,
            100_000,
            u32::MAX,
        ]),
    ]
}

/// A small volume: 2×2×2 to 9×7×5 voxels of any scalar type, values over
/// the type's whole range (floats with NaN and ∞ now and then), spacing
/// anisotropic (ratios up to 100) at any scale from 1e-20 to 1e9.
pub fn volume() -> impl Strategy<Value = Volume> {
    let dims = (2usize..=9, 2usize..=7, 2usize..=5);
    let ratio = || prop_oneof![2 => Just(1.0f64), 3 => 0.1f64..10.0];
    let scale = prop_oneof![
        6 => Just(1.0f64),
        1 => prop::sample::select(vec![1e-20, 1e-3, 1e3, 1e9]),
    ];
    let spacing = (ratio(), ratio(), ratio(), scale).prop_map(|(a, b, c, s)| [a * s, b * s, c * s]);
    let ty = prop::sample::select(ScalarType::ALL.to_vec());
    (dims, spacing, ty).prop_flat_map(|((x, y, z), spacing, ty)| {
        let n = x * y * z;
        voxels(ty, n).prop_map(move |data| {
            Volume::new(
                format!("case-{}", ty.short_name()),
                [x, y, z],
                spacing,
                data,
            )
            .expect("a valid small volume")
        })
    })
}

fn voxels(ty: ScalarType, n: usize) -> BoxedStrategy<VoxelData> {
    use prop::collection::vec;
    let f64s = || {
        prop_oneof![
            12 => -1e3f64..1e3,
            1 => nasty_f32().prop_map(|v| v as f64),
            1 => prop::sample::select(vec![f64::MAX, f64::MIN, 1e300, f64::NAN]),
        ]
    };
    match ty {
        ScalarType::I8 => vec(any::<i8>(), n)
            .prop_map(|v| VoxelData::I8(v.into()))
            .boxed(),
        ScalarType::U8 => vec(any::<u8>(), n)
            .prop_map(|v| VoxelData::U8(v.into()))
            .boxed(),
        ScalarType::I16 => vec(any::<i16>(), n)
            .prop_map(|v| VoxelData::I16(v.into()))
            .boxed(),
        ScalarType::U16 => vec(any::<u16>(), n)
            .prop_map(|v| VoxelData::U16(v.into()))
            .boxed(),
        ScalarType::I32 => vec(any::<i32>(), n)
            .prop_map(|v| VoxelData::I32(v.into()))
            .boxed(),
        ScalarType::U32 => vec(any::<u32>(), n)
            .prop_map(|v| VoxelData::U32(v.into()))
            .boxed(),
        ScalarType::F32 => vec(prop_oneof![12 => -1e3f32..1e3, 1 => nasty_f32()], n)
            .prop_map(|v| VoxelData::F32(v.into()))
            .boxed(),
        ScalarType::F64 => vec(f64s(), n)
            .prop_map(|v| VoxelData::F64(v.into()))
            .boxed(),
    }
}

/// One call of a renderer.
#[derive(Clone, Debug)]
pub struct Case {
    /// The volume rendered (small, of any scalar type; see `volume`).
    pub volume: Volume,
    /// The settings, valid or not.
    pub settings: RenderSettings,
    /// How the camera is made.
    pub camera: CameraSpec,
    /// Image width in pixels (0 and oversized included).
    pub width: u32,
    /// Image height in pixels (0 and oversized included).
    pub height: u32,
}

/// Cases of every kind: a third with ordinary values only, a third with a
/// nasty value now and then (1 in 17 per number), a third with many (1 in 3).
pub fn case() -> impl Strategy<Value = Case> {
    prop_oneof![Just(0u32), Just(1u32), Just(8u32)].prop_flat_map(|nasty| {
        (
            volume(),
            settings(nasty),
            camera(nasty),
            image_side(),
            image_side(),
        )
            .prop_map(|(volume, settings, camera, width, height)| Case {
                volume,
                settings,
                camera,
                width,
                height,
            })
    })
}

impl Case {
    /// The samples this frame may take at most, where its settings and
    /// image size are valid: pixels × the per-ray cap (`Resolved::max_samples`).
    pub fn sample_bound(&self) -> Option<u64> {
        voxray_core::settings::check_image_size(self.width, self.height).ok()?;
        let r = self.settings.resolve(&self.volume).ok()?;
        Some(self.width as u64 * self.height as u64 * r.max_samples as u64)
    }

    /// The case with its image made smaller (keeping its shape roughly)
    /// until a valid frame takes at most `budget` samples, so that a time
    /// limit tells a hang from much work. A case the settings refuse is kept
    /// as it is, absurd sizes included.
    pub fn within_budget(mut self, budget: u64) -> Case {
        while let Some(n) = self.sample_bound() {
            if n <= budget || (self.width == 1 && self.height == 1) {
                break;
            }
            if self.width >= self.height {
                self.width = self.width.div_ceil(2);
            } else {
                self.height = self.height.div_ceil(2);
            }
        }
        self
    }
}
