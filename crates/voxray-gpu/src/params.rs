//! The uniform block of `raycast.wgsl`, laid out as WGSL lays out `Params`
//! (a vec3 takes 16 bytes with the scalar after it filling the last 4). A
//! test parses the shader with naga and checks every member's offset.

use voxray_core::math::WindowMap;
use voxray_core::{Camera, Mode, Projection, Resolved, Vec3};

/// The uniform block `raycast.wgsl` reads: one frame's resolved settings and
/// camera, member for member as the shader's `Params`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Params {
    /// The camera's eye, in world units (`Camera::eye`).
    pub eye: [f32; 3],
    /// `Camera::half_height`: tan of half the view angle, or half the view height.
    pub half_height: f32,
    /// The unit view direction.
    pub forward: [f32; 3],
    /// 0 perspective, 1 orthographic.
    pub projection: u32,
    /// The image's unit right.
    pub right: [f32; 3],
    /// Image width / height.
    pub aspect: f32,
    /// The image's unit up.
    pub up: [f32; 3],
    /// One unit step in world units (the smallest spacing).
    pub unit: f32,
    /// The box's physical size, in world units.
    pub box_size: [f32; 3],
    /// The step along the ray in world units (`step` × `unit`).
    pub dt: f32,
    /// 1 / spacing per axis: gradients in data units per world unit.
    pub inv_spacing: [f32; 3],
    /// 0 xray, 1 mip, 2 minip, 3 composite, 4 iso.
    pub mode: u32,
    /// Voxels along x, y and z.
    pub dims: [u32; 3],
    /// 1 trilinear, 0 nearest.
    pub linear: u32,
    /// The value window (lo, hi) in data units; (0, 1) where `Resolved::window`
    /// is None (xray's default window).
    pub window: [f32; 2],
    /// mip/minip: only samples in (lo, hi) take part.
    pub clip: [f32; 2],
    /// RGB 0..1 the image is composited over.
    pub background: [f32; 3],
    /// Stop a ray once its accumulated opacity reaches this (1 = never).
    pub early_termination: f32,
    /// Iso: the surface colour, RGB 0..1.
    pub iso_color: [f32; 3],
    /// Iso: the isovalue in data units.
    pub iso_value: f32,
    /// The Phong terms: ambient, diffuse, specular, shininess.
    pub phong: [f32; 4],
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// `FLAG_SHADE`, `FLAG_CORRECTION`, `FLAG_COLORIZE`, `FLAG_JITTER`, or-ed.
    pub flags: u32,
    /// The jitter seed (used with `FLAG_JITTER`).
    pub jitter_seed: u32,
    /// `WindowMap::scale` of the window: 255 / (hi − lo), or 0 for a zero-width window.
    pub scale: f32,
    /// The step in voxel units (`Resolved::step`).
    pub step: f32,
    /// 1: jump over blocks that cannot change the pixel.
    pub skip: u32,
    /// Texel × this = data value (255 for 8-bit data in an `R8Unorm` texture, else 1).
    pub value_scale: f32,
    /// Blocks per axis (`voxray_core::blocks`, `BLOCK` cells each).
    pub blocks: [u32; 3],
    /// Resolved::max_samples: no ray takes more.
    pub max_samples: u32,
    /// Where voxel (0, 0, 0) lies in the world (0, except for a coarser
    /// level of a bricked volume): rays go to index space as (o − offset) / spacing.
    pub offset: [f32; 3],
    /// Bricked: cells per brick edge.
    pub brick_edge: u32,
    /// Bricked: bricks per axis.
    pub brick_count: [u32; 3],
    /// Bricked: voxels a brick stores per axis (edge + 3).
    pub brick_side: u32,
    /// Bricked: brick slots per axis of the pool texture.
    pub pool_slots: [u32; 3],
    /// Bricked: page-table entries per row of its texture.
    pub page_row: u32,
    /// Bricked: the frame's bands (`bricks::Band`), near to far: the view
    /// depth where each begins,
    pub band_near: [f32; 4],
    /// and ends,
    pub band_far: [f32; 4],
    /// its step in world units (its level's),
    pub band_dt: [f32; 4],
    /// and in unit steps,
    pub band_step: [f32; 4],
    /// the pool level it samples (its header in the page table),
    pub band_header: [u32; 4],
    /// and the most samples a ray takes in it.
    pub band_max: [u32; 4],
    /// Bricked: bands in use.
    pub band_count: u32,
    /// Bricked: levels in the pool (the last, coarsest, holds every brick a
    /// frame needs: where a finer brick is still pending, samples come from it).
    pub level_count: u32,
    /// MIP: blocks whose largest value maps at or below this table
    /// coordinate cannot change the pixel (`Resolved::mip_dim`).
    pub mip_dim: f32,
    /// Clip planes in use (`Resolved::clip`), at most `MAX_CLIP_PLANES`.
    pub clip_count: u32,
    /// The crop box's low corner (world; the volume's box without a crop),
    pub clip_lo: [f32; 3],
    /// `Clip::cut_faces`: which crop faces cut the volume (the cap lights them).
    pub cut_faces: u32,
    /// and its high corner.
    pub clip_hi: [f32; 3],
    /// (padding)
    pub _pad1: u32,
    /// The clip planes `[nx, ny, nz, d]`, n·x < d kept; unused ones zero.
    pub planes: [[f32; 4]; voxray_core::settings::MAX_CLIP_PLANES],
}

/// Composite: gradient Phong shading.
pub const FLAG_SHADE: u32 = 1;
/// The table's α is opacity-corrected: correct the last, shorter segment too.
pub const FLAG_CORRECTION: u32 = 2;
/// xray/mip/minip: colour the windowed value through the table rather than grey.
pub const FLAG_COLORIZE: u32 = 4;
/// Offset each ray's first sample by `jitter_seed`'s hash.
pub const FLAG_JITTER: u32 = 8;
/// Light the cut the ray enters through (`Resolved::cap`).
pub const FLAG_CAP: u32 = 16;

impl Params {
    /// The block for one frame of `r` through `camera`, `width`×`height` pixels, for a
    /// volume of `dims` voxels in a box of `box_size` with `spacing` and unit step
    /// `unit`. `value_scale` (1) and `blocks` (none) are left for the renderer to set.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        r: &Resolved,
        camera: &Camera,
        box_size: &Vec3,
        spacing: Vec3,
        unit: f32,
        dims: [usize; 3],
        width: u32,
        height: u32,
    ) -> Params {
        let (lo, hi) = r.window.unwrap_or((0.0, 1.0));
        let flags = (r.shade as u32 * FLAG_SHADE)
            | (r.opacity_correction as u32 * FLAG_CORRECTION)
            | (r.colorize as u32 * FLAG_COLORIZE)
            | (r.jitter_seed.is_some() as u32 * FLAG_JITTER)
            | (r.cap as u32 * FLAG_CAP);
        Params {
            eye: camera.eye.to_array(),
            half_height: camera.half_height,
            forward: camera.forward.to_array(),
            projection: (camera.projection == Projection::Orthographic) as u32,
            right: camera.right.to_array(),
            aspect: width as f32 / height as f32,
            up: camera.up.to_array(),
            unit,
            box_size: box_size.to_array(),
            dt: r.step * unit,
            inv_spacing: [1.0 / spacing.x, 1.0 / spacing.y, 1.0 / spacing.z],
            mode: mode_number(r.mode),
            dims: dims.map(|d| d as u32),
            linear: r.linear as u32,
            window: [lo, hi],
            clip: [r.clip_range.0, r.clip_range.1],
            background: r.background,
            early_termination: r.early_termination,
            iso_color: r.iso_color,
            iso_value: r.iso_value,
            phong: [
                r.phong.ambient,
                r.phong.diffuse,
                r.phong.specular,
                r.phong.shininess,
            ],
            width,
            height,
            flags,
            jitter_seed: r.jitter_seed.unwrap_or(0),
            scale: WindowMap::new(lo, hi).scale,
            step: r.step,
            skip: r.empty_space_skipping as u32,
            value_scale: 1.0,
            blocks: [0; 3],
            max_samples: r.max_samples,
            offset: [0.0; 3],
            brick_edge: 1,
            brick_count: [1; 3],
            brick_side: 1,
            pool_slots: [1; 3],
            page_row: crate::PAGE_ROW as u32,
            band_near: [0.0; 4],
            band_far: [0.0; 4],
            band_dt: [0.0; 4],
            band_step: [0.0; 4],
            band_header: [0; 4],
            band_max: [0; 4],
            band_count: 0,
            level_count: 0,
            mip_dim: r.mip_dim(),
            clip_count: r.clip.planes.len() as u32,
            clip_lo: r.clip.lo.to_array(),
            cut_faces: r.clip.cut_faces,
            clip_hi: r.clip.hi.to_array(),
            _pad1: 0,
            planes: std::array::from_fn(|i| r.clip.planes.get(i).copied().unwrap_or([0.0; 4])),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    /// Every member of the WGSL `Params` sits where the Rust struct puts it.
    #[test]
    fn uniform_layout_matches_the_shader() {
        let module = naga::front::wgsl::parse_str(include_str!("raycast.wgsl"))
            .expect("raycast.wgsl parses");
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).unwrap();
        let (handle, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some("Params"))
            .expect("Params in the shader");
        let naga::TypeInner::Struct { members, span } = &ty.inner else {
            panic!("Params is a struct")
        };
        let rust: &[(&str, usize)] = &[
            ("eye", offset_of!(Params, eye)),
            ("half_height", offset_of!(Params, half_height)),
            ("forward", offset_of!(Params, forward)),
            ("projection", offset_of!(Params, projection)),
            ("right", offset_of!(Params, right)),
            ("aspect", offset_of!(Params, aspect)),
            ("up", offset_of!(Params, up)),
            ("unit", offset_of!(Params, unit)),
            ("box_size", offset_of!(Params, box_size)),
            ("dt", offset_of!(Params, dt)),
            ("inv_spacing", offset_of!(Params, inv_spacing)),
            ("mode", offset_of!(Params, mode)),
            ("dims", offset_of!(Params, dims)),
            ("linear", offset_of!(Params, linear)),
            ("window", offset_of!(Params, window)),
            ("clip", offset_of!(Params, clip)),
            ("background", offset_of!(Params, background)),
            ("early_termination", offset_of!(Params, early_termination)),
            ("iso_color", offset_of!(Params, iso_color)),
            ("iso_value", offset_of!(Params, iso_value)),
            ("phong", offset_of!(Params, phong)),
            ("width", offset_of!(Params, width)),
            ("height", offset_of!(Params, height)),
            ("flags", offset_of!(Params, flags)),
            ("jitter_seed", offset_of!(Params, jitter_seed)),
            ("scale", offset_of!(Params, scale)),
            ("step", offset_of!(Params, step)),
            ("skip", offset_of!(Params, skip)),
            ("value_scale", offset_of!(Params, value_scale)),
            ("blocks", offset_of!(Params, blocks)),
            ("max_samples", offset_of!(Params, max_samples)),
            ("offset", offset_of!(Params, offset)),
            ("brick_edge", offset_of!(Params, brick_edge)),
            ("brick_count", offset_of!(Params, brick_count)),
            ("brick_side", offset_of!(Params, brick_side)),
            ("pool_slots", offset_of!(Params, pool_slots)),
            ("page_row", offset_of!(Params, page_row)),
            ("band_near", offset_of!(Params, band_near)),
            ("band_far", offset_of!(Params, band_far)),
            ("band_dt", offset_of!(Params, band_dt)),
            ("band_step", offset_of!(Params, band_step)),
            ("band_header", offset_of!(Params, band_header)),
            ("band_max", offset_of!(Params, band_max)),
            ("band_count", offset_of!(Params, band_count)),
            ("level_count", offset_of!(Params, level_count)),
            ("mip_dim", offset_of!(Params, mip_dim)),
            ("clip_count", offset_of!(Params, clip_count)),
            ("clip_lo", offset_of!(Params, clip_lo)),
            ("cut_faces", offset_of!(Params, cut_faces)),
            ("clip_hi", offset_of!(Params, clip_hi)),
            ("_pad1", offset_of!(Params, _pad1)),
            ("planes", offset_of!(Params, planes)),
        ];
        assert_eq!(members.len(), rust.len(), "member count");
        for (m, (name, offset)) in members.iter().zip(rust) {
            assert_eq!(m.name.as_deref(), Some(*name), "member order");
            assert_eq!(m.offset as usize, *offset, "offset of {name}");
        }
        assert_eq!(*span as usize, size_of::<Params>(), "size");
        assert_eq!(layouter[handle].size as usize, size_of::<Params>());
    }

    #[test]
    fn clip_plane_count_matches_the_shader() {
        let src = include_str!("raycast.wgsl");
        assert!(src.contains(&format!(
            "planes: array<vec4<f32>, {}>,",
            voxray_core::settings::MAX_CLIP_PLANES
        )));
    }

    #[test]
    fn block_size_matches_the_shader() {
        let src = include_str!("raycast.wgsl");
        assert!(src.contains(&format!(
            "const BLOCK: f32 = {}.0;",
            voxray_core::blocks::BLOCK
        )));
    }

    #[test]
    fn page_table_header_matches_the_shader() {
        let src = include_str!("raycast.wgsl");
        assert!(src.contains(&format!(
            "const HEADER_TEXELS: u32 = {}u;",
            crate::bricked::HEADER_TEXELS
        )));
    }

    #[test]
    fn flags_match_the_shader() {
        let src = include_str!("raycast.wgsl");
        for (name, v) in [
            ("FLAG_SHADE", FLAG_SHADE),
            ("FLAG_CORRECTION", FLAG_CORRECTION),
            ("FLAG_COLORIZE", FLAG_COLORIZE),
            ("FLAG_JITTER", FLAG_JITTER),
            ("FLAG_CAP", FLAG_CAP),
            ("CH_LABELS", crate::CH_LABELS),
            ("CH_VISIBLE", crate::CH_VISIBLE),
            ("CH_COLORIZE", crate::CH_COLORIZE),
        ] {
            assert!(
                src.contains(&format!("const {name}: u32 = {v}u;")),
                "{name}"
            );
        }
        assert!(
            src.contains(&format!("const CAP_DEPTH: f32 = {:?};", voxray_core::math::CAP_DEPTH)),
            "CAP_DEPTH"
        );
    }
}

/// The shader's number for a mode (`MODE`, `Params::mode`).
pub(crate) fn mode_number(mode: Mode) -> u32 {
    match mode {
        Mode::Xray => 0,
        Mode::Mip => 1,
        Mode::Minip => 2,
        Mode::Composite => 3,
        Mode::Iso => 4,
    }
}
