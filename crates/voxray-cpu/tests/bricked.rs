//! The bricked CPU raycaster: at level 0 the dense renderer's bytes in every
//! mode (bricks of several sizes, voxel types, anisotropic and non-cubic
//! grids, nearest and trilinear, shading, jitter, skipping on and off, from
//! memory and from an OME-Zarr folder); coarser levels keep a slab's opacity
//! and line integral; the level rule and the memory budget pick the level.

use std::sync::Arc;
use voxray_core::bricks::{self, BrickCache, BrickGrid, BrickSource, VolumeSource};
use voxray_core::{
    Camera, Interpolation, Mode, Projection, RenderSettings, View, Volume, VoxelData,
};
use voxray_cpu::bricked::{BrickedRenderer, LevelChoice};
use voxray_cpu::CpuRenderer;

fn bits(p: &[[f32; 4]]) -> Vec<u32> {
    p.iter().flat_map(|c| c.map(f32::to_bits)).collect()
}

/// A non-cubic field with structure at several scales and empty corners.
fn volumes() -> Vec<Volume> {
    let dims = [37, 29, 44];
    let f = |i: usize, j: usize, k: usize| {
        let (x, y, z) = (
            i as f32 / 36.0 - 0.5,
            j as f32 / 28.0 - 0.5,
            k as f32 / 43.0 - 0.5,
        );
        let r = (x * x + y * y + z * z).sqrt();
        let v = (1.0 - 2.0 * r).max(0.0) * (0.6 + 0.4 * (9.0 * x).sin() * (7.0 * z).cos());
        v.clamp(0.0, 1.0)
    };
    let mut u8s = Vec::new();
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                u8s.push((f(i, j, k) * 255.0).round() as u8);
            }
        }
    }
    let with = |name: &str, data: VoxelData, spacing: [f64; 3]| {
        Volume::new(name, dims, spacing, data).unwrap()
    };
    vec![
        with("u8", VoxelData::U8(u8s.clone().into()), [1.0; 3]),
        with(
            "u8 anisotropic",
            VoxelData::U8(u8s.clone().into()),
            [0.8, 1.3, 0.6],
        ),
        with(
            "u16",
            VoxelData::U16(
                u8s.iter()
                    .map(|&x| x as u16 * 200)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            [1.0; 3],
        ),
        with(
            "f32",
            VoxelData::F32(
                u8s.iter()
                    .map(|&x| x as f32 * 0.37 - 9.0)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            [1.0, 1.0, 1.5],
        ),
    ]
}

fn settings() -> Vec<RenderSettings> {
    let tf = voxray_core::tf::preset("ct-bone");
    let mut out = Vec::new();
    for mode in Mode::ALL {
        for (shade, jitter, skipping, interp) in [
            (false, None, true, Interpolation::Linear),
            (true, Some(3), true, Interpolation::Linear),
            (false, None, false, Interpolation::Linear),
            (true, None, true, Interpolation::Nearest),
        ] {
            out.push(RenderSettings {
                mode,
                shade: shade && mode == Mode::Composite,
                jitter,
                empty_space_skipping: skipping,
                interpolation: interp,
                transfer_function: if mode == Mode::Composite {
                    tf.clone()
                } else {
                    None
                },
                step: if jitter.is_some() { 0.37 } else { 0.5 },
                ..RenderSettings::default()
            });
        }
    }
    out
}

fn cameras(volume: &Volume, w: u32, h: u32) -> Vec<Camera> {
    [
        (30.0, 20.0, Projection::Perspective),
        (200.0, -35.0, Projection::Orthographic),
    ]
    .into_iter()
    .map(|(azimuth, elevation, projection)| {
        Camera::for_volume(
            volume,
            &View {
                azimuth,
                elevation,
                projection,
                ..View::default()
            },
            w as f32 / h as f32,
        )
        .unwrap()
    })
    .collect()
}

#[test]
fn level_zero_gives_the_dense_bytes_in_every_mode() {
    let (w, h) = (45, 37);
    for volume in volumes() {
        let volume = Arc::new(volume);
        let dense = CpuRenderer::new(volume.clone()).unwrap();
        for edge in [8, 16, 64] {
            let source = Arc::new(VolumeSource::new(volume.clone(), 8));
            let bricked =
                BrickedRenderer::new(source, Arc::new(BrickCache::new(1 << 30)), edge).unwrap();
            for cam in cameras(&volume, w, h) {
                for s in settings() {
                    let a = dense.render(&s, &cam, w, h).unwrap();
                    let b = bricked
                        .render(&s, &cam, w, h, LevelChoice::Fixed(0), &|_, _| {})
                        .unwrap();
                    assert_eq!(b.level, 0);
                    assert!(
                        bits(&a.image.pixels) == bits(&b.rendered.image.pixels),
                        "{} bricks of {edge}: {:?} shade {} jitter {:?} skipping {} {:?}: differs from the dense image",
                        volume.name,
                        s.mode,
                        s.shade,
                        s.jitter,
                        s.empty_space_skipping,
                        s.interpolation
                    );
                    assert_eq!(
                        a.stats.evaluated, b.rendered.stats.evaluated,
                        "the same samples are taken"
                    );
                    assert!(
                        a.image.pixels.iter().any(|p| p[3] > 0.0),
                        "an empty picture"
                    );
                }
            }
        }
    }
}

#[test]
fn bricks_hold_the_blocks_of_the_dense_volume() {
    for volume in volumes() {
        let volume = Arc::new(volume);
        let dense = voxray_core::blocks::Blocks::new(&volume).unwrap();
        for edge in [8, 16, 24] {
            let source = VolumeSource::new(volume.clone(), 8);
            let grid = BrickGrid::new(volume.dims, edge).unwrap();
            let held: Vec<_> = (0..grid.len())
                .map(|id| Arc::new(bricks::load_brick(&source, 0, &grid, id).unwrap()))
                .collect();
            let b = voxray_core::blocks::Blocks::from_bricks(&grid, volume.scalar_type(), &held)
                .unwrap();
            assert_eq!(b.count, dense.count);
            assert_eq!(b.min, dense.min, "{} edge {edge}", volume.name);
            assert_eq!(b.max, dense.max);
            assert_eq!(b.zero, dense.zero);
        }
    }
}

/// A constant volume seen straight along z: the composite opacity is
/// 1 − (1 − α)^thickness and the X-ray integral value × thickness at every
/// level, since each level steps by its own voxel size and the correction
/// counts that step in level 0's unit steps.
#[test]
fn a_slab_keeps_its_opacity_and_integral_at_every_level() {
    let dims = [40, 40, 33];
    let volume = Arc::new(
        Volume::new(
            "slab",
            dims,
            [1.0; 3],
            VoxelData::U8(vec![200u8; 40 * 40 * 33].into()),
        )
        .unwrap(),
    );
    let source = Arc::new(VolumeSource::new(volume.clone(), 8));
    assert!(source.levels().len() >= 3, "levels: {:?}", source.levels());
    let r = BrickedRenderer::new(source.clone(), Arc::new(BrickCache::new(1 << 30)), 16).unwrap();
    let cam = Camera::for_volume(
        &volume,
        &View {
            projection: Projection::Orthographic,
            ..View::default()
        },
        1.0,
    )
    .unwrap();
    let alpha = 0.05f32;
    let tf = voxray_testkit::scenes::flat_tf(alpha);
    let thickness = (dims[2] - 1) as f32;
    for level in 0..3 {
        for step in [0.5f32, 1.0, 0.7] {
            let composite = RenderSettings {
                mode: Mode::Composite,
                transfer_function: Some(tf.clone()),
                window: Some((0.0, 255.0)),
                step,
                early_termination: 1.0,
                ..RenderSettings::default()
            };
            let f = r
                .render(
                    &composite,
                    &cam,
                    9,
                    9,
                    LevelChoice::Fixed(level),
                    &|_, _| {},
                )
                .unwrap();
            let a = f.rendered.image.pixels[4 * 9 + 4][3];
            let want = 1.0 - (1.0 - alpha).powf(thickness);
            assert!(
                (a - want).abs() < 2e-4,
                "level {level} step {step}: opacity {a}, want {want}"
            );
            // The line integral 200 × thickness, shown through a window twice
            // as wide: grey 0.5.
            let xray = RenderSettings {
                mode: Mode::Xray,
                step,
                window: Some((0.0, 2.0 * 200.0 * thickness)),
                ..RenderSettings::default()
            };
            let f = r
                .render(&xray, &cam, 9, 9, LevelChoice::Fixed(level), &|_, _| {})
                .unwrap();
            let g = f.rendered.image.pixels[4 * 9 + 4][0];
            assert!(
                (g - 0.5).abs() < 1e-4,
                "level {level} step {step}: X-ray grey {g}, want 0.5"
            );
        }
    }
}

#[test]
fn the_level_rule_and_the_budget_pick_the_level() {
    let volume = Arc::new(voxray_core::synth::marschner_lobb(64).unwrap());
    let source: Arc<dyn BrickSource> = Arc::new(VolumeSource::new(volume.clone(), 8));
    let levels = source.levels().to_vec();
    assert_eq!(levels[1].dims, [32, 32, 32]);
    assert_eq!(levels[1].spacing, [2.0; 3]);
    assert_eq!(levels[1].offset, [0.5; 3]);
    let view = |zoom: f32| {
        Camera::for_volume(
            &volume,
            &View {
                zoom,
                ..View::default()
            },
            1.0,
        )
        .unwrap()
    };
    let big = Arc::new(BrickCache::new(1 << 30));
    let r = BrickedRenderer::new(source.clone(), big, 16).unwrap();
    let auto = LevelChoice::Auto { quality: 1.0 };
    // 64 voxels across 256 pixels: level 0; across 16 pixels: a coarse level.
    assert_eq!(r.choose_level(auto, &view(1.0), 256).unwrap(), 0);
    let small = r.choose_level(auto, &view(1.0), 16).unwrap();
    assert!(small >= 2, "16 pixels for 64 voxels chose level {small}");
    // Quality 2 asks for finer voxels than quality 1.
    let q2 = r
        .choose_level(LevelChoice::Auto { quality: 2.0 }, &view(1.0), 16)
        .unwrap();
    assert!(q2 < small);
    // A budget below level 0's bricks: auto goes coarser, a fixed level 0 is refused.
    let tight = Arc::new(BrickCache::new((r.level_bytes(1) + 1) as usize));
    let r2 = BrickedRenderer::new(source.clone(), tight.clone(), 16).unwrap();
    assert_eq!(r2.choose_level(auto, &view(1.0), 256).unwrap(), 1);
    let e = r2
        .choose_level(LevelChoice::Fixed(0), &view(1.0), 256)
        .unwrap_err()
        .to_string();
    assert!(e.contains("memory budget"), "{e}");
    let e = r2
        .choose_level(LevelChoice::Fixed(9), &view(1.0), 256)
        .unwrap_err()
        .to_string();
    assert!(e.contains("levels 0 to"), "{e}");
    // Drawing level 1 then level 2 stays within the budget: level 1's bricks are dropped.
    let s = RenderSettings::default();
    r2.render(&s, &view(1.0), 32, 32, LevelChoice::Fixed(1), &|_, _| {})
        .unwrap();
    r2.render(&s, &view(1.0), 32, 32, LevelChoice::Fixed(2), &|_, _| {})
        .unwrap();
    let st = tight.stats();
    assert!(st.bytes <= tight.budget(), "{st:?}");
    assert!(st.evictions > 0, "{st:?}");
    // Drawn again, level 2 is read from the cache.
    let again = r2
        .render(&s, &view(1.0), 32, 32, LevelChoice::Fixed(2), &|_, _| {})
        .unwrap();
    assert_eq!(again.loaded, 0);
}

#[test]
fn a_coarse_level_looks_like_the_volume() {
    // Not the same bytes (it is a smaller volume), but the same picture: the
    // mean difference of a MIP of level 1 against level 0 stays small.
    let volume = Arc::new(voxray_core::synth::marschner_lobb(48).unwrap());
    let source = Arc::new(VolumeSource::new(volume.clone(), 8));
    let r = BrickedRenderer::new(source, Arc::new(BrickCache::new(1 << 30)), 16).unwrap();
    let cam = Camera::for_volume(&volume, &View::default(), 1.0).unwrap();
    for mode in [Mode::Mip, Mode::Composite, Mode::Xray] {
        let s = RenderSettings {
            mode,
            ..RenderSettings::default()
        };
        let a = r
            .render(&s, &cam, 48, 48, LevelChoice::Fixed(0), &|_, _| {})
            .unwrap()
            .rendered
            .image;
        let b = r
            .render(&s, &cam, 48, 48, LevelChoice::Fixed(1), &|_, _| {})
            .unwrap()
            .rendered
            .image;
        let d = voxray_testkit::images::mean_abs_u8(&a.to_rgba8(), &b.to_rgba8());
        assert!(
            d < 12.0,
            "{mode:?}: level 1 differs from level 0 by {d} on average"
        );
        assert!(d > 0.0, "{mode:?}: level 1 cannot be level 0's bytes");
    }
}

#[test]
fn bricks_read_from_ome_zarr_give_the_dense_bytes() {
    use voxray_core::formats::zarr;
    let volume = Arc::new(volumes().remove(1));
    let dir = std::env::temp_dir().join(format!("voxray-bricked-{}.ome.zarr", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    zarr::write(
        &dir,
        &volume,
        &zarr::WriteOptions {
            chunk: 12,
            coarsest: 8,
            ..zarr::WriteOptions::default()
        },
    )
    .unwrap();
    let source = Arc::new(bricks::ZarrSource::open(&dir, &Default::default()).unwrap());
    let mem = VolumeSource::new(volume.clone(), 8);
    assert_eq!(source.levels().len(), mem.levels().len());
    for (a, b) in source.levels().iter().zip(mem.levels()) {
        assert_eq!(a.dims, b.dims);
        assert_eq!(a.spacing, b.spacing);
        for k in 0..3 {
            assert!((a.offset[k] - b.offset[k]).abs() < 1e-12, "{a:?} {b:?}");
        }
    }
    assert_eq!(
        source.read_level(1).unwrap().data,
        mem.read_level(1).unwrap().data
    );
    let dense = CpuRenderer::new(volume.clone()).unwrap();
    let r = BrickedRenderer::new(source, Arc::new(BrickCache::new(1 << 30)), 16).unwrap();
    let (w, h) = (40, 30);
    for cam in cameras(&volume, w, h) {
        // The defaults come from level 0's statistics, which voxray's writer
        // keeps in the image's attributes: the same defaults as the dense volume's.
        for s in settings() {
            let a = dense.render(&s, &cam, w, h).unwrap();
            let b = r
                .render(&s, &cam, w, h, LevelChoice::Fixed(0), &|_, _| {})
                .unwrap();
            assert!(
                bits(&a.image.pixels) == bits(&b.rendered.image.pixels),
                "{:?}: differs",
                s.mode
            );
        }
    }
    // A box outside the level is an error naming the folder.
    let e = bricks::ZarrSource::open(&dir, &Default::default())
        .unwrap()
        .read_box(0, [30, 0, 0], [10, 2, 2])
        .unwrap_err()
        .to_string();
    assert!(e.contains("does not lie inside"), "{e}");
    // Without the statistics (another writer's image) the defaults come from
    // the coarsest level; given settings still give the dense bytes.
    let attrs = dir.join(".zattrs");
    let mut j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&attrs).unwrap()).unwrap();
    j.as_object_mut().unwrap().remove("voxray");
    std::fs::write(&attrs, j.to_string()).unwrap();
    let source = Arc::new(bricks::ZarrSource::open(&dir, &Default::default()).unwrap());
    assert!(source.statistics().is_none());
    let r = BrickedRenderer::new(source, Arc::new(BrickCache::new(1 << 30)), 16).unwrap();
    let s = RenderSettings {
        mode: Mode::Composite,
        window: Some((20.0, 255.0)),
        ..RenderSettings::default()
    };
    let cam = &cameras(&volume, w, h)[0];
    let a = dense.render(&s, cam, w, h).unwrap();
    let b = r
        .render(&s, cam, w, h, LevelChoice::Fixed(0), &|_, _| {})
        .unwrap();
    assert!(bits(&a.image.pixels) == bits(&b.rendered.image.pixels));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A constant volume deep enough that the level rule's bands split every
/// ray: levels 0, 1 and 2 along one ray, each stepping by its own voxel
/// size, and still the opacity 1 − (1 − α)^(length / unit) and the X-ray
/// integral value × length of every ray, whatever the step; the band
/// boundaries cut each ray at a different distance.
#[test]
fn a_slab_across_level_boundaries_keeps_its_opacity_and_integral() {
    let volume = Arc::new(voxray_testkit::scenes::constant(
        "deep slab",
        [24, 24, 65],
        200,
    ));
    let source = Arc::new(VolumeSource::new(volume.clone(), 4));
    let r = BrickedRenderer::new(source, Arc::new(BrickCache::new(1 << 30)), 16).unwrap();
    let cam = voxray_testkit::scenes::axis_camera(&volume, 20.0);
    let (w, h) = (9u32, 9u32);
    let auto = LevelChoice::Auto { quality: 1.0 };
    let plan = r.plan(auto, &cam, h).unwrap();
    let levels: Vec<usize> = plan.iter().map(|b| b.level).collect();
    assert_eq!(levels, vec![0, 1, 2], "bands {plan:?}");
    // The boundaries lie inside the box's depth range [20, 84].
    assert!(plan[0].far > 20.0 && plan[1].far < 84.0, "{plan:?}");
    let alpha = 0.05f32;
    let tf = voxray_testkit::scenes::flat_tf(alpha);
    let box_size = volume.box_size();
    for step in [0.5f32, 1.0, 0.7] {
        let composite = RenderSettings {
            mode: Mode::Composite,
            transfer_function: Some(tf.clone()),
            window: Some((0.0, 255.0)),
            step,
            early_termination: 1.0,
            ..RenderSettings::default()
        };
        let f = r.render(&composite, &cam, w, h, auto, &|_, _| {}).unwrap();
        assert_eq!(f.bands, plan);
        let xray = RenderSettings {
            mode: Mode::Xray,
            step,
            window: Some((0.0, 2.0 * 200.0 * 64.0)),
            ..RenderSettings::default()
        };
        let x = r.render(&xray, &cam, w, h, auto, &|_, _| {}).unwrap();
        for py in 0..h {
            for px in 0..w {
                let (o, d) = cam.ray(px, py, w, h);
                let (t0, t1) =
                    voxray_core::math::ray_box(o, d, voxray_core::Vec3::ZERO, box_size).unwrap();
                let length = t1 - t0;
                let i = (py * w + px) as usize;
                let a = f.rendered.image.pixels[i][3];
                let want = 1.0 - (1.0 - alpha).powf(length);
                assert!(
                    (a - want).abs() < 3e-4,
                    "step {step}, pixel ({px}, {py}): opacity {a}, want {want}"
                );
                let g = x.rendered.image.pixels[i][0];
                let want = length / (2.0 * 64.0);
                assert!(
                    (g - want).abs() < 2e-4,
                    "step {step}, pixel ({px}, {py}): X-ray grey {g}, want {want}"
                );
            }
        }
    }
}

/// Bands of a real field: the picture of a deep view drawn from levels 0
/// to 2 by depth stays close to level 0's everywhere, and takes fewer
/// samples; the same inputs give the same bytes.
#[test]
fn a_banded_frame_looks_like_level_zero_with_fewer_samples() {
    let volume = Arc::new(voxray_core::synth::marschner_lobb(64).unwrap());
    let source = Arc::new(VolumeSource::new(volume.clone(), 8));
    let r = BrickedRenderer::new(source, Arc::new(BrickCache::new(1 << 30)), 16).unwrap();
    let cam = Camera::for_volume(&volume, &View::default(), 1.0).unwrap();
    // 64 voxels over 40 pixels: the near part at level 0, the far part coarser.
    let (w, h) = (40u32, 40u32);
    let auto = LevelChoice::Auto { quality: 1.6 };
    let plan = r.plan(auto, &cam, h).unwrap();
    assert!(plan.len() >= 2 && plan[0].level == 0, "bands {plan:?}");
    for mode in [Mode::Mip, Mode::Composite, Mode::Xray, Mode::Iso] {
        for shade in [false, true] {
            if shade && mode != Mode::Composite {
                continue;
            }
            let s = RenderSettings {
                mode,
                shade,
                ..RenderSettings::default()
            };
            let full = r
                .render(&s, &cam, w, h, LevelChoice::Fixed(0), &|_, _| {})
                .unwrap()
                .rendered;
            let banded = r.render(&s, &cam, w, h, auto, &|_, _| {}).unwrap().rendered;
            let again = r.render(&s, &cam, w, h, auto, &|_, _| {}).unwrap().rendered;
            assert_eq!(bits(&banded.image.pixels), bits(&again.image.pixels));
            let d = voxray_testkit::images::mean_abs_u8(
                &full.image.to_rgba8(),
                &banded.image.to_rgba8(),
            );
            assert!(
                d < 14.0,
                "{mode:?} shade {shade}: the banded frame differs from level 0 by {d} on average"
            );
            assert!(
                banded.stats.samples < full.stats.samples,
                "{mode:?}: {} samples banded, {} at level 0",
                banded.stats.samples,
                full.stats.samples
            );
        }
    }
}

/// The value ranges stored with a file (voxray's OME-Zarr writer), or kept
/// after a level was first read whole, tell a frame which bricks its
/// settings skip: those are never read, and the picture is still the dense
/// one's, byte for byte. Stored ranges that do not parse are passed over.
#[test]
fn stored_ranges_skip_empty_bricks_without_reading_them() {
    use voxray_core::formats::zarr;
    // A 64³ box, empty but for a ball of radius 10 near one corner.
    let dims = [64, 64, 64];
    let mut v = vec![0u8; 64 * 64 * 64];
    for k in 0..64 {
        for j in 0..64 {
            for i in 0..64 {
                let d = ((i as f32 - 15.0).powi(2)
                    + (j as f32 - 18.0).powi(2)
                    + (k as f32 - 14.0).powi(2))
                .sqrt();
                v[i + 64 * (j + 64 * k)] = ((10.0 - d).clamp(0.0, 1.0) * 200.0) as u8;
            }
        }
    }
    let volume = Arc::new(Volume::new("ball", dims, [1.0; 3], VoxelData::U8(v.into())).unwrap());
    let dir = std::env::temp_dir().join(format!("voxray-ranges-{}.ome.zarr", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    zarr::write(
        &dir,
        &volume,
        &zarr::WriteOptions {
            chunk: 16,
            coarsest: 16,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(dir.join(zarr::RANGES_DIR).join("0.ranges").is_file());
    let dense = CpuRenderer::new(volume.clone()).unwrap();
    let (w, h) = (48, 40);
    let cam = &cameras(&volume, w, h)[0];
    let modes = [
        RenderSettings {
            mode: Mode::Xray,
            window: Some((0.0, 40.0)),
            ..RenderSettings::default()
        },
        RenderSettings {
            mode: Mode::Composite,
            shade: true,
            window: Some((30.0, 255.0)),
            transfer_function: voxray_core::tf::preset("ct-bone"),
            ..RenderSettings::default()
        },
        RenderSettings {
            mode: Mode::Mip,
            clip_range: Some((50.0, 255.0)),
            ..RenderSettings::default()
        },
    ];
    let loads = |source: Arc<dyn BrickSource>, s: &RenderSettings, frames: usize| {
        let cache = Arc::new(BrickCache::new(1 << 30));
        let r = BrickedRenderer::new(source, cache.clone(), 16).unwrap();
        let mut last = None;
        for _ in 0..frames {
            last = Some(
                r.render(s, cam, w, h, LevelChoice::Fixed(0), &|_, _| {})
                    .unwrap(),
            );
        }
        (cache.stats().loads, last.unwrap())
    };
    for s in &modes {
        let a = dense.render(s, cam, w, h).unwrap();
        assert!(
            a.image.pixels.iter().any(|p| p[3] > 0.0),
            "{:?}: an empty picture",
            s.mode
        );
        let zarr_source = Arc::new(bricks::ZarrSource::open(&dir, &Default::default()).unwrap());
        let (n, b) = loads(zarr_source, s, 1);
        // 64 bricks of 16³; the ball (and the bricks whose apron meets it) is 8 of them.
        assert!(n <= 8, "{:?}: {n} of 64 bricks read", s.mode);
        assert!(
            bits(&a.image.pixels) == bits(&b.rendered.image.pixels),
            "{:?}: differs",
            s.mode
        );
        assert_eq!(
            a.stats.evaluated, b.rendered.stats.evaluated,
            "{:?}",
            s.mode
        );
        // In memory the first frame reads every brick and keeps the ranges;
        // a renderer on the same source then reads only what it needs.
        let mem: Arc<dyn BrickSource> = Arc::new(VolumeSource::new(volume.clone(), 16));
        assert_eq!(loads(mem.clone(), s, 1).0, 64);
        let (n, b) = loads(mem, s, 1);
        assert!(n <= 8, "{:?}: {n} bricks read with the kept ranges", s.mode);
        assert!(
            bits(&a.image.pixels) == bits(&b.rendered.image.pixels),
            "{:?}: differs",
            s.mode
        );
    }
    // Iso needs every brick (its verdicts depend on the ray).
    let iso = RenderSettings {
        mode: Mode::Iso,
        iso_value: Some(100.0),
        ..RenderSettings::default()
    };
    let zarr_source = Arc::new(bricks::ZarrSource::open(&dir, &Default::default()).unwrap());
    assert_eq!(loads(zarr_source, &iso, 1).0, 64);
    // A damaged ranges file is passed over: every brick is read, the picture holds.
    std::fs::write(
        dir.join(zarr::RANGES_DIR).join("0.ranges"),
        b"voxray-ranges-1\nshort",
    )
    .unwrap();
    let damaged = Arc::new(bricks::ZarrSource::open(&dir, &Default::default()).unwrap());
    let (n, b) = loads(damaged, &modes[0], 1);
    assert_eq!(n, 64);
    let a = dense.render(&modes[0], cam, w, h).unwrap();
    assert!(bits(&a.image.pixels) == bits(&b.rendered.image.pixels));
    std::fs::remove_dir_all(&dir).unwrap();
}
