//! voxray-gpu: the GPU raycaster (wgpu, WGSL beside this module in
//! `raycast.wgsl`). It reads the same `Resolved` settings as the CPU
//! reference and mirrors its math function by function; the parity tests
//! hold the two within a stated tolerance.
//!
//! One shader function casts a pixel's ray, called from a fragment shader
//! (the default; read back), a compute shader (where `Rgba32Float` cannot be
//! drawn into; read back) or a display fragment shader that leaves the
//! finished frame in an 8-bit texture for a window. The volume lives in a 3-D
//! texture (`R8Unorm` for 8-bit data, `R32Float` otherwise), filtered by the
//! texture unit where the adapter filters float textures, else interpolated
//! in the shader exactly as the CPU does; the transfer function in a 256×1
//! texture (see ARCHITECTURE.md).
//!
//! Errors: every call voxray makes on the device runs inside wgpu error
//! scopes (validation, out of memory, internal), so a wgpu error becomes an
//! `Err` naming what failed, never wgpu's default handler (which panics). A
//! lost device makes that call and every later one an `Err` starting
//! "GPU device lost".

#![warn(missing_docs)]

pub mod bricked;
mod params;

pub use params::Params;

/// The wgpu this crate is built on, for hosts that share its device.
pub use wgpu;
pub use wgpu::Backends;

use std::collections::HashMap;
use std::ops::Deref;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::{mpsc, Arc, Mutex, OnceLock};
use voxray_core::blocks::RADIUS_CAP;
use voxray_core::{
    with_voxels, Camera, Error, Image, Mode, RenderSettings, Resolved, Result, Scalar, Volume,
};

/// How `GpuContext::with_options` opens a context.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GpuOptions {
    /// The backends to try; `None`: those `WGPU_BACKEND` names, else all.
    pub backends: Option<wgpu::Backends>,
    /// Interpolate trilinearly in the shader (`textureLoad` and the CPU's
    /// operations in the CPU's order) even where the texture unit can filter
    /// float textures. Slower, and the CPU's bytes on lavapipe; what users of
    /// adapters without `FLOAT32_FILTERABLE` always get. Tests use it to
    /// check that path on any adapter.
    pub shader_filtering: bool,
    /// Keep the empty-space blocks in a 2-D texture instead of a storage
    /// buffer, as adapters whose fragment shaders have no storage buffers
    /// (WebGL2) always do; such contexts have no compute stage either. Tests
    /// use it to check that path on any adapter.
    pub texture_blocks: bool,
}

/// A wgpu call that a test asks to fail on purpose (`GpuContext::inject_fault`),
/// so that the error handling of each stage can be checked.
#[doc(hidden)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Fault {
    /// The next pipeline made names an entry point the shader lacks.
    Pipeline = 1,
    /// The next volume texture is made without `COPY_DST`, so its upload fails.
    Upload = 2,
    /// The next frame's uniform buffer is made without `UNIFORM` usage, so binding it fails.
    Frame = 3,
}

/// An adapter and device, made once and shared by renderers.
pub struct GpuContext {
    /// The device every renderer on this context creates its resources on.
    pub device: wgpu::Device,
    /// The device's queue: uploads and frame submissions.
    pub queue: wgpu::Queue,
    /// The adapter's name, backend and type (`describe`).
    pub adapter_info: wgpu::AdapterInfo,
    /// The device's limits: uploads and frames larger than these are refused with an `Err`.
    pub limits: wgpu::Limits,
    module: wgpu::ShaderModule,
    pipeline_layout: wgpu::PipelineLayout,
    layout: wgpu::BindGroupLayout,
    /// One pipeline per variant of the shader, made on first use.
    pipelines: Mutex<HashMap<Variant, wgpu::ComputePipeline>>,
    /// The same for the fragment-shader path.
    /// Keyed also by the target: Rgba32Float (read back) or Rgba8Unorm (display).
    render_pipelines: Mutex<HashMap<(Variant, bool), wgpu::RenderPipeline>>,
    sampler: wgpu::Sampler,
    /// Trilinear sampling by the texture unit (else in the shader).
    pub hw_filter: bool,
    /// The adapter can draw into Rgba32Float (else the fragment stage falls back to compute).
    pub fragment_ok: bool,
    /// The empty-space blocks live in a 2-D texture (`BLOCK_ROW` wide), not a
    /// storage buffer, and there is no compute stage: where fragment shaders
    /// have no storage buffers (WebGL2), or `GpuOptions::texture_blocks`.
    pub texture_blocks: bool,
    /// Set once the device is lost (by wgpu's device-lost callback, or a
    /// failed poll) or the context could not be set up: every later call
    /// returns this message as its error.
    broken: Arc<OnceLock<String>>,
    /// A `Fault` to inject (0: none).
    fault: AtomicU8,
}

/// Runs `f` inside error scopes for every kind of wgpu error, so that none
/// reaches the device's uncaptured-error handler (wgpu's default one
/// panics); the first error caught becomes an `Err` saying `what` failed.
/// Scopes are per thread: this covers the calls `f` makes on this thread.
fn capture<T>(device: &wgpu::Device, what: &str, f: impl FnOnce() -> T) -> Result<T> {
    let (out, status) = capture_keeping(device, what, f);
    status.map(|()| out)
}

/// `capture`, returning what `f` made even when an error was caught (wgpu
/// then hands back an invalid object, which is still a handle).
fn capture_keeping<T>(device: &wgpu::Device, what: &str, f: impl FnOnce() -> T) -> (T, Result<()>) {
    if !scopes_can_block() {
        // A browser's WebGPU answers an error scope through the page's event
        // loop, which cannot run while this waits: errors go to the device's
        // uncaptured-error handler instead (the web viewer shows them).
        return (f(), Ok(()));
    }
    let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
    let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let internal = device.push_error_scope(wgpu::ErrorFilter::Internal);
    let out = f();
    // Popped in the reverse order of pushing (wgpu requires it).
    let internal = pollster::block_on(internal.pop());
    let validation = pollster::block_on(validation.pop());
    let oom = pollster::block_on(oom.pop());
    let status = if let Some(e) = oom {
        Err(Error::invalid(format!(
            "GPU out of memory while {what} ({}); use --backend cpu or a smaller volume or image",
            one_line(&e.to_string())
        )))
    } else if let Some(e) = validation.or(internal) {
        Err(Error::invalid(format!(
            "GPU error while {what}: {}",
            one_line(&e.to_string())
        )))
    } else {
        Ok(())
    };
    (out, status)
}

/// Set when a context is made on a browser's WebGPU (wasm is single-threaded:
/// one flag serves the page).
#[cfg(target_arch = "wasm32")]
static BROWSER_WEBGPU: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether an error scope's result can be waited for here: everywhere but on
/// a browser's WebGPU, whose answers come through the JavaScript event loop.
fn scopes_can_block() -> bool {
    #[cfg(target_arch = "wasm32")]
    {
        !BROWSER_WEBGPU.load(Ordering::Relaxed)
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        true
    }
}

/// Width of the block table's texture (`GpuContext::texture_blocks`): block
/// `b` is texel (b mod BLOCK_ROW, b / BLOCK_ROW). The shader's copy is in
/// `shader_source`.
const BLOCK_ROW: usize = 1024;
/// Page-table entries per row of its texture (the shader's `PAGE_ROW`).
pub(crate) const PAGE_ROW: usize = 1024;

/// The raycast shader's WGSL: `raycast.wgsl` as it is, or, with
/// `texture_blocks`, its storage bindings replaced by the block table's
/// texture and its compute entry point left out (GLSL ES 3.0, which WebGL2
/// runs, has neither storage buffers nor compute shaders).
pub(crate) fn shader_source(texture_blocks: bool) -> String {
    let wgsl = include_str!("raycast.wgsl");
    if !texture_blocks {
        return wgsl.to_string();
    }
    let cut = |s: &str, begin: &str, end: &str, with: &str| -> String {
        let a = s.find(begin).expect("raycast.wgsl marks the section");
        let b = a + s[a..].find(end).expect("raycast.wgsl ends the section") + end.len();
        format!("{}{}{}", &s[..a], with, &s[b..])
    };
    let table = format!(
        "// The block table, BLOCK_ROW texels a row (lib.rs, `texture_blocks`).
@group(0) @binding(4) var block_table: texture_2d<f32>;
const BLOCK_ROW: u32 = {BLOCK_ROW}u;
fn block_info_at(b: u32) -> vec4<f32> {{
    return textureLoad(block_table, vec2<i32>(i32(b % BLOCK_ROW), i32(b / BLOCK_ROW)), 0);
}}"
    );
    let s = cut(
        wgsl,
        "// BEGIN storage bindings",
        "// END storage bindings",
        &table,
    );
    cut(
        &s,
        "// BEGIN compute entry point",
        "// END compute entry point",
        "",
    )
}

/// wgpu's error text is an indented tree over several lines: one line of it.
fn one_line(s: &str) -> String {
    s.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The text of a caught panic's payload.
fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<String>()
        .cloned()
        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "unknown error".into())
}

/// The runtime checks wgpu builds into the raycast shader: every check but
/// the injected bounds checks. Loop bounding is on: it cost nothing
/// measurable on lavapipe (within the ±5 % noise of the bench), where bounds
/// checks cost 3–25 %; see the SAFETY comment in `make_shader`.
fn runtime_checks() -> wgpu::ShaderRuntimeChecks {
    let mut checks = wgpu::ShaderRuntimeChecks::checked();
    checks.bounds_checks = false;
    checks
}

impl GpuContext {
    /// Opens the first adapter the environment allows (`WGPU_BACKEND`,
    /// `WGPU_ADAPTER_NAME` are honoured), falling back to software adapters.
    pub fn new() -> Result<GpuContext> {
        Self::with_options(GpuOptions::default())
    }

    /// As `new`, on the given backends only (tests use it to check the GL
    /// backend beside Vulkan).
    pub fn with_backends(backends: wgpu::Backends) -> Result<GpuContext> {
        Self::with_options(GpuOptions {
            backends: Some(backends),
            ..Default::default()
        })
    }

    /// As `new`, with the given options (backends, shader-side filtering).
    pub fn with_options(options: GpuOptions) -> Result<GpuContext> {
        #[cfg(target_arch = "wasm32")]
        {
            let _ = options;
            Err(Error::invalid(
                "in a browser the device is made asynchronously: wrap one with GpuContext::from_device",
            ))
        }
        #[cfg(not(target_arch = "wasm32"))]
        pollster::block_on(Self::new_async(options))
    }

    #[cfg(not(target_arch = "wasm32"))]
    async fn new_async(opts: GpuOptions) -> Result<GpuContext> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        if let Some(b) = opts.backends {
            desc.backends = b;
        }
        let instance = wgpu::Instance::new(desc);
        let options = |fallback| wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: fallback,
            compatible_surface: None,
            ..Default::default()
        };
        let adapter = match instance.request_adapter(&options(false)).await {
            Ok(a) => a,
            Err(_) => instance
                .request_adapter(&options(true))
                .await
                .map_err(|e| {
                    Error::invalid(format!("no GPU adapter found ({e}); use --backend cpu"))
                })?,
        };
        let (device, queue) = adapter
            .request_device(&Self::device_descriptor(&adapter))
            .await
            .map_err(|e| {
                Error::invalid(format!(
                    "cannot open the GPU device {}: {e}",
                    adapter.get_info().name
                ))
            })?;
        // This device is voxray's own: an error in a call made outside
        // voxray's scopes (a caller's own use of `ctx.device`) is printed
        // rather than panicking, as wgpu's default handler would.
        device.on_uncaptured_error(Arc::new(|e| {
            eprintln!("voxray-gpu: wgpu error: {}", one_line(&e.to_string()))
        }));
        let ctx = Self::build(
            &adapter,
            device,
            queue,
            opts.shader_filtering,
            opts.texture_blocks,
        );
        ctx.check()?;
        Ok(ctx)
    }

    /// What voxray asks of a device: every limit the adapter has (big
    /// volumes need its real ones) and float filtering where offered. A host
    /// that makes the device itself (the viewer's eframe) asks with this.
    pub fn device_descriptor(adapter: &wgpu::Adapter) -> wgpu::DeviceDescriptor<'static> {
        // Filtering float textures in hardware (the texture unit, or llvmpipe's
        // generated sampler) beats eight loads and seven lerps in the shader.
        let float_filter = adapter
            .features()
            .contains(wgpu::Features::FLOAT32_FILTERABLE);
        wgpu::DeviceDescriptor {
            label: Some("voxray"),
            required_features: if float_filter {
                wgpu::Features::FLOAT32_FILTERABLE
            } else {
                wgpu::Features::empty()
            },
            required_limits: adapter.limits(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }
    }

    /// The context on a device made elsewhere (with `device_descriptor`, or
    /// not: the features and limits it has are what the renderer uses).
    /// It sets the device's device-lost callback (replacing any other) and
    /// leaves its uncaptured-error handler alone. If the shader or its
    /// layouts cannot be made on this device, the context keeps the error and
    /// every renderer call returns it; `from_device_with` returns it at once.
    pub fn from_device(
        adapter: &wgpu::Adapter,
        device: wgpu::Device,
        queue: wgpu::Queue,
    ) -> GpuContext {
        Self::build(adapter, device, queue, false, false)
    }

    /// As `from_device`, optionally forcing shader-side filtering (see
    /// `GpuOptions::shader_filtering`), and returning a setup error.
    pub fn from_device_with(
        adapter: &wgpu::Adapter,
        device: wgpu::Device,
        queue: wgpu::Queue,
        shader_filtering: bool,
    ) -> Result<GpuContext> {
        let ctx = Self::build(adapter, device, queue, shader_filtering, false);
        ctx.check()?;
        Ok(ctx)
    }

    fn build(
        adapter: &wgpu::Adapter,
        device: wgpu::Device,
        queue: wgpu::Queue,
        shader_filtering: bool,
        texture_blocks: bool,
    ) -> GpuContext {
        let broken = Arc::new(OnceLock::new());
        {
            let broken = broken.clone();
            device.set_device_lost_callback(move |reason, message| {
                let _ = broken.set(if message.is_empty() {
                    format!("GPU device lost: {reason:?}")
                } else {
                    format!("GPU device lost: {message} ({reason:?})")
                });
            });
        }
        let adapter_info = adapter.get_info();
        #[cfg(target_arch = "wasm32")]
        if adapter_info.backend == wgpu::Backend::BrowserWebGpu {
            BROWSER_WEBGPU.store(true, Ordering::Relaxed);
        }
        let limits = device.limits();
        // Fragment shaders with storage buffers (the output and the block
        // table): not on WebGL2, whose GLSL ES 3.0 has none.
        let texture_blocks = texture_blocks
            || limits.max_storage_buffers_per_shader_stage < 2
            || !adapter.get_downlevel_capabilities().flags.contains(
                wgpu::DownlevelFlags::FRAGMENT_STORAGE | wgpu::DownlevelFlags::COMPUTE_SHADERS,
            );
        let hw_filter = !shader_filtering
            && device
                .features()
                .contains(wgpu::Features::FLOAT32_FILTERABLE);
        // The fragment path draws into Rgba32Float, which downlevel (GL) adapters cannot.
        let fragment_ok = adapter
            .get_texture_format_features(wgpu::TextureFormat::Rgba32Float)
            .allowed_usages
            .contains(wgpu::TextureUsages::RENDER_ATTACHMENT);
        let ((module, layout, pipeline_layout, sampler), status) =
            capture_keeping(&device, "making the raycast shader and its layouts", || {
                Self::make_shader(&device, hw_filter, texture_blocks)
            });
        if let Err(e) = status {
            // Every call checks `broken` before it uses what was made here.
            let _ = broken.set(e.to_string());
        }
        GpuContext {
            device,
            queue,
            adapter_info,
            limits,
            module,
            pipeline_layout,
            layout,
            pipelines: Mutex::new(HashMap::new()),
            render_pipelines: Mutex::new(HashMap::new()),
            sampler,
            hw_filter,
            fragment_ok,
            texture_blocks,
            broken,
            fault: AtomicU8::new(0),
        }
    }

    /// The raycast shader, its bind-group and pipeline layouts, and the volume's sampler.
    fn make_shader(
        device: &wgpu::Device,
        hw_filter: bool,
        texture_blocks: bool,
    ) -> (
        wgpu::ShaderModule,
        wgpu::BindGroupLayout,
        wgpu::PipelineLayout,
        wgpu::Sampler,
    ) {
        // SAFETY: of wgpu's runtime checks only the injected bounds checks
        // are off (they cost a clamp per texel load on software drivers, 3–25 %
        // of a frame on lavapipe), so the shader must never index out of
        // range, and it does not by construction. Every position is finite:
        // the camera, step and image size are validated before a frame
        // (`RenderSettings::resolve_frame`), so ray origins, directions and
        // distances are finite. Texel coordinates are clamped into the
        // volume before loading (`sample`, `cell` and `gradient` clamp to
        // [0, dims − 1] and the cell corner to dims − 2, stepping to a
        // neighbour cell only where one exists); table indices lie in
        // 0..=255 (the coordinate is clamped to [0, 255], the entry to
        // 254 + 1; NaN values never reach the table, being outside every
        // window and clip range); block indices come from `block_of`
        // (clamped to count − 1 whatever its input) or a DDA whose position
        // is range-checked before use, and every axis has at least one block;
        // pixels past the image return before writing `out_pixels` (compute)
        // and the display pass does not write it. Loop bounding stays on
        // (`runtime_checks`), though every loop is bounded by its inputs as
        // well: the sample loops by `Params::max_samples`, the DDA loops by
        // the block counts (each turn moves one block along one axis).
        let module = unsafe {
            device.create_shader_module_trusted(
                wgpu::ShaderModuleDescriptor {
                    label: Some("raycast.wgsl"),
                    source: wgpu::ShaderSource::Wgsl(shader_source(texture_blocks).into()),
                },
                runtime_checks(),
            )
        };
        let visibility = if texture_blocks {
            wgpu::ShaderStages::FRAGMENT
        } else {
            wgpu::ShaderStages::COMPUTE | wgpu::ShaderStages::FRAGMENT
        };
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility,
            ty,
            count: None,
        };
        let uniform = wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let mut entries = vec![
            entry(0, uniform),
            entry(
                1,
                wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float {
                        filterable: hw_filter,
                    },
                    view_dimension: wgpu::TextureViewDimension::D3,
                    multisampled: false,
                },
            ),
            entry(
                2,
                wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
            ),
            // Bricked levels' page table (a 1×1 stand-in otherwise).
            entry(
                6,
                wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
            ),
            entry(
                5,
                wgpu::BindingType::Sampler(if hw_filter {
                    wgpu::SamplerBindingType::Filtering
                } else {
                    wgpu::SamplerBindingType::NonFiltering
                }),
            ),
        ];
        if texture_blocks {
            entries.push(entry(
                4,
                wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
            ));
        } else {
            entries.extend([
                entry(
                    3,
                    wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage { read_only: false },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                ),
                entry(
                    4,
                    wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage { read_only: true },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                ),
            ]);
        }
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("raycast"),
            entries: &entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("raycast"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let filter = if hw_filter {
            wgpu::FilterMode::Linear
        } else {
            wgpu::FilterMode::Nearest
        };
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("volume"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            address_mode_w: wgpu::AddressMode::ClampToEdge,
            mag_filter: filter,
            min_filter: filter,
            ..Default::default()
        });
        (module, layout, pipeline_layout, sampler)
    }

    /// Err once the device is lost or the context could not be set up.
    fn check(&self) -> Result<()> {
        match self.broken.get() {
            Some(m) => Err(Error::invalid(m.clone())),
            None => Ok(()),
        }
    }

    /// Polls the device (waiting for its work with `wait`) and says whether
    /// it is still usable. wgpu panics when polling a device whose driver
    /// failed; that panic is caught and the device counted as lost.
    fn poll(&self, wait: bool) -> Result<()> {
        self.check()?;
        let poll_type = if wait {
            wgpu::PollType::wait_indefinitely()
        } else {
            wgpu::PollType::Poll
        };
        let polled =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.device.poll(poll_type)));
        match polled {
            Ok(Ok(_)) => {}
            Ok(Err(e)) => return Err(Error::invalid(format!("GPU failed while rendering: {e}"))),
            Err(p) => {
                let _ = self
                    .broken
                    .set(format!("GPU device lost: {}", one_line(&panic_text(&*p))));
            }
        }
        // The device-lost callback runs inside poll.
        self.check()
    }

    /// Waits until the GPU has finished the work submitted so far. Err if
    /// the device is lost (now or before), never a panic. For hosts that
    /// wait on a frame from `render_to_texture`.
    pub fn wait(&self) -> Result<()> {
        self.poll(true)
    }

    /// `capture` for this context: also Err when the device is (or gets)
    /// lost, which explains whatever else failed.
    fn scoped<T>(&self, what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        self.check()?;
        let out = capture(&self.device, what, f);
        self.check()?;
        out?
    }

    /// Makes the next wgpu call of the given kind fail (tests of the error paths).
    #[doc(hidden)]
    pub fn inject_fault(&self, fault: Fault) {
        self.fault.store(fault as u8, Ordering::SeqCst);
    }

    /// Whether `fault` was injected (and clears it).
    fn take_fault(&self, fault: Fault) -> bool {
        self.fault
            .compare_exchange(fault as u8, 0, Ordering::SeqCst, Ordering::SeqCst)
            .is_ok()
    }

    /// The shader's override constants for one pipeline.
    fn constants(&self, v: Variant) -> [(&'static str, f64); 8] {
        [
            ("MODE", v.mode as f64),
            ("SHADE", v.shade as u32 as f64),
            ("LINEAR", v.linear as u32 as f64),
            ("HW_FILTER", self.hw_filter as u32 as f64),
            ("BRICKED", v.bricked as u32 as f64),
            ("PREINT", v.preint as u32 as f64),
            ("CUBIC", v.cubic as u32 as f64),
            ("CHANNELS", v.channels as f64),
        ]
    }

    /// An entry point's name, or one the shader lacks when a test asked for a failure.
    fn entry_point(&self, name: &'static str) -> &'static str {
        if self.take_fault(Fault::Pipeline) {
            "no_such_entry_point"
        } else {
            name
        }
    }

    /// The pipeline specialised for one mode, shading and interpolation.
    /// A pipeline that fails is not kept, so a later frame tries again.
    fn pipeline(&self, v: Variant) -> Result<wgpu::ComputePipeline> {
        let mut cache = self.pipelines.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = cache.get(&v) {
            return Ok(p.clone());
        }
        let constants = self.constants(v);
        let pipeline = capture(
            &self.device,
            &format!("making the compute pipeline ({v})"),
            || {
                self.device
                    .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                        label: Some("raycast"),
                        layout: Some(&self.pipeline_layout),
                        module: &self.module,
                        entry_point: Some(self.entry_point("main")),
                        compilation_options: wgpu::PipelineCompilationOptions {
                            constants: &constants,
                            ..Default::default()
                        },
                        cache: None,
                    })
            },
        )?;
        cache.insert(v, pipeline.clone());
        Ok(pipeline)
    }

    /// The fragment-shader pipeline for one mode, shading and interpolation,
    /// drawing into `Rgba32Float`, or into `DISPLAY_FORMAT` with `display`.
    fn render_pipeline(&self, v: Variant, display: bool) -> Result<wgpu::RenderPipeline> {
        let mut cache = self
            .render_pipelines
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let key = (v, display);
        if let Some(p) = cache.get(&key) {
            return Ok(p.clone());
        }
        let constants = self.constants(v);
        let options = || wgpu::PipelineCompilationOptions {
            constants: &constants,
            ..Default::default()
        };
        let pipeline = capture(
            &self.device,
            &format!("making the fragment pipeline ({v}, display {display})"),
            || {
                self.device
                    .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                        label: Some("raycast (fragment)"),
                        layout: Some(&self.pipeline_layout),
                        vertex: wgpu::VertexState {
                            module: &self.module,
                            entry_point: Some("vs_main"),
                            compilation_options: options(),
                            buffers: &[],
                        },
                        primitive: Default::default(),
                        depth_stencil: None,
                        multisample: Default::default(),
                        fragment: Some(wgpu::FragmentState {
                            module: &self.module,
                            entry_point: Some(self.entry_point(if display {
                                "fs_display"
                            } else {
                                "fs_main"
                            })),
                            compilation_options: options(),
                            targets: &[Some(wgpu::ColorTargetState {
                                format: if display {
                                    DISPLAY_FORMAT
                                } else {
                                    wgpu::TextureFormat::Rgba32Float
                                },
                                blend: None,
                                write_mask: wgpu::ColorWrites::ALL,
                            })],
                        }),
                        multiview_mask: None,
                        cache: None,
                    })
            },
        )?;
        cache.insert(key, pipeline.clone());
        Ok(pipeline)
    }

    /// "name (backend)", for status lines and stderr.
    pub fn describe(&self) -> String {
        let info = &self.adapter_info;
        // A browser's WebGPU names no adapter (it hides the hardware).
        let name = match (info.name.as_str(), info.device_type) {
            ("", wgpu::DeviceType::Cpu) => "software adapter",
            ("", _) => "adapter",
            (n, _) => n,
        };
        format!("{name} ({:?})", info.backend)
    }
}

/// Which specialisation of the shader a frame runs (its override constants).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct Variant {
    /// `Params::mode`'s number.
    mode: u32,
    /// Shaded composite.
    shade: bool,
    /// Trilinear sampling.
    linear: bool,
    /// The volume is a pool of bricks.
    bricked: bool,
    /// Pre-integrated composite.
    preint: bool,
    /// The cubic B-spline (over trilinear fetches: `linear` is true too).
    cubic: bool,
    /// Channels mixed (0: one volume).
    channels: u32,
}

impl Variant {
    fn of(r: &Resolved, bricked: bool) -> Variant {
        let composite = r.mode == Mode::Composite;
        Variant {
            mode: params::mode_number(r.mode),
            shade: r.shade && composite,
            linear: r.linear,
            bricked,
            preint: r.preintegrated.is_some() && composite,
            cubic: r.cubic && !bricked,
            channels: if bricked { 0 } else { r.channels.len() as u32 },
        }
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "mode {}, shade {}, linear {}, bricked {}, pre-integrated {}, cubic {}, channels {}",
            self.mode, self.shade, self.linear, self.bricked, self.preint, self.cubic, self.channels
        )
    }
}

/// Writes a 3-D texture of `dims` texels, `texel_bytes` each, a slab of
/// z-slices at a time (about 16 MiB): `slab(k, n)` gives the bytes of slices
/// k..k + n, so a converted copy never doubles a large volume in memory.
fn write_slabs(
    ctx: &GpuContext,
    texture: &wgpu::Texture,
    dims: [usize; 3],
    texel_bytes: u32,
    slab: &dyn Fn(usize, usize) -> Vec<u8>,
) {
    let [x, y, z] = dims;
    let slabs = ((16 << 20) / (x * y * texel_bytes as usize).max(1)).max(1);
    let mut k = 0;
    while k < z {
        let n = slabs.min(z - k);
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d { x: 0, y: 0, z: k as u32 },
                aspect: wgpu::TextureAspect::All,
            },
            &slab(k, n),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(x as u32 * texel_bytes),
                rows_per_image: Some(y as u32),
            },
            wgpu::Extent3d {
                width: x as u32,
                height: y as u32,
                depth_or_array_layers: n as u32,
            },
        );
        k += n;
    }
}

/// The row of channel parameters after the channels' tables (raycast.wgsl's
/// `load_channel_params`): texel c is channel c's window, `WindowMap` scale
/// and `CH_*` flags, texel 4 + c its MIP/MinIP clip range.
fn channel_params(channels: &[voxray_core::channels::ResolvedChannel]) -> Vec<[f32; 4]> {
    let mut row = vec![[0.0f32; 4]; voxray_core::tf::TABLE_SIZE];
    for (c, ch) in channels.iter().enumerate() {
        let flags = (ch.kind == voxray_core::channels::ChannelKind::Labels) as u32 * CH_LABELS
            | ch.visible as u32 * CH_VISIBLE
            | ch.colorize as u32 * CH_COLORIZE;
        row[c] = [ch.window.0, ch.window.1, ch.map.scale, flags as f32];
        row[4 + c] = [ch.clip_range.0, ch.clip_range.1, 0.0, 0.0];
    }
    row
}

/// A label channel: nearest samples, looked up by index (raycast.wgsl's `CH_LABELS`).
pub(crate) const CH_LABELS: u32 = 1;
/// The channel takes part.
pub(crate) const CH_VISIBLE: u32 = 2;
/// MIP/MinIP: colour through its table.
pub(crate) const CH_COLORIZE: u32 = 4;

/// One full-screen triangle of the fragment stage into `view`.
fn draw(
    encoder: &mut wgpu::CommandEncoder,
    view: &wgpu::TextureView,
    pipeline: &wgpu::RenderPipeline,
    bind: &wgpu::BindGroup,
    clear: wgpu::Color,
) {
    let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("raycast"),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(clear),
                store: wgpu::StoreOp::Store,
            },
        })],
        ..Default::default()
    });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, bind, &[]);
    pass.draw(0..3, 0..1);
}

/// The format `render_to_texture` draws into: 8-bit RGBA, the bytes a PNG of
/// the same frame holds (not sRGB-converted; egui shows such textures as they are).
pub const DISPLAY_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Which shader stage casts the rays.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Stage {
    /// A compute shader writing a storage buffer.
    Compute,
    /// A fragment shader over a full-screen triangle into an `Rgba32Float`
    /// target: the default, about 1.25–1.35× faster than compute on lavapipe
    /// for composite, shaded composite and iso (README gives the figures).
    #[default]
    Fragment,
}

/// A volume uploaded to the GPU, ready to render frames.
///
/// `C` and `V` are how it holds the context and the volume: borrowed
/// (`&GpuContext`, `&Volume`) or shared (`Arc`, the default: a renderer that
/// owns what it renders, as a Python object or the viewer's loading thread
/// needs).
pub struct GpuRenderer<C = Arc<GpuContext>, V = Arc<Volume>>
where
    C: Deref<Target = GpuContext>,
    V: Deref<Target = Volume>,
{
    frames: Frames<C>,
    /// The volume uploaded, which settings resolve against.
    volume: V,
    field: Field,
    /// `field` with the blocks dilated for the cubic B-spline's reach
    /// (`Blocks::dilated`): the same texture, made on the first cubic frame.
    cubic_field: std::sync::OnceLock<Field>,
    /// Several channels (`set_channels`), packed four to an `Rgba32Float` texel.
    channel_field: Option<Field>,
}

/// What draws frames on a context: the cache frames reuse, and the count of
/// bytes uploaded. Shared by the dense renderer and the bricked one.
pub(crate) struct Frames<C> {
    pub(crate) ctx: C,
    /// What frames reuse; locked for the whole of a frame, so that frames
    /// from several threads take their turns on the shared buffers.
    cache: Mutex<Cache>,
    /// Bytes written to the GPU through the queue since the renderer was made.
    pub(crate) uploaded: AtomicU64,
}

/// What a frame samples: a dense volume's texture, or one level of a
/// bricked volume (its brick pool and page table), with its blocks.
pub(crate) struct Field {
    /// Unique per field: a bind group made for another field is made again.
    id: u64,
    /// Which blocks it holds: the block table is rewritten when this
    /// changes (the field's id, unless several fields share the blocks).
    pub(crate) blocks_id: u64,
    info: VolumeInfo,
    texture_view: wgpu::TextureView,
    /// Texel value × this = data value (255 for 8-bit unorm textures).
    value_scale: f32,
    /// The empty-space blocks, shared with the CPU renderer's rules.
    blocks: Arc<voxray_core::blocks::Blocks>,
    /// Bricked: the page table and the brick layout.
    pages: Option<Pages>,
    /// Several channels packed in the texture, whose blocks decide skipping together.
    channels: Option<Arc<voxray_core::channels::Channels>>,
}

impl Field {
    pub(crate) fn new(
        info: VolumeInfo,
        texture_view: wgpu::TextureView,
        value_scale: f32,
        blocks: Arc<voxray_core::blocks::Blocks>,
        pages: Option<Pages>,
    ) -> Field {
        let id = next_id();
        Field {
            id,
            blocks_id: id,
            info,
            texture_view,
            value_scale,
            blocks,
            pages,
            channels: None,
        }
    }
}

/// A number no other field or block set has had.
pub(crate) fn next_id() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

/// A bricked level's page table (per brick: its slot in the pool, or −1
/// and the value every sample of it reads) and layout.
pub(crate) struct Pages {
    pub(crate) view: wgpu::TextureView,
    /// Cells per brick edge.
    pub(crate) edge: u32,
    /// Bricks per axis.
    pub(crate) count: [u32; 3],
    /// Voxels a brick stores per axis.
    pub(crate) side: u32,
    /// Brick slots per axis of the pool texture.
    pub(crate) slots: [u32; 3],
}

/// A bricked frame's bands (`bricks::Band`), as the shader reads them:
/// per band its depths, step, pool level and sample bound, and its
/// transfer-function row (the table corrected for its step).
pub(crate) struct FrameBands {
    pub(crate) near: [f32; 4],
    pub(crate) far: [f32; 4],
    pub(crate) dt: [f32; 4],
    pub(crate) step: [f32; 4],
    pub(crate) header: [u32; 4],
    pub(crate) max: [u32; 4],
    pub(crate) count: u32,
    /// Levels in the pool.
    pub(crate) levels: u32,
    pub(crate) tables: Vec<[[f32; 4]; voxray_core::tf::TABLE_SIZE]>,
}

impl FrameBands {
    fn fill(&self, p: &mut Params) {
        p.band_near = self.near;
        p.band_far = self.far;
        p.band_dt = self.dt;
        p.band_step = self.step;
        p.band_header = self.header;
        p.band_max = self.max;
        p.band_count = self.count;
        p.level_count = self.levels;
    }
}

/// What frames keep between them, each part rebuilt only when what it
/// depends on changes: the uniform buffer (rewritten each frame: the one
/// upload of a frame that only moves the camera), the transfer-function
/// texture (rewritten when the table changes), the block table (its
/// verdicts recomputed and rewritten when the table or window changes), the
/// output and read-back buffers (per image size and stage), the bind group.
/// A frame that fails drops it all, so nothing a failed frame left can
/// poison the next.
#[derive(Default)]
struct Cache {
    params: Option<wgpu::Buffer>,
    /// The texture and the table it holds.
    table: Option<(wgpu::Texture, wgpu::TextureView, Vec<[f32; 4]>)>,
    /// The block table and what its transparency verdicts were computed under.
    blocks: Option<(BlockTable, BlockKey)>,
    /// The output of `render_with`, for the size and stage it was made for.
    output: Option<Output>,
    /// The 16-byte storage buffer that stages other than compute bind as
    /// the (unused) output.
    unused: Option<wgpu::Buffer>,
    /// The bind group, and which field and output buffer it binds.
    bind: Option<((u64, BindFor), wgpu::BindGroup)>,
    /// A 1×1 page table for fields that are not bricked.
    no_pages: Option<(wgpu::Texture, wgpu::TextureView)>,
}

/// What the blocks' transparency verdicts depend on: the table and the
/// window (composite), or nothing (other modes: no block is transparent).
/// Pre-integrated frames key also by their step's bits (the reach of a segment).
type BlockKey = (u64, Option<(Vec<[f32; 4]>, (f32, f32), Option<u32>)>);

/// The output buffer a bind group binds.
#[derive(Clone, Copy, PartialEq, Eq)]
enum BindFor {
    /// The compute stage's pixels, for this image size.
    Pixels(u32, u32),
    /// The 16-byte stand-in (or none, where there are no storage buffers).
    Unused,
}

/// A frame's output and read-back for one image size and stage.
struct Output {
    key: (u32, u32, Stage),
    /// The compute stage's storage output.
    pixels: Option<wgpu::Buffer>,
    /// The fragment stage's render target.
    target: Option<wgpu::Texture>,
    staging: wgpu::Buffer,
    /// Bytes per row in `staging` (texture copies pad rows to 256 bytes).
    row_bytes: u64,
}

/// Where a frame's block verdicts are bound: a storage buffer, or a texture
/// where fragment shaders have no storage buffers (`texture_blocks`).
enum BlockTable {
    Buffer(wgpu::Buffer),
    Texture(wgpu::Texture, wgpu::TextureView),
}

pub(crate) struct VolumeInfo {
    pub(crate) dims: [usize; 3],
    pub(crate) spacing: voxray_core::Vec3,
    /// One unit step in world units (level 0's, for a coarser level).
    pub(crate) unit: f32,
    /// The box rays are cast through (level 0's).
    pub(crate) box_size: voxray_core::Vec3,
    /// Where voxel (0, 0, 0) lies (0, except for a coarser level).
    pub(crate) offset: voxray_core::Vec3,
}

impl<C: Deref<Target = GpuContext>, V: Deref<Target = Volume>> GpuRenderer<C, V> {
    /// Uploads the volume once. A volume past the device's 3-D texture size
    /// gets an error saying both sizes; a failed upload (out of memory) an
    /// error naming the volume. The renderer shares the context and the
    /// volume, so it can outlive the caller's references (a Python object,
    /// the viewer's loading thread).
    pub fn new(ctx: C, volume: V) -> Result<Self> {
        voxray_core::settings::check_volume(&volume)?;
        let blocks = voxray_core::blocks::Blocks::new(&volume)?;
        if ctx.texture_blocks {
            let rows = blocks.min.len().div_ceil(BLOCK_ROW);
            if rows > ctx.limits.max_texture_dimension_2d as usize {
                let [x, y, z] = volume.dims;
                return Err(Error::invalid(format!(
                    "{}: {x}×{y}×{z} voxels need a block table of {rows} rows, more than this GPU's largest 2-D texture ({}, {}); use --backend cpu",
                    volume.name,
                    ctx.limits.max_texture_dimension_2d,
                    ctx.describe()
                )));
            }
        }
        let (texture_view, value_scale) = Self::upload_checked(&ctx, &volume)?;
        let bytes_uploaded = volume.data.len() as u64 * if value_scale == 255.0 { 1 } else { 4 };
        let field = Field::new(
            VolumeInfo {
                dims: volume.dims,
                spacing: volume.spacing_vec(),
                unit: volume.unit_step() as f32,
                box_size: volume.box_size(),
                offset: voxray_core::Vec3::ZERO,
            },
            texture_view,
            value_scale,
            Arc::new(blocks),
            None,
        );
        Ok(GpuRenderer {
            frames: Frames::new(ctx, bytes_uploaded),
            volume,
            field,
            cubic_field: std::sync::OnceLock::new(),
            channel_field: None,
        })
    }

    /// Renders `channels` (whose channel 0 is this renderer's volume) mixed
    /// in every frame from here on (`voxray_core::channels`): uploads them
    /// packed, 16 bytes a voxel. Errors when their grid is not the volume's,
    /// or the upload fails.
    pub fn set_channels(&mut self, channels: Arc<voxray_core::channels::Channels>) -> Result<()> {
        let ctx = &self.frames.ctx;
        if channels.dims != self.volume.dims {
            return Err(Error::invalid(format!(
                "{}: the channels' grid is not the volume's",
                self.volume.name
            )));
        }
        let [x, y, z] = channels.dims;
        let bytes = (x * y * z) as u64 * 16;
        if bytes > ctx.limits.max_buffer_size {
            return Err(Error::invalid(format!(
                "{}: {} channels take {bytes} bytes, more than this GPU's largest buffer ({} bytes); use --backend cpu",
                self.volume.name, channels.count, ctx.limits.max_buffer_size
            )));
        }
        let what = format!("uploading {} channels of {} ({x}×{y}×{z})", channels.count, self.volume.name);
        let view = ctx.scoped(&what, || Ok(Self::upload_channels(ctx, &channels)))?;
        self.frames.uploaded.fetch_add(bytes, Ordering::Relaxed);
        let f = &self.field;
        let mut field = Field::new(VolumeInfo { ..f.info }, view, 1.0, f.blocks.clone(), None);
        field.channels = Some(channels);
        self.channel_field = Some(field);
        Ok(())
    }

    /// The packed channels' 3-D texture, written slab by slab.
    fn upload_channels(ctx: &GpuContext, channels: &voxray_core::channels::Channels) -> wgpu::TextureView {
        let [x, y, z] = channels.dims;
        let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("channels"),
            size: wgpu::Extent3d {
                width: x as u32,
                height: y as u32,
                depth_or_array_layers: z as u32,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format: wgpu::TextureFormat::Rgba32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let slice = x * y;
        write_slabs(ctx, &texture, channels.dims, 16, &|k, n| {
            bytemuck::cast_slice(&channels.data[k * slice..(k + n) * slice]).to_vec()
        });
        texture.create_view(&Default::default())
    }

    /// The channels it mixes, if it was given several (`set_channels`).
    pub fn channels(&self) -> Option<&Arc<voxray_core::channels::Channels>> {
        self.channel_field.as_ref().and_then(|f| f.channels.as_ref())
    }

    /// `RenderSettings::resolve_frame`, with the channels it holds resolved too.
    fn resolve(&self, settings: &RenderSettings, camera: &Camera, width: u32, height: u32) -> Result<Resolved> {
        let mut r = settings.resolve_frame(&self.volume, camera, width, height)?;
        match self.channels() {
            Some(ch) => r.channels = voxray_core::channels::resolve(settings, &r, ch)?,
            None if !settings.channels.is_empty() => {
                return Err(Error::invalid(format!(
                    "the settings describe {} channels beyond the first, the renderer holds one volume",
                    settings.channels.len()
                )))
            }
            None => {}
        }
        Ok(r)
    }

    /// The field a frame of `r` samples: the cubic B-spline reads two voxels
    /// away, so its skipping needs the dilated blocks.
    fn field_for(&self, r: &Resolved) -> &Field {
        if let (false, Some(f)) = (r.channels.is_empty(), &self.channel_field) {
            return f;
        }
        if !r.cubic {
            return &self.field;
        }
        self.cubic_field.get_or_init(|| {
            let f = &self.field;
            Field::new(
                VolumeInfo { ..f.info },
                f.texture_view.clone(),
                f.value_scale,
                Arc::new(f.blocks.dilated()),
                None,
            )
        })
    }

    /// Bytes written to the GPU through the queue since the renderer was
    /// made: the volume, then per frame the uniforms (a few hundred bytes)
    /// and whatever a changed setting needs (the transfer function, 4 kB; the
    /// block table's verdicts, 16 bytes a block).
    pub fn bytes_uploaded(&self) -> u64 {
        self.frames.uploaded.load(Ordering::Relaxed)
    }

    /// The volume it renders.
    pub fn volume(&self) -> &Volume {
        &self.volume
    }

    /// The context it renders on.
    pub fn context(&self) -> &GpuContext {
        &self.frames.ctx
    }

    /// Checks the volume against the device's limits and uploads it: the
    /// texture's view and the texel-to-data scale.
    fn upload_checked(ctx: &GpuContext, volume: &Volume) -> Result<(wgpu::TextureView, f32)> {
        ctx.poll(false)?;
        let max = ctx.limits.max_texture_dimension_3d as usize;
        let [x, y, z] = volume.dims;
        if volume.dims.iter().any(|&d| d > max) {
            return Err(Error::invalid(format!(
                "{}: {x}×{y}×{z} voxels exceed this GPU's largest 3-D texture ({max} per side, {}); use --backend cpu",
                volume.name,
                ctx.describe()
            )));
        }
        let bytes = (x * y * z) as u64 * 4;
        if bytes > ctx.limits.max_buffer_size {
            return Err(Error::invalid(format!(
                "{}: {bytes} bytes of voxels exceed this GPU's largest buffer ({} bytes); use --backend cpu",
                volume.name, ctx.limits.max_buffer_size
            )));
        }
        // 8-bit volumes stay 8-bit (filterable everywhere); others go up as f32.
        let unorm8 = ctx.hw_filter && matches!(volume.data, voxray_core::VoxelData::U8(_));
        let (format, texel_bytes, value_scale) = if unorm8 {
            (wgpu::TextureFormat::R8Unorm, 1, 255.0)
        } else {
            (wgpu::TextureFormat::R32Float, 4, 1.0)
        };
        let what = format!(
            "uploading the volume {} ({x}×{y}×{z}, {format:?})",
            volume.name
        );
        let texture_view =
            ctx.scoped(&what, || Ok(Self::upload(ctx, volume, format, texel_bytes)))?;
        Ok((texture_view, value_scale))
    }

    /// The volume's 3-D texture, written slab by slab.
    fn upload(
        ctx: &GpuContext,
        volume: &Volume,
        format: wgpu::TextureFormat,
        texel_bytes: u32,
    ) -> wgpu::TextureView {
        let [x, y, z] = volume.dims;
        let unorm8 = format == wgpu::TextureFormat::R8Unorm;
        let usage = if ctx.take_fault(Fault::Upload) {
            wgpu::TextureUsages::TEXTURE_BINDING
        } else {
            wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST
        };
        let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("volume"),
            size: wgpu::Extent3d {
                width: x as u32,
                height: y as u32,
                depth_or_array_layers: z as u32,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format,
            usage,
            view_formats: &[],
        });
        // Upload slab by slab so the f32 copy never doubles a large volume in memory.
        let slice = x * y;
        write_slabs(ctx, &texture, volume.dims, texel_bytes, &|k, n| match &volume.data {
            voxray_core::VoxelData::U8(v) if unorm8 => v[k * slice..(k + n) * slice].to_vec(),
            data => {
                let values: Vec<f32> = with_voxels!(data, v => v[k * slice..(k + n) * slice].iter().map(|s| s.to_f32()).collect());
                bytemuck::cast_slice(&values).to_vec()
            }
        });
        texture.create_view(&Default::default())
    }

    /// Renders one frame into `target`, a 2-D `DISPLAY_FORMAT` texture made
    /// with `RENDER_ATTACHMENT` usage, and leaves it on the GPU: the viewer
    /// shows it in its window with no read-back. The pixels are those of
    /// `render` converted to 8 bits as a PNG holds them, opaque. An X-ray
    /// frame needs an explicit window here (the image maximum that the
    /// default window uses is not known without reading the frame back).
    /// A target wgpu refuses (another usage, several layers) is an `Err`;
    /// `GpuContext::wait` waits for the frame.
    pub fn render_to_texture(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        target: &wgpu::Texture,
    ) -> Result<()> {
        let (width, height) = (target.width(), target.height());
        if target.format() != DISPLAY_FORMAT {
            return Err(Error::invalid(format!(
                "render_to_texture draws into {DISPLAY_FORMAT:?}, not {:?}",
                target.format()
            )));
        }
        let r = self.resolve(settings, camera, width, height)?;
        self.frames
            .to_texture(self.field_for(&r), None, &r, camera, target)
    }

    /// Renders one frame with the default stage (fragment) and reads it back.
    pub fn render(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<Image> {
        self.render_with(Stage::default(), settings, camera, width, height)
    }

    /// Renders one frame with the given stage and reads it back. Where the
    /// adapter cannot draw into Rgba32Float (GL), the fragment stage runs as compute.
    pub fn render_with(
        &self,
        stage: Stage,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<Image> {
        let r = self.resolve(settings, camera, width, height)?;
        self.frames
            .render_resolved(self.field_for(&r), None, stage, &r, camera, width, height)
    }
}

impl<C: Deref<Target = GpuContext>> Frames<C> {
    fn new(ctx: C, uploaded: u64) -> Self {
        Frames {
            ctx,
            cache: Mutex::new(Cache::default()),
            uploaded: AtomicU64::new(uploaded),
        }
    }

    /// A queue write, counted.
    fn write_buffer(&self, buffer: &wgpu::Buffer, data: &[u8]) {
        self.uploaded
            .fetch_add(data.len() as u64, Ordering::Relaxed);
        self.ctx.queue.write_buffer(buffer, 0, data);
    }

    /// Brings the cache up to date for this frame: writes the uniforms,
    /// and the transfer function and block verdicts where they changed.
    #[allow(clippy::too_many_arguments)]
    fn prepare(
        &self,
        field: &Field,
        bands: Option<&FrameBands>,
        cache: &mut Cache,
        r: &Resolved,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Params {
        let device = &self.ctx.device;
        let mut params = Params::new(
            r,
            camera,
            &field.info.box_size,
            field.info.spacing,
            field.info.unit,
            field.info.dims,
            width,
            height,
        );
        params.blocks = field.blocks.count.map(|c| c as u32);
        params.value_scale = field.value_scale;
        params.offset = field.info.offset.to_array();
        if let Some(p) = &field.pages {
            params.brick_edge = p.edge;
            params.brick_count = p.count;
            params.brick_side = p.side;
            params.pool_slots = p.slots;
        }
        if let Some(b) = bands {
            b.fill(&mut params);
        }
        if !r.channels.is_empty() && r.mode != Mode::Composite {
            // Several channels' MIP walks every sample (`channels::ChannelsExtremumOp`).
            params.skip = 0;
        }
        if self.ctx.take_fault(Fault::Frame) {
            // A uniform buffer that cannot be bound as one, bound afresh: the
            // frame fails, and the cache with it.
            cache.params = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("params"),
                size: std::mem::size_of::<Params>() as u64,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
            cache.bind = None;
        }
        let params_buf = cache.params.get_or_insert_with(|| {
            cache.bind = None;
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("params"),
                size: std::mem::size_of::<Params>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        });
        self.write_buffer(params_buf, bytemuck::bytes_of(&params));

        // The transfer function: 256 RGBA texels, read with textureLoad (the
        // shader interpolates between entries exactly as the CPU does). 2-D,
        // 256×1, because GL backends have no 1-D textures.
        // A banded frame has one row per band (each level's step corrects
        // the opacity its own way).
        // A pre-integrated frame's segment table follows as rows
        // PREINT_ROW.. (256×256; bricked frames have none, `bricks::check_settings`).
        // Several channels: channel c's table in row c.
        let banded: Option<Vec<[f32; 4]>> = match (bands, &r.preintegrated) {
            (None, None) if !r.channels.is_empty() => {
                let mut rows: Vec<[f32; 4]> = r.channels.iter().flat_map(|c| c.table.iter().copied()).collect();
                rows.extend(channel_params(&r.channels));
                Some(rows)
            }
            (Some(b), _) => Some(b.tables.iter().flat_map(|t| t.iter().copied()).collect()),
            (None, Some(p)) => Some(r.table.iter().chain(&p.entries).copied().collect()),
            (None, None) => None,
        };
        let rows: &[[f32; 4]] = banded.as_deref().unwrap_or(&r.table[..]);
        let size = wgpu::Extent3d {
            width: voxray_core::tf::TABLE_SIZE as u32,
            height: (rows.len() / voxray_core::tf::TABLE_SIZE) as u32,
            depth_or_array_layers: 1,
        };
        if cache
            .table
            .as_ref()
            .is_some_and(|(t, _, _)| t.height() != size.height)
        {
            cache.table = None;
        }
        if cache.table.is_none() {
            let texture = device.create_texture(&wgpu::TextureDescriptor {
                label: Some("transfer function"),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba32Float,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            });
            let view = texture.create_view(&Default::default());
            cache.table = Some((texture, view, Vec::new()));
            cache.bind = None;
        }
        let (texture, _, held) = cache.table.as_mut().expect("made above");
        if held.as_slice() != rows {
            self.write_texture(texture, bytemuck::cast_slice(rows));
            *held = rows.to_vec();
        }

        // Per block: range, all-zero, and transparent under this frame's
        // table and window (recomputed only when those change).
        let window = match (r.mode, r.window) {
            (Mode::Composite, Some(w)) => Some(w),
            _ => None,
        };
        // Pre-integrated: the verdicts of its segments (`Blocks::segment_mask`), from its base table.
        // Several channels: every visible channel's table and window, as one key.
        let channel_key: Option<Vec<[f32; 4]>> = (!r.channels.is_empty()).then(|| {
            r.channels
                .iter()
                .flat_map(|c| {
                    let tag = [c.window.0, c.window.1, c.visible as u32 as f32, 0.0];
                    c.table.iter().copied().chain(std::iter::once(tag))
                })
                .collect()
        });
        let (verdict_table, reach): (Vec<[f32; 4]>, Option<u32>) = match (&r.preintegrated, channel_key) {
            (_, Some(k)) => (k, Some(u32::MAX - r.channels.len() as u32)),
            (Some(p), None) => (p.base.to_vec(), Some(r.step.to_bits())),
            (None, None) => (r.table.to_vec(), None),
        };
        let table_of = |t: &[[f32; 4]]| -> [[f32; 4]; voxray_core::tf::TABLE_SIZE] {
            t.try_into().expect("a one-channel verdict table has 256 entries")
        };
        let current = |(id, k): &BlockKey| {
            *id == field.blocks_id
                && match (k, window) {
                    (Some((t, kw, kr)), Some(w)) => {
                        *kw == w && *kr == reach && t.as_slice() == verdict_table.as_slice()
                    }
                    (None, None) => true,
                    _ => false,
                }
        };
        if cache.blocks.as_ref().is_none_or(|(_, k)| !current(k)) {
            let key: BlockKey = (
                field.blocks_id,
                window.map(|w| (verdict_table.to_vec(), w, reach)),
            );
            let transparent = match (&key.1, &r.preintegrated, &field.channels) {
                (Some(_), _, Some(ch)) if !r.channels.is_empty() => {
                    voxray_core::channels::transparent_mask(ch, &r.channels)
                }
                (Some((_, w, _)), Some(_), _) => {
                    field.blocks.segment_mask(&table_of(&verdict_table), *w, r.step)
                }
                (Some((_, w, _)), None, _) => field.blocks.transparent_mask(&table_of(&verdict_table), *w),
                (None, _, _) => Vec::new(),
            };
            // The composite verdict as a signed radius (raycast.wgsl's
            // `march_radius`): +r transparent, −r not, r blocks around
            // sharing it; ±1 for a bricked pool, whose levels lie end to end.
            let radii = match &field.pages {
                None if !transparent.is_empty() => {
                    voxray_core::blocks::verdict_radii(field.blocks.count, &transparent, RADIUS_CAP)
                }
                _ => Vec::new(),
            };
            let info: Vec<[f32; 4]> = (0..field.blocks.min.len())
                .map(|i| {
                    let t = transparent.get(i).copied().unwrap_or(false);
                    let r = radii.get(i).map_or(1.0, |&r| r as f32);
                    [
                        field.blocks.min[i],
                        field.blocks.max[i],
                        field.blocks.zero[i] as u32 as f32,
                        if t { r } else { -r },
                    ]
                })
                .collect();
            let fits = |t: &BlockTable| match t {
                BlockTable::Buffer(b) => b.size() == ((info.len() * 16) as u64).max(16),
                BlockTable::Texture(t, _) => {
                    let width = info.len().clamp(1, BLOCK_ROW);
                    t.width() as usize == width
                        && t.height() as usize == info.len().div_ceil(width).max(1)
                }
            };
            if cache.blocks.as_ref().is_some_and(|(t, _)| !fits(t)) {
                // Another field's blocks, of another size.
                cache.blocks = None;
                cache.bind = None;
            }
            match cache.blocks.take() {
                // The same size: rewrite what is there.
                Some((BlockTable::Buffer(b), _)) => {
                    self.write_buffer(&b, bytemuck::cast_slice(&info));
                    cache.blocks = Some((BlockTable::Buffer(b), key));
                }
                Some((BlockTable::Texture(t, v), _)) => {
                    self.write_block_texture(&t, &info);
                    cache.blocks = Some((BlockTable::Texture(t, v), key));
                }
                None => {
                    let table = if self.ctx.texture_blocks {
                        let t = self.block_texture(info.len());
                        self.write_block_texture(&t, &info);
                        let v = t.create_view(&Default::default());
                        BlockTable::Texture(t, v)
                    } else {
                        let b = self.buffer(
                            "blocks",
                            (info.len() * 16) as u64,
                            wgpu::BufferUsages::STORAGE,
                        );
                        self.write_buffer(&b, bytemuck::cast_slice(&info));
                        BlockTable::Buffer(b)
                    };
                    cache.blocks = Some((table, key));
                    cache.bind = None;
                }
            }
        }
        params
    }

    /// An `Rgba32Float` texture for the block table, `BLOCK_ROW` blocks a row
    /// (the last row padded); `GpuRenderer::new` checked that its rows fit.
    fn block_texture(&self, blocks: usize) -> wgpu::Texture {
        self.table_texture("blocks", blocks, BLOCK_ROW)
    }

    /// An `Rgba32Float` texture for a page table of `bricks` entries,
    /// `PAGE_ROW` a row (the last row padded).
    pub(crate) fn page_texture(&self, bricks: usize) -> wgpu::Texture {
        self.table_texture("page table", bricks, PAGE_ROW)
    }

    /// An `Rgba32Float` 2-D texture of `entries` texels, `row` a row.
    fn table_texture(&self, label: &str, entries: usize, row: usize) -> wgpu::Texture {
        let width = entries.clamp(1, row);
        let rows = entries.div_ceil(width).max(1);
        self.ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width: width as u32,
                height: rows as u32,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        })
    }

    /// Writes the block table into `block_texture`'s texture, padded to whole rows.
    fn write_block_texture(&self, texture: &wgpu::Texture, info: &[[f32; 4]]) {
        let (width, rows) = (texture.width() as usize, texture.height() as usize);
        let mut texels = info.to_vec();
        texels.resize(width * rows, [0.0; 4]);
        self.write_texture(texture, bytemuck::cast_slice(&texels));
    }

    /// A queue write of a whole `Rgba32Float` 2-D texture, counted.
    fn write_texture(&self, texture: &wgpu::Texture, bytes: &[u8]) {
        self.uploaded
            .fetch_add(bytes.len() as u64, Ordering::Relaxed);
        self.ctx.queue.write_texture(
            texture.as_image_copy(),
            bytes,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(texture.width() * 16),
                rows_per_image: Some(texture.height()),
            },
            texture.size(),
        );
    }

    /// A buffer of at least `size` bytes that the queue can write. (wgpu's
    /// `create_buffer_init` maps the new buffer and panics when that fails,
    /// as it does on a lost device or out of memory; a queue write reports
    /// to the error scopes instead.)
    fn buffer(&self, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
        let size = size.div_ceil(wgpu::COPY_BUFFER_ALIGNMENT) * wgpu::COPY_BUFFER_ALIGNMENT;
        self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size.max(16),
            usage: usage | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// The frame's bind group, made again only when a resource it binds
    /// was: `output` is which output buffer it binds (the compute stage's
    /// pixels, or the 16-byte stand-in the other stages bind unused; none at
    /// all where there are no storage buffers).
    fn bind_group(&self, field: &Field, cache: &mut Cache, output: BindFor) -> wgpu::BindGroup {
        if let Some((k, b)) = &cache.bind {
            if *k == (field.id, output) {
                return b.clone();
            }
        }
        let device = &self.ctx.device;
        if output == BindFor::Unused && !self.ctx.texture_blocks && cache.unused.is_none() {
            cache.unused = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("unused pixels"),
                size: 16,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            }));
        }
        if field.pages.is_none() && cache.no_pages.is_none() {
            let t = self.page_texture(1);
            let v = t.create_view(&Default::default());
            cache.no_pages = Some((t, v));
        }
        let params = cache.params.as_ref().expect("prepare made it");
        let (_, table, _) = cache.table.as_ref().expect("prepare made it");
        let (blocks, _) = cache.blocks.as_ref().expect("prepare made it");
        let mut entries = vec![
            wgpu::BindGroupEntry {
                binding: 0,
                resource: params.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(&field.texture_view),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::TextureView(table),
            },
            wgpu::BindGroupEntry {
                binding: 4,
                resource: match blocks {
                    BlockTable::Buffer(b) => b.as_entire_binding(),
                    BlockTable::Texture(_, v) => wgpu::BindingResource::TextureView(v),
                },
            },
            wgpu::BindGroupEntry {
                binding: 5,
                resource: wgpu::BindingResource::Sampler(&self.ctx.sampler),
            },
            wgpu::BindGroupEntry {
                binding: 6,
                resource: wgpu::BindingResource::TextureView(match &field.pages {
                    Some(p) => &p.view,
                    None => &cache.no_pages.as_ref().expect("made above").1,
                }),
            },
        ];
        let out = match output {
            BindFor::Pixels(..) => cache.output.as_ref().and_then(|o| o.pixels.as_ref()),
            BindFor::Unused => cache.unused.as_ref(),
        };
        if let Some(out) = out {
            entries.push(wgpu::BindGroupEntry {
                binding: 3,
                resource: out.as_entire_binding(),
            });
        }
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("raycast"),
            layout: &self.ctx.layout,
            entries: &entries,
        });
        cache.bind = Some(((field.id, output), bind.clone()));
        bind
    }

    /// Runs `f` on the cache, dropping the cache when `f` fails.
    fn with_cache<T>(&self, f: impl FnOnce(&mut Cache) -> Result<T>) -> Result<T> {
        let mut cache = self.cache.lock().unwrap_or_else(|p| p.into_inner());
        let out = f(&mut cache);
        if out.is_err() {
            *cache = Cache::default();
        }
        out
    }

    /// `GpuRenderer::render_to_texture` of `field` with `r` resolved.
    pub(crate) fn to_texture(
        &self,
        field: &Field,
        bands: Option<&FrameBands>,
        r: &Resolved,
        camera: &Camera,
        target: &wgpu::Texture,
    ) -> Result<()> {
        if r.mode == Mode::Xray && r.window.is_none() {
            return Err(Error::invalid(
                "an X-ray frame drawn into a texture needs an explicit window",
            ));
        }
        self.ctx.poll(false)?;
        self.with_cache(|cache| {
            self.ctx
                .scoped("drawing a frame into the display texture", || {
                    self.draw_to_texture(field, bands, cache, r, camera, target)
                })
        })
    }

    fn draw_to_texture(
        &self,
        field: &Field,
        bands: Option<&FrameBands>,
        cache: &mut Cache,
        r: &Resolved,
        camera: &Camera,
        target: &wgpu::Texture,
    ) -> Result<()> {
        let (width, height) = (target.width(), target.height());
        self.prepare(field, bands, cache, r, camera, width, height);
        // The compute entry point's storage output is not used by this stage.
        let bind = self.bind_group(field, cache, BindFor::Unused);
        let view = target.create_view(&Default::default());
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        let pipeline = self
            .ctx
            .render_pipeline(Variant::of(r, field.pages.is_some()), true)?;
        draw(&mut encoder, &view, &pipeline, &bind, wgpu::Color::BLACK);
        self.ctx.queue.submit([encoder.finish()]);
        Ok(())
    }

    /// `GpuRenderer::render_with` of `field` with `r` resolved.
    pub(crate) fn render_resolved(
        &self,
        field: &Field,
        bands: Option<&FrameBands>,
        stage: Stage,
        r: &Resolved,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<Image> {
        if cfg!(target_arch = "wasm32") {
            // The read-back's mapping completes only once the page's event
            // loop runs, which a synchronous call cannot wait for.
            return Err(Error::invalid(
                "a browser cannot wait for a GPU frame to be read back: draw into a texture (render_to_texture) or use the CPU renderer",
            ));
        }
        let stage = match (self.ctx.fragment_ok, self.ctx.texture_blocks) {
            (true, true) => Stage::Fragment,
            (true, false) => stage,
            (false, false) => Stage::Compute,
            (false, true) => {
                return Err(Error::invalid(format!(
                    "{} can neither draw into Rgba32Float nor run compute shaders: frames can only be drawn into a display texture (render_to_texture); use --backend cpu",
                    self.ctx.describe()
                )))
            }
        };
        let out_bytes = width as u64 * height as u64 * 16;
        if !self.ctx.texture_blocks && out_bytes > self.ctx.limits.max_storage_buffer_binding_size {
            return Err(Error::invalid(format!(
                "a {width}×{height} image needs {out_bytes} bytes, more than this GPU's largest storage buffer ({}); use --backend cpu or a smaller --size",
                self.ctx.limits.max_storage_buffer_binding_size
            )));
        }
        self.ctx.poll(false)?;
        self.with_cache(|cache| {
            self.ctx.scoped("rendering a frame", || {
                self.draw_and_read(field, bands, cache, stage, r, camera, width, height)
            })
        })
    }

    /// The frame of `render_with`, drawn and read back (inside its error scopes).
    #[allow(clippy::too_many_arguments)]
    fn draw_and_read(
        &self,
        field: &Field,
        bands: Option<&FrameBands>,
        cache: &mut Cache,
        stage: Stage,
        r: &Resolved,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<Image> {
        let out_bytes = width as u64 * height as u64 * 16;
        self.prepare(field, bands, cache, r, camera, width, height);
        let device = &self.ctx.device;
        if cache
            .output
            .as_ref()
            .is_none_or(|o| o.key != (width, height, stage))
        {
            // Rows of a texture copy are padded to 256 bytes.
            let row_bytes = match stage {
                Stage::Compute => width as u64 * 16,
                Stage::Fragment => (width as u64 * 16).div_ceil(256) * 256,
            };
            let pixels = (stage == Stage::Compute).then(|| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("pixels"),
                    size: out_bytes,
                    usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                })
            });
            let target = (stage == Stage::Fragment).then(|| {
                device.create_texture(&wgpu::TextureDescriptor {
                    label: Some("image"),
                    size: wgpu::Extent3d {
                        width,
                        height,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: wgpu::TextureFormat::Rgba32Float,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                    view_formats: &[],
                })
            });
            let staging = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: row_bytes * height as u64,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            cache.output = Some(Output {
                key: (width, height, stage),
                pixels,
                target,
                staging,
                row_bytes,
            });
            if matches!(cache.bind, Some(((_, BindFor::Pixels(..)), _))) {
                cache.bind = None;
            }
        }
        let bind = self.bind_group(
            field,
            cache,
            match stage {
                Stage::Compute => BindFor::Pixels(width, height),
                Stage::Fragment => BindFor::Unused,
            },
        );
        let output = cache.output.as_ref().expect("made above");
        let (staging, row_bytes) = (&output.staging, output.row_bytes);
        let mut encoder = device.create_command_encoder(&Default::default());
        let variant = Variant::of(r, field.pages.is_some());
        match stage {
            Stage::Compute => {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_pipeline(&self.ctx.pipeline(variant)?);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(width.div_ceil(8), height.div_ceil(8), 1);
                drop(pass);
                let out = output
                    .pixels
                    .as_ref()
                    .expect("compute runs only with storage buffers");
                encoder.copy_buffer_to_buffer(out, 0, staging, 0, out_bytes);
            }
            Stage::Fragment => {
                let target = output.target.as_ref().expect("made for the fragment stage");
                let view = target.create_view(&Default::default());
                let pipeline = self.ctx.render_pipeline(variant, false)?;
                draw(
                    &mut encoder,
                    &view,
                    &pipeline,
                    &bind,
                    wgpu::Color::TRANSPARENT,
                );
                encoder.copy_texture_to_buffer(
                    target.as_image_copy(),
                    wgpu::TexelCopyBufferInfo {
                        buffer: staging,
                        layout: wgpu::TexelCopyBufferLayout {
                            offset: 0,
                            bytes_per_row: Some(row_bytes as u32),
                            rows_per_image: Some(height),
                        },
                    },
                    wgpu::Extent3d {
                        width,
                        height,
                        depth_or_array_layers: 1,
                    },
                );
            }
        }
        self.ctx.queue.submit([encoder.finish()]);
        let (tx, rx) = mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |res| {
            let _ = tx.send(res);
        });
        self.ctx.wait()?;
        // The mapping is done once the work is, but its callback runs in
        // whichever thread's poll finished it (renderers on other threads
        // share the device): wait for it a bounded time, polling, so that a
        // mapping wgpu dropped or a lost device cannot hang the frame.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        let mapped = loop {
            match rx.recv_timeout(std::time::Duration::from_millis(5)) {
                Ok(m) => break m,
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    self.ctx.check()?;
                    return Err(Error::invalid("GPU read-back was dropped"));
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if std::time::Instant::now() > deadline {
                        return Err(Error::invalid("GPU read-back did not complete in 60 s"));
                    }
                    self.ctx.poll(false)?;
                }
            }
        };
        mapped.map_err(|e| Error::invalid(format!("GPU read-back failed: {e}")))?;
        let mut image = Image::new(width, height);
        {
            let data = staging
                .get_mapped_range(..)
                .map_err(|e| Error::invalid(format!("GPU read-back failed: {e}")))?;
            for (y, row) in data.chunks_exact(row_bytes as usize).enumerate() {
                let floats: &[f32] = bytemuck::cast_slice(&row[..width as usize * 16]);
                let out = &mut image.pixels[y * width as usize..(y + 1) * width as usize];
                for (p, c) in out.iter_mut().zip(floats.chunks_exact(4)) {
                    *p = [c[0], c[1], c[2], c[3]];
                }
            }
        }
        staging.unmap();
        if r.mode == Mode::Xray {
            r.finish_xray(&mut image);
        }
        Ok(image)
    }
}

impl<C, V> voxray_core::Renderer for GpuRenderer<C, V>
where
    C: Deref<Target = GpuContext> + Send + Sync,
    V: Deref<Target = Volume> + Send + Sync,
{
    fn volume(&self) -> &Volume {
        &self.volume
    }
    fn render(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<voxray_core::Frame> {
        Ok(voxray_core::Frame {
            image: GpuRenderer::<C, V>::render(self, settings, camera, width, height)?,
            stats: None,
        })
    }
    fn describe(&self) -> String {
        format!("GPU: {}", self.frames.ctx.describe())
    }
}
