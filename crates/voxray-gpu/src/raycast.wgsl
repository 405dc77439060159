// voxray's GPU raycaster: one invocation per pixel. Every function mirrors
// its namesake in voxray_core::math or voxray_cpu (same operations, same
// order); tests hold the two renderers together.

struct Params {
    eye: vec3<f32>,
    half_height: f32,
    forward: vec3<f32>,
    projection: u32,        // 0 perspective, 1 orthographic
    right: vec3<f32>,
    aspect: f32,
    up: vec3<f32>,
    unit: f32,              // one unit step in world units (the smallest spacing)
    box_size: vec3<f32>,
    dt: f32,                // step in world units
    inv_spacing: vec3<f32>,
    mode: u32,              // 0 xray, 1 mip, 2 minip, 3 composite, 4 iso
    dims: vec3<u32>,
    linear: u32,
    window: vec2<f32>,
    clip: vec2<f32>,
    background: vec3<f32>,
    early_termination: f32,
    iso_color: vec3<f32>,
    iso_value: f32,
    phong: vec4<f32>,       // ambient, diffuse, specular, shininess
    width: u32,
    height: u32,
    flags: u32,             // FLAG_*
    jitter_seed: u32,
    scale: f32,             // WindowMap: 255 / (hi − lo), or 0
    step: f32,              // step in voxel units
    skip: u32,              // 1: jump over blocks that cannot change the pixel
    value_scale: f32,       // texel × this = data value (255 for 8-bit unorm)
    blocks: vec3<u32>,      // blocks per axis (voxray_core::blocks, BLOCK cells each)
    max_samples: u32,       // Resolved::max_samples: no ray takes more
    offset: vec3<f32>,      // where voxel (0, 0, 0) lies (a coarser level's: not 0)
    brick_edge: u32,        // bricked: cells per brick edge
    brick_count: vec3<u32>, // bricked: bricks per axis
    brick_side: u32,        // bricked: voxels a brick stores per axis (edge + 3)
    pool_slots: vec3<u32>,  // bricked: brick slots per axis of the pool
    page_row: u32,          // bricked: page-table entries per texture row
    // Bricked: the frame's bands (voxray_core::bricks::Band), near to far.
    band_near: vec4<f32>,   // view depth where each begins
    band_far: vec4<f32>,    // and ends
    band_dt: vec4<f32>,     // its step in world units
    band_step: vec4<f32>,   // and in unit steps
    band_header: vec4<u32>, // the pool level it samples
    band_max: vec4<u32>,    // the most samples a ray takes in it
    band_count: u32,
    level_count: u32,       // levels in the pool (the last holds every brick needed)
    mip_dim: f32,           // Resolved::mip_dim
    clip_count: u32,        // clip planes in use (Resolved::clip)
    clip_lo: vec3<f32>,     // the crop box (the volume's box without one), world
    cut_faces: u32,         // Clip::cut_faces: the crop faces inside the volume's box
    clip_hi: vec3<f32>,
    _pad1: u32,
    planes: array<vec4<f32>, 6>, // n·x < d kept: (nx, ny, nz, d)
};

const BLOCK: f32 = 8.0;
// math::CAP_DEPTH: how deep below a cut the cap lights with its normal, in unit steps.
const CAP_DEPTH: f32 = 1.0;

// Pipeline constants: each (mode, shading, interpolation) gets its own
// pipeline, so the code of the others is not there at all. Software drivers
// run both sides of a branch under a mask; a uniform flag would cost as much
// as the work it turns off.
override MODE: u32 = 3u;      // 0 xray, 1 mip, 2 minip, 3 composite, 4 iso
override SHADE: bool = false;
override LINEAR: bool = true;
// Trilinear filtering by the texture unit (textureSampleLevel) instead of in
// the shader; the same field up to the unit's weight precision.
override HW_FILTER: bool = false;
// `volume` is a pool of bricks (voxray_core::bricks) and `page_table` says
// where each brick of the level sits in it.
override BRICKED: bool = false;
// Composite through the pre-integrated segment table (voxray_core::preint),
// rows PREINT_ROW.. of `transfer_function`.
override PREINT: bool = false;
// The cubic B-spline over trilinear fetches (dense volumes; LINEAR is true too).
override CUBIC: bool = false;
const PREINT_ROW: i32 = 1;
// Several channels (voxray_core::channels), packed four to a texel of
// `volume`, channel c's table in row c of `transfer_function` and its
// parameters in row CHANNELS (texel c: window lo, hi, WindowMap scale,
// CH_* flags; texel 4 + c: MIP/MinIP clip range), read once a ray into CHP
// (they travel with the tables, so the uniforms stay small); 0: one volume.
override CHANNELS: u32 = 0u;
var<private> CHP: array<vec4<f32>, 8>;
// Per lane: 1 where the channel is labels (read the nearest voxel).
var<private> NEAREST: vec4<f32>;
const CH_LABELS: u32 = 1u;
const CH_VISIBLE: u32 = 2u;
const CH_COLORIZE: u32 = 4u;

const FLAG_SHADE: u32 = 1u;
const FLAG_CORRECTION: u32 = 2u;
const FLAG_COLORIZE: u32 = 4u;
const FLAG_JITTER: u32 = 8u;
const FLAG_CAP: u32 = 16u;

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var volume: texture_3d<f32>;
// The transfer function's 256 entries (256×1 texels, loaded, not filtered).
@group(0) @binding(2) var transfer_function: texture_2d<f32>;
// BEGIN storage bindings: adapters whose fragment shaders have no storage
// buffers (WebGL2) get these lines replaced (lib.rs, `shader_source`): no
// `out_pixels`, and the block table in a 2-D texture.
@group(0) @binding(3) var<storage, read_write> out_pixels: array<vec4<f32>>;
// Per block: value range (with its one-voxel apron), all-zero flag,
// transparent-under-this-frame's-table flag.
@group(0) @binding(4) var<storage, read> block_info: array<vec4<f32>>;
fn block_info_at(b: u32) -> vec4<f32> {
    return block_info[b];
}
// END storage bindings
@group(0) @binding(5) var volume_sampler: sampler;
// Bricked: per brick (page_row entries a row), its slot in the pool, or −1
// when it is not there and every sample in it reads .y (a value of its own
// range: it was left out because no such value can change a pixel).
@group(0) @binding(6) var page_table: texture_2d<f32>;

// ---------------------------------------------------------------- levels

// Bricked: one level of the pool, as its header in the page table says
// (HEADER_TEXELS texels per level, before the levels' page entries).
struct Lv {
    dims: vec3<u32>,
    inv_spacing: vec3<f32>,
    offset: vec3<f32>,
    blocks: vec3<u32>,
    block_base: u32,
    brick_count: vec3<u32>,
    page_base: u32,
    index: u32,
};

const HEADER_TEXELS: u32 = 5u;

// The level the current band samples, and the band (its table row).
var<private> LV: Lv;
var<private> BAND: u32;

fn page_entry(id: u32) -> vec4<f32> {
    return textureLoad(page_table, vec2<i32>(i32(id % P.page_row), i32(id / P.page_row)), 0);
}

fn header(j: u32) -> Lv {
    let h0 = page_entry(j * HEADER_TEXELS);
    let h1 = page_entry(j * HEADER_TEXELS + 1u);
    let h2 = page_entry(j * HEADER_TEXELS + 2u);
    let h3 = page_entry(j * HEADER_TEXELS + 3u);
    let h4 = page_entry(j * HEADER_TEXELS + 4u);
    return Lv(vec3<u32>(h0.xyz), h1.xyz, h2.xyz, vec3<u32>(h4.xyz), u32(h1.w), vec3<u32>(h3.xyz), u32(h0.w), j);
}

// What the sampling and the walk read: the current level's (bricked) or the volume's.
fn lv_dims() -> vec3<u32> {
    if (BRICKED) {
        return LV.dims;
    }
    return P.dims;
}

fn lv_inv_spacing() -> vec3<f32> {
    if (BRICKED) {
        return LV.inv_spacing;
    }
    return P.inv_spacing;
}

fn lv_blocks() -> vec3<u32> {
    if (BRICKED) {
        return LV.blocks;
    }
    return P.blocks;
}

fn lv_block_base() -> u32 {
    if (BRICKED) {
        return LV.block_base;
    }
    return 0u;
}

fn lv_table_row() -> i32 {
    if (BRICKED) {
        return i32(BAND);
    }
    return 0;
}

// bricks::band_span: a band's stretch of the ray's [t0, t1].
fn band_span(t0: f32, t1: f32, near: f32, far: f32, cos: f32) -> vec2<f32> {
    var ta = t0;
    if (near > -3.0e38) {
        ta = max(t0, near / cos);
    }
    var tb = t1;
    if (far < 3.0e38) {
        tb = min(t1, far / cos);
    }
    return vec2<f32>(ta, tb);
}

// ---------------------------------------------------------------- math

fn jitter_fraction(seed: u32, x: u32, y: u32) -> f32 {
    var h = seed ^ (x * 0x9E3779B1u) ^ (y * 0x85EBCA77u);
    for (var i = 0; i < 2; i++) {
        h ^= h >> 16u;
        h *= 0x7FEB352Du;
        h ^= h >> 15u;
        h *= 0x846CA68Bu;
        h ^= h >> 16u;
    }
    return f32(h >> 8u) / 16777216.0;
}

// The outward normal of the cut the ray enters through (xyz; w = 1 when it
// enters through one), set by `clip_ray` (Clip::ray_cut).
var<private> CUT: vec4<f32>;
// The cap: samples k < CAP_K are lit with CUT's normal (Resolved::cap).
var<private> CAP_K: u32;

// Entry and exit distances through the box [lo, hi] (math::ray_box_face);
// x > y means a miss; .z the face entered through (2·axis + high), −1 the eye.
fn ray_box(o: vec3<f32>, d: vec3<f32>, lo: vec3<f32>, hi: vec3<f32>) -> vec3<f32> {
    var t_entry = 0.0;
    var t_exit = 3.0e38;
    var face = -1;
    for (var a = 0; a < 3; a++) {
        if (d[a] == 0.0) {
            if (o[a] < lo[a] || o[a] > hi[a]) {
                return vec3<f32>(1.0, 0.0, -1.0);
            }
            continue;
        }
        var t1 = (lo[a] - o[a]) / d[a];
        var t2 = (hi[a] - o[a]) / d[a];
        var side = 0;
        if (t1 > t2) {
            let s = t1;
            t1 = t2;
            t2 = s;
            side = 1;
        }
        if (t1 > t_entry) {
            t_entry = t1;
            face = 2 * a + side;
        }
        t_exit = min(t_exit, t2);
    }
    if (t_exit > t_entry) {
        return vec3<f32>(t_entry, t_exit, f32(face));
    }
    return vec3<f32>(1.0, 0.0, -1.0);
}

// The crop box cut by the clip planes (math::Clip::ray_cut, the same
// operations in the same order); x > y means a miss. Sets CUT.
fn clip_ray(o: vec3<f32>, d: vec3<f32>) -> vec2<f32> {
    let bx = ray_box(o, d, P.clip_lo, P.clip_hi);
    var te = bx.xy;
    if (!(te.y > te.x)) {
        return vec2<f32>(1.0, 0.0);
    }
    CUT = vec4<f32>(0.0);
    let face = i32(bx.z);
    if (face >= 0 && (P.cut_faces & (1u << u32(face))) != 0u) {
        var n = vec3<f32>(0.0);
        n[face / 2] = select(1.0, -1.0, face % 2 == 0);
        CUT = vec4<f32>(n, 1.0);
    }
    for (var i = 0u; i < P.clip_count; i++) {
        let p = P.planes[i];
        let facing = p.x * d.x + p.y * d.y + p.z * d.z;
        let room = p.w - (p.x * o.x + p.y * o.y + p.z * o.z);
        if (facing == 0.0) {
            // Parallel to the plane: wholly kept or wholly cut.
            if (!(room > 0.0)) {
                return vec2<f32>(1.0, 0.0);
            }
            continue;
        }
        let t = room / facing;
        if (facing > 0.0) {
            te.y = min(te.y, t);
        } else if (t > te.x) {
            te.x = t;
            // math::plane_normal
            let l = sqrt(p.x * p.x + p.y * p.y + p.z * p.z);
            CUT = vec4<f32>(p.x / l, p.y / l, p.z / l, 1.0);
        }
    }
    if (te.y > te.x) {
        return te;
    }
    return vec2<f32>(1.0, 0.0);
}

struct Segments {
    t_entry: f32,
    dt: f32,
    count: u32,
    last: f32,
    offset: f32,
};

fn segments(t_entry: f32, t_exit: f32, dt: f32, offset: f32, max_count: u32) -> Segments {
    let length = max(t_exit - t_entry, 0.0);
    // RaySegments::new: at most max_samples (the box diagonal over the step),
    // so every loop over a ray's samples is bounded whatever the camera.
    let count = clamp(u32(ceil(length / dt)), 1u, max(max_count, 1u));
    let last = clamp(length - f32(count - 1u) * dt, 0.0, dt);
    return Segments(t_entry, dt, count, last, offset);
}

// RaySegments::samples_within
fn samples_within(s: Segments, depth: f32) -> u32 {
    var k = 1u;
    while (k < s.count && seg_t(s, k) - s.t_entry <= depth) {
        k++;
    }
    return k;
}

fn seg_t(s: Segments, k: u32) -> f32 {
    let start = s.t_entry + f32(k) * s.dt;
    if (k + 1u < s.count) {
        return start + s.offset * s.dt;
    }
    return start + s.offset * s.last;
}

fn window_unit(v: f32, lo: f32, hi: f32) -> f32 {
    if (hi > lo) {
        return clamp((v - lo) / (hi - lo), 0.0, 1.0);
    }
    return select(0.0, 1.0, v >= hi);
}

// WindowMap::coord
fn window_coord(v: f32) -> f32 {
    if (P.scale > 0.0) {
        var x = (v - P.window.x) * P.scale;
        x = select(0.0, x, x > 0.0);
        return select(255.0, x, x < 255.0);
    }
    return select(0.0, 255.0, v >= P.window.y);
}

fn table_lookup(x_in: f32) -> vec4<f32> {
    let x = clamp(x_in, 0.0, 255.0);
    let i = min(i32(x), 254);
    let f = x - f32(i);
    let row = lv_table_row();
    let a = textureLoad(transfer_function, vec2<i32>(i, row), 0);
    let b = textureLoad(transfer_function, vec2<i32>(i + 1, row), 0);
    return a + (b - a) * f;
}

// Preintegrated::lookup: bilinear in (front, back), back first.
fn preint_lookup(front_in: f32, back_in: f32) -> vec4<f32> {
    let xf = clamp(front_in, 0.0, 255.0);
    let i = min(i32(xf), 254);
    let fi = xf - f32(i);
    let xb = clamp(back_in, 0.0, 255.0);
    let j = min(i32(xb), 254);
    let fj = xb - f32(j);
    let a = textureLoad(transfer_function, vec2<i32>(j, PREINT_ROW + i), 0);
    let b = textureLoad(transfer_function, vec2<i32>(j + 1, PREINT_ROW + i), 0);
    let c = textureLoad(transfer_function, vec2<i32>(j, PREINT_ROW + i + 1), 0);
    let e = textureLoad(transfer_function, vec2<i32>(j + 1, PREINT_ROW + i + 1), 0);
    let near = a + (b - a) * fj;
    let far = c + (e - c) * fj;
    return near + (far - near) * fi;
}

fn value_color(t: f32) -> vec4<f32> {
    if ((P.flags & FLAG_COLORIZE) != 0u) {
        let c = table_lookup(t * 255.0);
        return vec4<f32>(c.rgb, 1.0);
    }
    return vec4<f32>(t, t, t, 1.0);
}

fn specular_power(c: f32, shininess: f32) -> f32 {
    if (c <= 0.0) {
        return select(0.0, 1.0, shininess == 0.0);
    }
    return pow(c, shininess);
}

// Phong::shade: headlight, two-sided.
fn shade(color: vec3<f32>, g: vec3<f32>, d: vec3<f32>) -> vec3<f32> {
    let t = phong_terms(g, d);
    return color * t.x + vec3<f32>(t.y);
}

// ---------------------------------------------------------------- sampling

fn voxel(i: vec3<i32>) -> f32 {
    return textureLoad(volume, i, 0).r * P.value_scale;
}

// Where level voxel (or cell corner) `i` of level `h` is stored: in the pool
// slot of the brick that holds it, whose apron has the neighbours a cell and
// its gradient read (BrickedGrid::locate); or nowhere: left out (every
// sample reads `fill`) or pending (not uploaded yet: a coarser level stands in).
struct Place {
    at: vec3<i32>,
    resident: bool,
    pending: bool,
    fill: f32,
    // Pending: the pool level that holds the brick's extent.
    to: u32,
};

fn place_in(count: vec3<u32>, page_base: u32, i: vec3<i32>) -> Place {
    let b = min(vec3<u32>(i) / P.brick_edge, count - vec3<u32>(1u));
    let id = page_base + b.x + count.x * (b.y + count.y * b.z);
    let e = page_entry(id);
    if (e.x < 0.0) {
        return Place(vec3<i32>(0), false, e.x < -1.5, e.y, u32(e.z));
    }
    let slot = u32(e.x);
    let s = vec3<u32>(slot % P.pool_slots.x, (slot / P.pool_slots.x) % P.pool_slots.y, slot / (P.pool_slots.x * P.pool_slots.y));
    // Less the brick's first stored voxel (BrickGrid::origin: one before
    // its first cell, 0 at the volume's low faces).
    let origin = max(vec3<i32>(b * P.brick_edge) - vec3<i32>(1), vec3<i32>(0));
    return Place(vec3<i32>(s * P.brick_side) + i - origin, true, false, 0.0, 0u);
}

// The corner of the cell (LINEAR) or the voxel nearest to `c` in a level of `dims`.
fn corner_of(c: vec3<f32>, dims: vec3<u32>) -> vec3<i32> {
    if (LINEAR) {
        // floor(min(x, n − 1.5)) = min(floor(x), n − 2) on [0, n − 1]
        return vec3<i32>(min(c, vec3<f32>(dims) - vec3<f32>(1.5)));
    }
    return vec3<i32>(min(vec3<u32>(c + vec3<f32>(0.5)), dims - vec3<u32>(1u)));
}

// Bricked: where the sample at `p` (index space of the current level) is
// read: the current level's brick, or where it is pending the same point in
// the pool level its entry names, which holds all of the brick's extent (or
// leaves parts of it out, reading their fill): one jump, straight-line code,
// since software GPUs run a loop inside the sample loop lane by lane.
struct Found {
    h: Lv,
    c: vec3<f32>,
    corner: vec3<i32>,
    pl: Place,
};

fn find(p: vec3<f32>) -> Found {
    let c0 = clamp(p, vec3<f32>(0.0), vec3<f32>(LV.dims) - vec3<f32>(1.0));
    let corner0 = corner_of(c0, LV.dims);
    let pl0 = place_in(LV.brick_count, LV.page_base, corner0);
    if (!pl0.pending) {
        return Found(LV, c0, corner0, pl0);
    }
    let h = header(pl0.to);
    let q = (p / LV.inv_spacing + LV.offset - h.offset) * h.inv_spacing;
    let c = clamp(q, vec3<f32>(0.0), vec3<f32>(h.dims) - vec3<f32>(1.0));
    let corner = corner_of(c, h.dims);
    var pl = place_in(h.brick_count, h.page_base, corner);
    if (pl.pending) {
        // Rounding at the extent's edge: the brick's fill, not a hole.
        pl = Place(vec3<i32>(0), false, false, pl0.fill, 0u);
    }
    return Found(h, c, corner, pl);
}

// Trilinear interpolation in the cell with lower corner `c` at fractions `f`
// (Grid::cell: x first, then y, then z); `c` is where the corner is stored.
fn cell(c: vec3<i32>, f: vec3<f32>) -> f32 {
    let c000 = voxel(c);
    let c100 = voxel(c + vec3<i32>(1, 0, 0));
    let c010 = voxel(c + vec3<i32>(0, 1, 0));
    let c110 = voxel(c + vec3<i32>(1, 1, 0));
    let c001 = voxel(c + vec3<i32>(0, 0, 1));
    let c101 = voxel(c + vec3<i32>(1, 0, 1));
    let c011 = voxel(c + vec3<i32>(0, 1, 1));
    let c111 = voxel(c + vec3<i32>(1, 1, 1));
    let c00 = c000 + (c100 - c000) * f.x;
    let c10 = c010 + (c110 - c010) * f.x;
    let c01 = c001 + (c101 - c001) * f.x;
    let c11 = c011 + (c111 - c011) * f.x;
    let c0 = c00 + (c10 - c00) * f.y;
    let c1 = c01 + (c11 - c01) * f.y;
    return c0 + (c1 - c0) * f.z;
}

fn max_coord() -> vec3<f32> {
    return vec3<f32>(lv_dims()) - vec3<f32>(1.0);
}

// Grid::sample_scalar
fn sample(p: vec3<f32>) -> f32 {
    if (CUBIC) {
        return cubic_sample(p);
    }
    if (BRICKED) {
        let found = find(p);
        let pl = found.pl;
        if (!pl.resident) {
            return pl.fill;
        }
        if (LINEAR) {
            let f = found.c - vec3<f32>(found.corner);
            if (HW_FILTER) {
                let uvw = (vec3<f32>(pl.at) + f + vec3<f32>(0.5)) / vec3<f32>(P.pool_slots * P.brick_side);
                return textureSampleLevel(volume, volume_sampler, uvw, 0.0).r * P.value_scale;
            }
            return cell(pl.at, f);
        }
        return voxel(pl.at);
    }
    if (LINEAR) {
        return linear_fetch(p);
    }
    let c = clamp(p, vec3<f32>(0.0), max_coord());
    let i = min(vec3<u32>(c + vec3<f32>(0.5)), P.dims - vec3<u32>(1u));
    return voxel(vec3<i32>(i));
}

// Sampler::gradient: data units per world unit.
fn gradient(p: vec3<f32>) -> vec3<f32> {
    if (CUBIC) {
        return cubic_gradient(p);
    }
    if (LINEAR && !HW_FILTER) {
        var c = clamp(p, vec3<f32>(0.0), max_coord());
        var corner = vec3<i32>(min(c, vec3<f32>(lv_dims()) - vec3<f32>(1.5)));
        var dims = lv_dims();
        var inv_spacing = lv_inv_spacing();
        var pl = Place(corner, true, false, 0.0, 0u);
        if (BRICKED) {
            // The neighbour cells are read where the cell is stored (a
            // brick's apron holds them), in the level that holds it; a brick
            // left out has no gradient to give.
            let found = find(p);
            c = found.c;
            corner = found.corner;
            dims = found.h.dims;
            inv_spacing = found.h.inv_spacing;
            pl = found.pl;
            if (!pl.resident) {
                return vec3<f32>(0.0);
            }
        }
        let f = c - vec3<f32>(corner);
        let max_cell = vec3<i32>(dims) - vec3<i32>(2);
        var g = vec3<f32>(0.0);
        for (var a = 0; a < 3; a++) {
            var e = vec3<i32>(0);
            e[a] = 1;
            let down = select(0, 1, corner[a] > 0);
            let up = select(0, 1, corner[a] < max_cell[a]);
            if (down + up == 0) {
                continue;
            }
            let hi = cell(pl.at + e * up, f);
            let lo = cell(pl.at - e * down, f);
            g[a] = (hi - lo) * inv_spacing[a] / f32(down + up);
        }
        return g;
    }
    let dx = vec3<f32>(1.0, 0.0, 0.0);
    let dy = vec3<f32>(0.0, 1.0, 0.0);
    let dz = vec3<f32>(0.0, 0.0, 1.0);
    let inv_spacing = lv_inv_spacing();
    return vec3<f32>(
        (sample(p + dx) - sample(p - dx)) * (0.5 * inv_spacing.x),
        (sample(p + dy) - sample(p - dy)) * (0.5 * inv_spacing.y),
        (sample(p + dz) - sample(p - dz)) * (0.5 * inv_spacing.z),
    );
}

// ---------------------------------------------------------------- cubic B-spline

// voxray_core::bspline: along each axis two linear fetches (positions h,
// weights g) stand for the spline's four taps (Sigg and Hadwiger).
struct Bspline {
    h0: vec3<f32>,
    h1: vec3<f32>,
    g0: vec3<f32>,
    g1: vec3<f32>,
};

// bspline::value_axis, the three axes at once.
fn bspline_value(p: vec3<f32>) -> Bspline {
    let c = clamp(p, vec3<f32>(0.0), max_coord());
    let i = floor(c);
    let a = c - i;
    let b = vec3<f32>(1.0) - a;
    let a2 = a * a;
    let w0 = b * b * b * (1.0 / 6.0);
    let w1 = ((3.0 * a - vec3<f32>(6.0)) * a2 + vec3<f32>(4.0)) * (1.0 / 6.0);
    let w2 = (((-3.0 * a + vec3<f32>(3.0)) * a + vec3<f32>(3.0)) * a + vec3<f32>(1.0)) * (1.0 / 6.0);
    let w3 = a2 * a * (1.0 / 6.0);
    let g0 = w0 + w1;
    let g1 = w2 + w3;
    return Bspline(i - vec3<f32>(1.0) + w1 / g0, i + vec3<f32>(1.0) + w3 / g1, g0, g1);
}

// bspline::derivative_axis, the three axes at once.
fn bspline_derivative(p: vec3<f32>) -> Bspline {
    let c = clamp(p, vec3<f32>(0.0), max_coord());
    let i = floor(c);
    let a = c - i;
    let b = vec3<f32>(1.0) - a;
    let d0 = -0.5 * b * b;
    let d1 = (1.5 * a - vec3<f32>(2.0)) * a;
    let d2 = (-1.5 * a + vec3<f32>(1.0)) * a + vec3<f32>(0.5);
    let d3 = 0.5 * a * a;
    let g0 = d0 + d1;
    let g1 = d2 + d3;
    return Bspline(i - vec3<f32>(1.0) + d1 / g0, i + vec3<f32>(1.0) + d3 / g1, g0, g1);
}

// The trilinear sample of a dense volume (Grid::sample_scalar), and each
// fetch of the cubic spline.
fn linear_fetch(q: vec3<f32>) -> f32 {
    let c = clamp(q, vec3<f32>(0.0), max_coord());
    if (HW_FILTER) {
        // Texel centres sit at (i + 0.5) / n.
        let uvw = (c + vec3<f32>(0.5)) / vec3<f32>(P.dims);
        return textureSampleLevel(volume, volume_sampler, uvw, 0.0).r * P.value_scale;
    }
    // floor(min(x, n − 1.5)) = min(floor(x), n − 2) on [0, n − 1]
    let corner = vec3<i32>(min(c, vec3<f32>(P.dims) - vec3<f32>(1.5)));
    return cell(corner, c - vec3<f32>(corner));
}

// bspline::combine: x innermost, then y, then z; axis a's fetches and
// weights from `s[a]`'s spline (value or derivative).
fn bspline_combine(x: Bspline, y: Bspline, z: Bspline) -> f32 {
    var zs = vec2<f32>(0.0);
    for (var k = 0; k < 2; k++) {
        let hz = select(z.h0.z, z.h1.z, k == 1);
        var ys = vec2<f32>(0.0);
        for (var j = 0; j < 2; j++) {
            let hy = select(y.h0.y, y.h1.y, j == 1);
            let f0 = linear_fetch(vec3<f32>(x.h0.x, hy, hz));
            let f1 = linear_fetch(vec3<f32>(x.h1.x, hy, hz));
            ys[j] = x.g0.x * f0 + x.g1.x * f1;
        }
        zs[k] = y.g0.y * ys[0] + y.g1.y * ys[1];
    }
    return z.g0.z * zs[0] + z.g1.z * zs[1];
}

fn cubic_sample(p: vec3<f32>) -> f32 {
    let v = bspline_value(p);
    return bspline_combine(v, v, v);
}

// bspline::gradient: data units per world unit.
fn cubic_gradient(p: vec3<f32>) -> vec3<f32> {
    let v = bspline_value(p);
    let d = bspline_derivative(p);
    let inv_spacing = lv_inv_spacing();
    return vec3<f32>(
        bspline_combine(d, v, v) * inv_spacing.x,
        bspline_combine(v, d, v) * inv_spacing.y,
        bspline_combine(v, v, d) * inv_spacing.z,
    );
}

// ---------------------------------------------------------------- rays

struct IndexRay {
    o: vec3<f32>,
    d: vec3<f32>,
    base: vec3<f32>,
    dp: vec3<f32>,
    last: vec3<f32>,
};

fn point(r: IndexRay, s: Segments, k: u32) -> vec3<f32> {
    if (k + 1u < s.count) {
        return r.base + r.dp * f32(k);
    }
    return r.last;
}

fn background_pixel() -> vec4<f32> {
    return vec4<f32>(P.background, 0.0);
}

// ---------------------------------------------------------------- the walk

// RaySegments::first_at_or_after
fn first_at_or_after(s: Segments, t: f32) -> u32 {
    let x = (t - s.t_entry) / s.dt - s.offset;
    if (x > 0.0) {
        let xc = min(x, 4.0e9);
        let i = u32(xc);
        return select(i, i + 1u, f32(i) < xc);
    }
    return 0u;
}

fn block_of(v: f32, count: u32) -> u32 {
    let c = min(max(v, 0.0), 1.0e7);
    return min(u32(c) / u32(BLOCK), count - 1u);
}

// The state of one ray, for every mode (the pipeline constant MODE leaves
// only the parts its mode uses).
struct Ray {
    // xray
    full: f32,
    last: f32,
    // mip, minip
    found: bool,
    best: f32,
    // composite
    rgb: vec3<f32>,
    // Transmittance: what is left of the light behind the samples so far
    // (1 − opacity); one multiply a sample, so the loop's chain is short.
    trans: f32,
    // pre-integrated: the previous sample's table coordinate (none at the
    // start and after a skipped stretch: then it is read again)
    has_prev_x: bool,
    prev_x: f32,
    // and (shaded) its Phong terms, where it computed them
    has_prev_terms: bool,
    prev_terms: vec2<f32>,
    // iso
    has_prev: bool,
    prev_t: f32,
    prev_above: bool,
    hit_t: f32,
    hit: bool,
    // mip, minip of several channels: each one's extremum, and whether found (1)
    best4: vec4<f32>,
    found4: vec4<f32>,
};

// Whether nothing in block `b` can change this ray's pixel from here on.
fn skippable(st: Ray, b: u32) -> bool {
    let info = block_info_at(lv_block_base() + b);
    if (MODE == 0u) {
        return info.z != 0.0;
    }
    if (MODE == 1u || MODE == 2u) {
        let bmin = max(info.x, P.clip.x);
        let bmax = min(info.y, P.clip.y);
        // As ExtremumOp::skippable: nothing in the block takes part, or
        // nothing can beat the best so far, or (MIP) all of it shows as the
        // colour of no sample.
        return bmin > bmax
            || (MODE == 1u && ((st.found && bmax <= st.best) || window_unit(bmax, P.window.x, P.window.y) * 255.0 <= P.mip_dim))
            || (MODE == 2u && st.found && bmin >= st.best);
    }
    if (MODE == 3u) {
        // A signed radius (march_radius): transparent above 0.
        return info.w > 0.0;
    }
    if (!st.has_prev) {
        return false;
    }
    if (st.prev_above) {
        return info.x >= P.iso_value;
    }
    return info.y < P.iso_value;
}

// PreintOp::visit_sampled: the segment from the sample before to sample k.
// Phong::terms: (ambient + diffuse·cos, specular·cos^shininess), or fully
// lit without a highlight where the gradient vanishes.
fn phong_terms(g: vec3<f32>, d: vec3<f32>) -> vec2<f32> {
    let g2 = dot(g, g);
    var diffuse = 1.0;
    var specular = 0.0;
    if (g2 > 1e-12) {
        let cs = min(abs(dot(g, d) / sqrt(g2)), 1.0);
        diffuse = cs;
        if (P.phong.z > 0.0) {
            specular = specular_power(cs, P.phong.w);
        }
    }
    return vec2<f32>(P.phong.x + P.phong.y * diffuse, P.phong.z * specular);
}

fn visit_preint(st: ptr<function, Ray>, s: Segments, r: IndexRay, k: u32, p: vec3<f32>, v: f32, d: vec3<f32>) -> bool {
    let x = window_coord(v);
    let had_terms = (*st).has_prev_terms;
    let prev_terms = (*st).prev_terms;
    (*st).has_prev_terms = false;
    var front = x;
    if ((*st).has_prev_x) {
        front = (*st).prev_x;
    } else if (k > 0u) {
        front = window_coord(sample(r.base + r.dp * f32(k - 1u)));
    }
    (*st).has_prev_x = true;
    (*st).prev_x = x;
    if (!(v >= P.window.x && v <= P.window.y)) {
        return true;
    }
    var e = preint_lookup(front, x);
    if (e.a <= 0.0) {
        return true;
    }
    if (k + 1u == s.count && (P.flags & FLAG_CORRECTION) != 0u) {
        // preint::shorten
        let short = 1.0 - pow(1.0 - e.a, s.last / s.dt);
        e = vec4<f32>(e.rgb * (short / e.a), short);
    }
    var c = e.rgb;
    if (SHADE) {
        // Lit halfway between the segment's ends: the mean of their Phong
        // terms (PreintOp), C·k + α·s on the premultiplied colour.
        // The cap lights the samples near the cut with its normal.
        var g = CUT.xyz;
        if (k >= CAP_K) {
            g = gradient(p);
        }
        let back = phong_terms(g, d);
        var front_terms = back;
        if (had_terms) {
            front_terms = prev_terms;
        } else if (k > 0u) {
            var gf = CUT.xyz;
            if (k - 1u >= CAP_K) {
                gf = gradient(r.base + r.dp * f32(k - 1u));
            }
            front_terms = phong_terms(gf, d);
        }
        (*st).has_prev_terms = true;
        (*st).prev_terms = back;
        let kd = 0.5 * (front_terms.x + back.x);
        let sp = 0.5 * (front_terms.y + back.y);
        c = c * kd + vec3<f32>(e.a * sp);
    }
    (*st).rgb += (*st).trans * c;
    (*st).trans *= 1.0 - e.a;
    return (*st).trans > 1.0 - P.early_termination;
}

// Takes sample k; false ends the ray.
fn visit(st: ptr<function, Ray>, s: Segments, r: IndexRay, k: u32, p: vec3<f32>, d: vec3<f32>) -> bool {
    if (CHANNELS > 0u) {
        return visit_channels(st, s, k, p, d);
    }
    let v = sample(p);
    if (MODE == 3u && PREINT) {
        return visit_preint(st, s, r, k, p, v, d);
    }
    if (MODE == 0u) {
        if (k + 1u < s.count) {
            (*st).full += v;
        } else {
            (*st).last = v;
        }
        return true;
    }
    if (MODE == 1u || MODE == 2u) {
        if (v >= P.clip.x && v <= P.clip.y) {
            if (!(*st).found || (MODE == 1u && v > (*st).best) || (MODE == 2u && v < (*st).best)) {
                (*st).best = v;
                (*st).found = true;
            }
        }
        return true;
    }
    if (MODE == 3u) {
        if (!(v >= P.window.x && v <= P.window.y)) {
            return true;
        }
        let e = table_lookup(window_coord(v));
        var a = e.a;
        if (a <= 0.0) {
            return true;
        }
        if (k + 1u == s.count && (P.flags & FLAG_CORRECTION) != 0u) {
            a = 1.0 - pow(1.0 - a, s.last / s.dt);
        }
        var c = e.rgb;
        if (SHADE) {
            if (k < CAP_K) {
                c = shade(c, CUT.xyz, d);
            } else {
                c = shade(c, gradient(p), d);
            }
        }
        let w = (*st).trans * a;
        (*st).rgb += w * c;
        (*st).trans *= 1.0 - a;
        return (*st).trans > 1.0 - P.early_termination;
    }
    let above = v >= P.iso_value;
    let t = seg_t(s, k);
    if ((*st).has_prev && above != (*st).prev_above) {
        (*st).hit = true;
        (*st).hit_t = t;
        return false;
    }
    (*st).has_prev = true;
    (*st).prev_t = t;
    (*st).prev_above = above;
    return true;
}

// ---------------------------------------------------------------- channels

// channels::ChannelGrid::sample: every channel's value, trilinear per lane,
// the nearest voxel's for a label lane.
fn sample_channels(p: vec3<f32>) -> vec4<f32> {
    let c = clamp(p, vec3<f32>(0.0), vec3<f32>(P.dims) - vec3<f32>(1.0));
    let i = vec3<i32>(min(c, vec3<f32>(P.dims) - vec3<f32>(1.5)));
    let f = c - vec3<f32>(i);
    let c000 = textureLoad(volume, i, 0);
    let c100 = textureLoad(volume, i + vec3<i32>(1, 0, 0), 0);
    let c010 = textureLoad(volume, i + vec3<i32>(0, 1, 0), 0);
    let c110 = textureLoad(volume, i + vec3<i32>(1, 1, 0), 0);
    let c001 = textureLoad(volume, i + vec3<i32>(0, 0, 1), 0);
    let c101 = textureLoad(volume, i + vec3<i32>(1, 0, 1), 0);
    let c011 = textureLoad(volume, i + vec3<i32>(0, 1, 1), 0);
    let c111 = textureLoad(volume, i + vec3<i32>(1, 1, 1), 0);
    let c00 = c000 + (c100 - c000) * f.x;
    let c10 = c010 + (c110 - c010) * f.x;
    let c01 = c001 + (c101 - c001) * f.x;
    let c11 = c011 + (c111 - c011) * f.x;
    let c0 = c00 + (c10 - c00) * f.y;
    let c1 = c01 + (c11 - c01) * f.y;
    let lin = c0 + (c1 - c0) * f.z;
    let n = min(vec3<u32>(c + vec3<f32>(0.5)), P.dims - vec3<u32>(1u));
    let near = textureLoad(volume, vec3<i32>(n), 0);
    return select(lin, near, NEAREST > vec4<f32>(0.5));
}

// ChannelGrid::gradient: per axis, every channel's central difference.
struct Gradients {
    x: vec4<f32>,
    y: vec4<f32>,
    z: vec4<f32>,
};

fn gradient_channels(p: vec3<f32>) -> Gradients {
    let dx = vec3<f32>(1.0, 0.0, 0.0);
    let dy = vec3<f32>(0.0, 1.0, 0.0);
    let dz = vec3<f32>(0.0, 0.0, 1.0);
    return Gradients(
        (sample_channels(p + dx) - sample_channels(p - dx)) * (0.5 * P.inv_spacing.x),
        (sample_channels(p + dy) - sample_channels(p - dy)) * (0.5 * P.inv_spacing.y),
        (sample_channels(p + dz) - sample_channels(p - dz)) * (0.5 * P.inv_spacing.z),
    );
}

// WindowMap::coord of channel c.
fn channel_coord(v: f32, c: u32) -> f32 {
    if (CHP[c].z > 0.0) {
        var x = (v - CHP[c].x) * CHP[c].z;
        x = select(0.0, x, x > 0.0);
        return select(255.0, x, x < 255.0);
    }
    return select(0.0, 255.0, v >= CHP[c].y);
}

fn table_lookup_row(x_in: f32, row: i32) -> vec4<f32> {
    let x = clamp(x_in, 0.0, 255.0);
    let i = min(i32(x), 254);
    let f = x - f32(i);
    let a = textureLoad(transfer_function, vec2<i32>(i, row), 0);
    let b = textureLoad(transfer_function, vec2<i32>(i + 1, row), 0);
    return a + (b - a) * f;
}

// ChannelsCompositeOp::visit and ChannelsExtremumOp::visit.
fn visit_channels(st: ptr<function, Ray>, s: Segments, k: u32, p: vec3<f32>, d: vec3<f32>) -> bool {
    let v = sample_channels(p);
    if (MODE == 1u || MODE == 2u) {
        for (var c = 0u; c < CHANNELS; c++) {
            let x = v[c];
            if (x >= CHP[4u + c].x && x <= CHP[4u + c].y) {
                if ((*st).found4[c] == 0.0 || (MODE == 1u && x > (*st).best4[c]) || (MODE == 2u && x < (*st).best4[c])) {
                    (*st).best4[c] = x;
                    (*st).found4[c] = 1.0;
                }
            }
        }
        return true;
    }
    var a = vec4<f32>(0.0);
    var col: array<vec3<f32>, 4>;
    var sum = 0.0;
    var have_g = false;
    var g = Gradients(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
    for (var c = 0u; c < CHANNELS; c++) {
        let fl = u32(CHP[c].w);
        if ((fl & CH_VISIBLE) == 0u) {
            continue;
        }
        var e: vec4<f32>;
        if ((fl & CH_LABELS) != 0u) {
            // ResolvedChannel::label_entry: the index's own entry.
            e = textureLoad(transfer_function, vec2<i32>(min(i32(max(v[c], 0.0)), 255), i32(c)), 0);
        } else {
            if (!(v[c] >= CHP[c].x && v[c] <= CHP[c].y)) {
                continue;
            }
            e = table_lookup_row(channel_coord(v[c], c), i32(c));
        }
        var ac = e.a;
        if (!(ac > 0.0)) {
            continue;
        }
        if (k + 1u == s.count && (P.flags & FLAG_CORRECTION) != 0u) {
            ac = 1.0 - pow(1.0 - ac, s.last / s.dt);
        }
        var rgb = e.rgb;
        if (SHADE && (fl & CH_LABELS) == 0u) {
            var n = CUT.xyz;
            if (k >= CAP_K) {
                if (!have_g) {
                    g = gradient_channels(p);
                    have_g = true;
                }
                n = vec3<f32>(g.x[c], g.y[c], g.z[c]);
            }
            rgb = shade(rgb, n, d);
        }
        a[c] = ac;
        col[c] = rgb;
        sum += ac;
    }
    if (!(sum > 0.0)) {
        return true;
    }
    let scale = select(1.0, 1.0 / sum, sum > 1.0);
    for (var c = 0u; c < CHANNELS; c++) {
        if (a[c] > 0.0) {
            let w = (*st).trans * (a[c] * scale);
            (*st).rgb += w * col[c];
        }
    }
    (*st).trans *= 1.0 - min(sum, 1.0);
    return (*st).trans > 1.0 - P.early_termination;
}

// The channels' parameters, from their row of `transfer_function`.
fn load_channel_params() {
    for (var i = 0u; i < 8u; i++) {
        CHP[i] = textureLoad(transfer_function, vec2<i32>(i32(i), i32(CHANNELS)), 0);
    }
    for (var c = 0u; c < 4u; c++) {
        NEAREST[c] = select(0.0, 1.0, (u32(CHP[c].w) & CH_LABELS) != 0u);
    }
}

// channels::extremum_pixel
fn extremum_pixel(st: Ray) -> vec4<f32> {
    var rgb = vec3<f32>(0.0);
    for (var c = 0u; c < CHANNELS; c++) {
        let fl = u32(CHP[c].w);
        if ((fl & CH_VISIBLE) == 0u) {
            continue;
        }
        var t = 0.0;
        if (st.found4[c] != 0.0) {
            t = window_unit(st.best4[c], CHP[c].x, CHP[c].y);
        }
        if ((fl & CH_COLORIZE) != 0u) {
            rgb += table_lookup_row(t * 255.0, i32(c)).rgb;
        } else {
            rgb += vec3<f32>(t);
        }
    }
    return vec4<f32>(min(rgb, vec3<f32>(1.0)), 1.0);
}

// Samples k..end; returns where it stopped (end unless the ray ended).
fn run(st: ptr<function, Ray>, s: Segments, r: IndexRay, k0: u32, end: u32, d: vec3<f32>) -> u32 {
    var k = k0;
    for (; k < end; k++) {
        if (!visit(st, s, r, k, point(r, s, k), d)) {
            return k;
        }
    }
    return k;
}

// RayContext::march: block by block along the ray (3-D DDA), jumping over
// the blocks `skippable` allows. The same samples as a walk without skipping.
fn fresh_ray() -> Ray {
    return Ray(0.0, 0.0, false, 0.0, vec3<f32>(0.0), 1.0, false, 0.0, false, vec2<f32>(0.0), false, 0.0, false, 0.0, false, vec4<f32>(0.0), vec4<f32>(0.0));
}

fn march(st0: Ray, s: Segments, r: IndexRay, d: vec3<f32>) -> Ray {
    var st = st0;
    let n = s.count;
    if (P.skip == 0u) {
        run(&st, s, r, 0u, n, d);
        return st;
    }
    if (MODE == 3u && !BRICKED) {
        return march_radius(st, s, r, d);
    }
    let t_last = seg_t(s, n - 1u);
    // Dda::new
    let p0 = r.o + r.d * s.t_entry;
    let blocks = lv_blocks();
    var b = vec3<i32>(block_coords(p0));
    var step = vec3<i32>(0);
    var t_max = vec3<f32>(3.0e38);
    var t_delta = vec3<f32>(3.0e38);
    for (var a = 0; a < 3; a++) {
        if (r.d[a] > 0.0) {
            step[a] = 1;
            t_max[a] = (f32(b[a] + 1) * BLOCK - r.o[a]) / r.d[a];
            t_delta[a] = BLOCK / r.d[a];
        } else if (r.d[a] < 0.0) {
            step[a] = -1;
            t_max[a] = (f32(b[a]) * BLOCK - r.o[a]) / r.d[a];
            t_delta[a] = -BLOCK / r.d[a];
        }
    }
    let count = vec3<i32>(blocks);
    // One flat loop over the samples (software GPUs run nested divergent
    // loops lane by lane): when a sample passes the current block's end, the
    // DDA moves on to the block holding it and decides whether to jump.
    var k = 0u;
    var end = 0u;
    var inside = true;
    loop {
        if (k >= n) {
            break;
        }
        if (k >= end) {
            if (!inside) {
                end = n;
            } else {
                // The stretch of the current block, then the next one, until one holds sample k.
                loop {
                    let t_out = min(min(t_max.x, t_max.y), t_max.z);
                    end = min(first_at_or_after(s, t_out), n - 1u);
                    if (end == n - 1u && t_last < t_out) {
                        end = n;
                    }
                    if (end > k) {
                        break;
                    }
                    // Dda::advance
                    var a = 2;
                    if (t_max.x <= t_max.y) {
                        if (t_max.x <= t_max.z) {
                            a = 0;
                        }
                    } else if (t_max.y <= t_max.z) {
                        a = 1;
                    }
                    b[a] += step[a];
                    t_max[a] += t_delta[a];
                    if (b[a] < 0 || b[a] >= count[a] || t_max[a] >= 3.0e38) {
                        // Rounding at the far face: what is left, without skipping.
                        inside = false;
                        end = n;
                        break;
                    }
                }
                if (inside) {
                    let idx = u32(b.x + count.x * (b.y + count.y * b.z));
                    if (skippable(st, idx)) {
                        if (MODE == 4u) {
                            st.prev_t = seg_t(s, end - 1u);
                        }
                        st.has_prev_x = false;
                        st.has_prev_terms = false;
                        k = end;
                        continue;
                    }
                }
            }
        }
        if (!visit(&st, s, r, k, point(r, s, k), d)) {
            break;
        }
        k++;
    }
    return st;
}

// Composite on a dense volume: from the block holding sample k, the block
// table's radius r (Blocks::verdict_radii) says that every block within r − 1
// shares its verdict, so the samples that stay in that box are all skipped
// (transparent) or all taken without another look. A DDA looks at every
// block, and software GPUs pay for it at every sample where any lane of the
// group crosses a face. The box is shrunk by RADIUS_MARGIN voxels against
// rounding; skipping only ever passes over transparent samples, so the
// image is the DDA's bit for bit.
const RADIUS_MARGIN: f32 = 0.01;

fn march_radius(st0: Ray, s: Segments, r: IndexRay, d: vec3<f32>) -> Ray {
    var st = st0;
    let n = s.count;
    let top = vec3<f32>(lv_blocks());
    // Where each axis's position reaches the box's face ahead: k = (face − base) / dp.
    let ahead = r.dp > vec3<f32>(0.0);
    let moving = r.dp != vec3<f32>(0.0);
    var k = 0u;
    var end = 0u;
    loop {
        if (k >= n) {
            break;
        }
        if (k >= end) {
            let bi = block_coords(point(r, s, k));
            let info = block_info_at(block_entry(bi));
            let rad = max(abs(info.w), 1.0);
            let b = vec3<f32>(bi);
            // The box's faces in voxels; one on the grid's edge is open, since
            // a sample past it reads the edge's block.
            let lo = select((b - vec3<f32>(rad - 1.0)) * BLOCK + RADIUS_MARGIN, vec3<f32>(-3.0e38), b - vec3<f32>(rad - 1.0) <= vec3<f32>(0.0));
            let hi = select((b + vec3<f32>(rad)) * BLOCK - RADIUS_MARGIN, vec3<f32>(3.0e38), b + vec3<f32>(rad) >= top);
            let kf = select(vec3<f32>(3.0e38), (select(lo, hi, ahead) - r.base) / r.dp, moving);
            let km = min(min(kf.x, kf.y), kf.z);
            // Samples before km stay inside (the last one, between the one
            // before and where base + dp·k puts it, too: the box is convex).
            var e = n;
            if (km < f32(n)) {
                e = u32(max(ceil(km), 0.0));
            }
            end = max(e, k + 1u);
            if (info.w > 0.0) {
                st.has_prev_x = false;
                st.has_prev_terms = false;
                k = end;
                continue;
            }
        }
        if (!visit(&st, s, r, k, point(r, s, k), d)) {
            break;
        }
        k++;
    }
    return st;
}

// The block holding point p (index space), and its entry in the block table.
fn block_coords(p: vec3<f32>) -> vec3<u32> {
    let blocks = lv_blocks();
    return vec3<u32>(block_of(p.x, blocks.x), block_of(p.y, blocks.y), block_of(p.z, blocks.z));
}

fn block_entry(b: vec3<u32>) -> u32 {
    let blocks = lv_blocks();
    return lv_block_base() + b.x + blocks.x * (b.y + blocks.y * b.z);
}

fn block_at(p: vec3<f32>) -> u32 {
    return block_entry(block_coords(p));
}

// RayContext::far_end_first: MIP (MinIP) walks from the end whose block holds
// the larger (smaller) values, so that blocks that cannot beat it are skipped sooner.
fn far_end_first(s: Segments, r: IndexRay) -> bool {
    let near = block_info_at(block_at(r.o + r.d * s.t_entry));
    let far = block_info_at(block_at(r.o + r.d * seg_exit(s)));
    if (MODE == 1u) {
        return far.y > near.y;
    }
    return far.x < near.x;
}

fn seg_exit(s: Segments) -> f32 {
    return s.t_entry + f32(s.count - 1u) * s.dt + s.last;
}

// RayContext::march_back: `march` from the exit point back to the entry, for
// MIP and MinIP, whose result does not depend on the order of the samples.
// Stretches come in decreasing order, the samples of each in increasing order.
fn march_back(st0: Ray, s: Segments, r: IndexRay) -> Ray {
    var st = st0;
    let n = s.count;
    let t_last = seg_t(s, n - 1u);
    let t_exit = seg_exit(s);
    // The DDA is written out here and in `march` alike: a shared struct
    // passed by pointer made lavapipe 1.3–2.3× slower in every mode.
    // Dda::new on the reversed ray: distance u = t_exit - t.
    let o = r.o + r.d * t_exit;
    let rd = -r.d;
    let blocks = lv_blocks();
    var b = vec3<i32>(block_coords(o));
    var step = vec3<i32>(0);
    var t_max = vec3<f32>(3.0e38);
    var t_delta = vec3<f32>(3.0e38);
    for (var a = 0; a < 3; a++) {
        if (rd[a] > 0.0) {
            step[a] = 1;
            t_max[a] = (f32(b[a] + 1) * BLOCK - o[a]) / rd[a];
            t_delta[a] = BLOCK / rd[a];
        } else if (rd[a] < 0.0) {
            step[a] = -1;
            t_max[a] = (f32(b[a]) * BLOCK - o[a]) / rd[a];
            t_delta[a] = -BLOCK / rd[a];
        }
    }
    let count = vec3<i32>(blocks);
    // Samples k..k_end are the current stretch's still to take; begin..k_end the stretch.
    var k = n;
    var k_end = n;
    var begin = n;
    var inside = true;
    loop {
        if (k >= k_end) {
            k_end = begin;
            if (k_end == 0u) {
                break;
            }
            var skip = false;
            if (!inside) {
                // Rounding at the entry face: what is left, without skipping.
                begin = 0u;
            } else {
                loop {
                    let t_in = t_exit - min(min(t_max.x, t_max.y), t_max.z);
                    var b0 = min(first_at_or_after(s, t_in), n - 1u);
                    if (b0 == n - 1u && t_last < t_in) {
                        b0 = n;
                    }
                    let idx = u32(b.x + count.x * (b.y + count.y * b.z));
                    // Dda::advance
                    var a = 2;
                    if (t_max.x <= t_max.y) {
                        if (t_max.x <= t_max.z) {
                            a = 0;
                        }
                    } else if (t_max.y <= t_max.z) {
                        a = 1;
                    }
                    b[a] += step[a];
                    t_max[a] += t_delta[a];
                    if (b[a] < 0 || b[a] >= count[a] || t_max[a] >= 3.0e38) {
                        inside = false;
                    }
                    if (b0 < k_end) {
                        begin = b0;
                        skip = skippable(st, idx);
                        break;
                    }
                    if (!inside) {
                        begin = 0u;
                        break;
                    }
                }
            }
            k = select(begin, k_end, skip);
            continue;
        }
        visit(&st, s, r, k, point(r, s, k), vec3<f32>(0.0));
        k++;
    }
    return st;
}

fn finish(st: Ray, s: Segments, r: IndexRay, d: vec3<f32>) -> vec4<f32> {
    if (MODE == 0u) {
        return vec4<f32>(st.full * P.step + st.last * (s.last / P.unit), 0.0, 0.0, 1.0);
    }
    if ((MODE == 1u || MODE == 2u) && CHANNELS > 0u) {
        return extremum_pixel(st);
    }
    if (MODE == 1u || MODE == 2u) {
        var t = 0.0;
        if (st.found) {
            t = window_unit(st.best, P.window.x, P.window.y);
        }
        return value_color(t);
    }
    if (MODE == 3u) {
        return vec4<f32>(clamp(st.rgb + st.trans * P.background, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0 - st.trans);
    }
    if (!st.hit) {
        return background_pixel();
    }
    // Bisection: the crossing to 1/1024 of a step.
    var a = st.prev_t;
    var b = st.hit_t;
    for (var i = 0; i < 10; i++) {
        let m = 0.5 * (a + b);
        if ((sample(r.o + r.d * m) >= P.iso_value) == st.prev_above) {
            a = m;
        } else {
            b = m;
        }
    }
    let hit = r.o + r.d * (0.5 * (a + b));
    let c = shade(P.iso_color, gradient(hit), d);
    return vec4<f32>(clamp(c, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
}

fn normalize_like_cpu(v: vec3<f32>) -> vec3<f32> {
    let l = sqrt(dot(v, v));
    if (l > 0.0) {
        return v / l;
    }
    return v;
}

// The colour of pixel (x, y): the body of both entry points.
fn render_pixel(x: u32, y: u32) -> vec4<f32> {
    // Camera::ray
    let u = ((f32(x) + 0.5) / f32(P.width) * 2.0 - 1.0) * P.aspect * P.half_height;
    let v = (1.0 - (f32(y) + 0.5) / f32(P.height) * 2.0) * P.half_height;
    var o = P.eye;
    var d = P.forward;
    if (P.projection == 0u) {
        d = normalize_like_cpu(P.forward + P.right * u + P.up * v);
    } else {
        o = P.eye + P.right * u + P.up * v;
    }
    let te = clip_ray(o, d);
    if (!(te.y > te.x)) {
        return background_pixel();
    }
    if (CHANNELS > 0u) {
        load_channel_params();
    }
    var offset = 0.5;
    if ((P.flags & FLAG_JITTER) != 0u) {
        offset = jitter_fraction(P.jitter_seed, x, y);
    }
    if (BRICKED) {
        return render_banded(o, d, te, offset);
    }
    let s = segments(te.x, te.y, P.dt, offset, P.max_samples);
    let oi = (o - P.offset) * P.inv_spacing;
    let di = d * P.inv_spacing;
    let r = IndexRay(oi, di, oi + di * (s.t_entry + s.offset * s.dt), di * s.dt, oi + di * seg_t(s, s.count - 1u));
    if ((P.flags & FLAG_CAP) != 0u && CUT.w > 0.0) {
        if (MODE == 4u) {
            // The cap: a ray entering the object through the cut hits the cut face.
            if (sample(r.o + r.d * s.t_entry) >= P.iso_value) {
                return vec4<f32>(clamp(shade(P.iso_color, CUT.xyz, d), vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
            }
        } else if (MODE == 3u && SHADE) {
            CAP_K = samples_within(s, CAP_DEPTH * P.unit);
        }
    }
    if ((MODE == 1u || MODE == 2u) && P.skip != 0u && far_end_first(s, r)) {
        return finish(march_back(fresh_ray(), s, r), s, r, d);
    }
    return finish(march(fresh_ray(), s, r, d), s, r, d);
}

// What a ray carries from one band to the next.
struct Banded {
    st: Ray,
    xsum: f32,
    s: Segments,
    r: IndexRay,
    going: bool,
};

// Band i's stretch of the ray, from its level.
fn band(i: u32, b: Banded, o: vec3<f32>, d: vec3<f32>, te: vec2<f32>, offset: f32, cos: f32) -> Banded {
    var out = b;
    let span = band_span(te.x, te.y, P.band_near[i], P.band_far[i], cos);
    if (!(span.y > span.x)) {
        return out;
    }
    LV = header(P.band_header[i]);
    BAND = i;
    let s = segments(span.x, span.y, P.band_dt[i], offset, P.band_max[i]);
    let oi = (o - LV.offset) * LV.inv_spacing;
    let di = d * LV.inv_spacing;
    let r = IndexRay(oi, di, oi + di * (s.t_entry + s.offset * s.dt), di * s.dt, oi + di * seg_t(s, s.count - 1u));
    if ((MODE == 1u || MODE == 2u) && P.skip != 0u && far_end_first(s, r)) {
        out.st = march_back(out.st, s, r);
    } else {
        out.st = march(out.st, s, r, d);
    }
    if (MODE == 0u) {
        out.xsum += out.st.full * P.band_step[i] + out.st.last * (s.last / P.unit);
        out.st.full = 0.0;
        out.st.last = 0.0;
    }
    out.s = s;
    out.r = r;
    out.going = !((MODE == 3u && out.st.trans <= 1.0 - P.early_termination) || (MODE == 4u && out.st.hit));
    return out;
}

// Bricked (render_banded on the CPU): each band's stretch of the ray from
// its level, near to far, the ray's state carried from one to the next. The
// bands are written out one after another, not looped over: a loop around
// the sample loop runs lane by lane on software GPUs.
fn render_banded(o: vec3<f32>, d: vec3<f32>, te: vec2<f32>, offset: f32) -> vec4<f32> {
    var cos = 1.0;
    if (P.projection == 0u) {
        cos = dot(d, P.forward);
    }
    // −0.0: adding the first stretch's sum gives its bits exactly.
    var b = Banded(fresh_ray(), bitcast<f32>(0x80000000u), segments(te.x, te.y, P.dt, offset, P.max_samples), IndexRay(o, d, o, d, o), true);
    b = band(0u, b, o, d, te, offset, cos);
    if (b.going && P.band_count > 1u) {
        b = band(1u, b, o, d, te, offset, cos);
    }
    if (b.going && P.band_count > 2u) {
        b = band(2u, b, o, d, te, offset, cos);
    }
    if (b.going && P.band_count > 3u) {
        b = band(3u, b, o, d, te, offset, cos);
    }
    if (MODE == 0u) {
        return vec4<f32>(b.xsum, 0.0, 0.0, 1.0);
    }
    return finish(b.st, b.s, b.r, d);
}

// BEGIN compute entry point (left out where there are no storage buffers)
// Compute: one invocation per pixel into a storage buffer.
@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= P.width || gid.y >= P.height) {
        return;
    }
    out_pixels[gid.y * P.width + gid.x] = render_pixel(gid.x, gid.y);
}
// END compute entry point

// Fragment: a full-screen triangle into an Rgba32Float target (or a window).
@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let x = f32(i32(i & 1u) * 4 - 1);
    let y = f32(i32(i >> 1u) * 4 - 1);
    return vec4<f32>(x, y, 0.0, 1.0);
}

@fragment
fn fs_main(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    // Fragment centres sit at (x + 0.5, y + 0.5), row 0 at the top.
    return render_pixel(u32(pos.x), u32(pos.y));
}

// Fragment, for display: the finished pixel as `render` returns it, X-ray
// through its window (Resolved::finish_xray), opaque, into an 8-bit target.
@fragment
fn fs_display(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    var c = render_pixel(u32(pos.x), u32(pos.y));
    if (MODE == 0u) {
        if (c.a > 0.0) {
            c = value_color(window_unit(c.r, P.window.x, P.window.y));
        } else {
            c = background_pixel();
        }
    }
    return vec4<f32>(c.rgb, 1.0);
}
