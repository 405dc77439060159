//! Frame times of the bricked GPU renderer turning about an OME-Zarr
//! volume, drawn into a display texture as the viewer draws them:
//!   cargo run --release -p voxray-gpu --example bricked_frames -- VOLUME.ome.zarr [SIZE] [FRAMES] [UPLOADS]
//! Per frame: the milliseconds (to the GPU's completion), the bands' levels
//! and the bricks uploaded and pending. Composite through ct-bone over
//! 40–255 unless `VOXRAY_TF` (a name or file) and `VOXRAY_WINDOW` (LO:HI)
//! say otherwise (scripts/scale_curve.sh gives the bench scene's).

use std::sync::Arc;
use std::time::Instant;
use voxray_core::bricks::{BrickCache, LevelChoice, ZarrSource};
use voxray_core::{Camera, Mode, RenderSettings, View};
use voxray_gpu::bricked::{BrickedGpuRenderer, PoolLimits};
use voxray_gpu::{wgpu, GpuContext};

fn main() -> voxray_core::Result<()> {
    let mut args = std::env::args().skip(1);
    let path = args.next().expect("an OME-Zarr folder");
    let size: u32 = args.next().and_then(|a| a.parse().ok()).unwrap_or(512);
    let frames: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(12);
    let uploads: Option<usize> = args.next().and_then(|a| a.parse().ok());
    let ctx = Arc::new(GpuContext::new()?);
    let source = Arc::new(ZarrSource::open(
        std::path::Path::new(&path),
        &Default::default(),
    )?);
    let box_size = source_box(&source);
    let mut r = BrickedGpuRenderer::new(
        ctx.clone(),
        source,
        Arc::new(BrickCache::new(4 << 30)),
        voxray_core::bricks::BRICK,
        PoolLimits::default(),
    )?;
    r.set_upload_limit(uploads);
    let target = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("view"),
        size: wgpu::Extent3d {
            width: size,
            height: size,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: voxray_gpu::DISPLAY_FORMAT,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        view_formats: &[],
    });
    let s = RenderSettings {
        mode: Mode::Composite,
        transfer_function: Some(voxray_core::TransferFunction::resolve(
            &std::env::var("VOXRAY_TF").unwrap_or_else(|_| "ct-bone".into()),
        )?),
        window: Some(match std::env::var("VOXRAY_WINDOW") {
            Ok(w) => {
                let (lo, hi) = w.split_once(':').expect("VOXRAY_WINDOW is LO:HI");
                (lo.parse().expect("a number"), hi.parse().expect("a number"))
            }
            Err(_) => (40.0, 255.0),
        }),
        shade: std::env::var("VOXRAY_SHADE").as_deref() == Ok("1"),
        ..RenderSettings::default()
    };
    for i in 0..frames {
        let view = View {
            azimuth: 30.0 + 5.0 * i as f32,
            elevation: 25.0,
            ..View::default()
        };
        let cam = Camera::orbit(box_size, &view, 1.0)?;
        let start = Instant::now();
        let st = r.render_to_texture(&s, &cam, &target, LevelChoice::default())?;
        let prepared = start.elapsed().as_secs_f64() * 1e3;
        ctx.wait()?;
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let levels: Vec<usize> = st.bands.iter().map(|b| b.level).collect();
        println!(
            "frame {i}: {ms:.1} ms ({prepared:.1} ms before the GPU's wait), levels {levels:?}, uploaded {}, pending {}, resident {}",
            st.uploaded, st.pending, st.resident
        );
    }
    Ok(())
}

fn source_box(s: &ZarrSource) -> voxray_core::Vec3 {
    use voxray_core::bricks::BrickSource;
    s.levels()[0].box_size()
}
