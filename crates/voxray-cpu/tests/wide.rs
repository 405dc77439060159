//! Rays that take their samples eight at a time (AVX2, where the CPU has
//! it) give the bytes of rays that take them one at a time, in every mode,
//! for every voxel type the wide path reads, with and without skipping,
//! jitter, shading and a window (of some width and of none), and on a volume
//! with anisotropic spacing whose rays end in its last cells (where the
//! 8-bit loads decline).
use std::sync::Arc;
use voxray_core::{Camera, Mode, RenderSettings, View, Volume, VoxelData};
use voxray_cpu::CpuRenderer;

fn volumes() -> Vec<Volume> {
    let ml = voxray_core::synth::marschner_lobb(28).unwrap();
    let VoxelData::U8(v) = &ml.data else {
        panic!("the Marschner–Lobb volume is 8-bit")
    };
    let v: Vec<u8> = v.to_vec();
    let dims = ml.dims;
    let with = |name: &str, data: VoxelData, spacing: [f64; 3]| {
        Volume::new(name, dims, spacing, data).unwrap()
    };
    vec![
        with("u8", VoxelData::U8(v.clone().into()), [1.0, 1.0, 1.0]),
        with(
            "u8 anisotropic",
            VoxelData::U8(v.clone().into()),
            [1.0, 0.7, 2.0],
        ),
        with(
            "i8",
            VoxelData::I8(
                v.iter()
                    .map(|&x| (x as i16 - 128) as i8)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            [1.0; 3],
        ),
        with(
            "u16",
            VoxelData::U16(v.iter().map(|&x| x as u16 * 257).collect::<Vec<_>>().into()),
            [1.0; 3],
        ),
        with(
            "i16",
            VoxelData::I16(
                v.iter()
                    .map(|&x| x as i16 * 100 - 12000)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            [1.0; 3],
        ),
        with(
            "f32",
            VoxelData::F32(
                v.iter()
                    .map(|&x| x as f32 * 0.37 - 9.0)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            [1.0; 3],
        ),
    ]
}

#[test]
fn eight_samples_at_a_time_give_the_same_bytes() {
    let (w, h) = (41, 33);
    for volume in volumes() {
        let volume = Arc::new(volume);
        let wide = CpuRenderer::new(volume.clone()).unwrap();
        let mut narrow = CpuRenderer::new(volume.clone()).unwrap();
        narrow.set_wide(false);
        for (i, mode) in Mode::ALL.into_iter().enumerate() {
            let cam = Camera::for_volume(
                &volume,
                &View {
                    azimuth: 25.0 + 40.0 * i as f32,
                    elevation: 15.0,
                    ..View::default()
                },
                w as f32 / h as f32,
            )
            .unwrap();
            // A window inside the data's range, so that samples fall outside it.
            let (lo, hi) = volume.value_range();
            let window = Some(((lo + 0.3 * (hi - lo)) as f32, (lo + 0.8 * (hi - lo)) as f32));
            let ends = RenderSettings::default().early_termination;
            for (shade, jitter, skipping, window, ends) in [
                (false, None, true, None, ends),
                (true, Some(5), true, None, ends),
                (false, None, false, None, ends),
                (false, None, true, window, ends),
                (true, None, true, window, ends),
                // A window of no width: every value is below or above it.
                (false, None, true, window.map(|(lo, _)| (lo, lo)), ends),
                // Rays that end a few samples in, or at the first sample
                // with any opacity (the eight-wide test of where a ray ends).
                (false, None, true, None, 0.3),
                (true, None, true, None, 0.3),
                (false, None, true, None, 0.01),
            ] {
                let s = RenderSettings {
                    mode,
                    shade: shade && mode == Mode::Composite,
                    jitter,
                    empty_space_skipping: skipping,
                    step: if jitter.is_some() { 0.37 } else { 0.5 },
                    window,
                    early_termination: ends,
                    ..RenderSettings::default()
                };
                let a = wide.render(&s, &cam, w, h).unwrap();
                let b = narrow.render(&s, &cam, w, h).unwrap();
                let bits = |p: &[[f32; 4]]| {
                    p.iter()
                        .flat_map(|c| c.map(f32::to_bits))
                        .collect::<Vec<_>>()
                };
                assert!(
                    bits(&a.image.pixels) == bits(&b.image.pixels),
                    "{} {mode:?} shade {shade} jitter {jitter:?} skipping {skipping} window {window:?} early termination {ends}: the wide path differs",
                    volume.name
                );
                // Compositing through a window of no width keeps only the
                // samples equal to it: a picture that may well be empty.
                let no_width = matches!(window, Some((lo, hi)) if lo == hi);
                assert!(
                    (no_width && mode == Mode::Composite)
                        || a.image.pixels.iter().any(|p| p[3] > 0.0),
                    "{} {mode:?}: an empty picture",
                    volume.name
                );
            }
        }
    }
}
