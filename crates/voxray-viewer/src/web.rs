//! The viewer in a browser page (wasm32): the page's entry points (exported
//! to JavaScript by wasm-bindgen), its files, downloads and benchmark.
//!
//! `start(canvas_id)` runs `ViewerApp` in eframe's web runner on wgpu:
//! WebGPU where the browser offers an adapter, else WebGL2 (`?backend=webgpu`
//! or `?backend=webgl` picks one). The page's query string also takes
//! `?url=…` (a volume fetched over HTTP at start), `?renderer=cpu|gpu` (by
//! default the GPU, except on a software rasterizer, where the CPU is faster),
//! `?gpu=off` (no GPU raycaster: the CPU renderer alone), `?mode=…` (the
//! sample's preset for that mode), `?filter=shader` (the shader's own
//! trilinear filtering, as where float textures do not filter) and
//! `?tf_editor=1` (the editor open at start). Files come from the hidden
//! `<input type=file id=voxray-file>` of index.html (File ▸ Open…) or by
//! drag and drop onto the canvas; they are read in the page, then parsed by
//! `crate::bytes`. The page has one thread: the CPU renderer runs in it,
//! single-threaded, in bands of rows between the page's other tasks.
//!
//! For tests: `state()` is the app's `state_json` of the last frame, and
//! `bench(…)` times the benchmark scene (shared/bench/peers/SCENE.md) on the
//! page's own device, each frame synchronised as the vtk.js peer does it
//! (WebGL2: `finish` and a one-pixel `readPixels`; WebGPU: the queue's
//! completion).

use crate::app::{Options, RendererKind, ViewerApp};
use crate::files::Purpose;
use std::cell::{Cell, RefCell};
use std::sync::Arc;
use voxray_core::{Camera, Mode, Vec3};
use voxray_gpu::{wgpu, GpuContext, GpuRenderer};
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use wasm_bindgen_futures::JsFuture;

/// What the page hands the app between frames.
pub enum Event {
    /// A file or URL is being read.
    Reading(String),
    /// A volume file's bytes.
    Volume {
        /// The file's name (for a URL, its last path segment): the format is found
        /// from the bytes, then from the name.
        name: String,
        /// The whole file, as read in the page.
        bytes: Vec<u8>,
    },
    /// A transfer function's ParaView JSON.
    TransferFunction {
        /// The file's name.
        name: String,
        /// The JSON text.
        text: String,
    },
    /// Reading failed.
    Failed(String),
    /// A note for the status line (a saved download, the renderer chosen).
    Message(String),
}

thread_local! {
    static EVENTS: RefCell<Vec<Event>> = const { RefCell::new(Vec::new()) };
    static CTX: RefCell<Option<egui::Context>> = const { RefCell::new(None) };
    static GPU: RefCell<Option<Arc<GpuContext>>> = const { RefCell::new(None) };
    static STATE: RefCell<String> = const { RefCell::new(String::new()) };
    static FIRST_FULL_MS: Cell<Option<f64>> = const { Cell::new(None) };
    static GPU_ERRORS: RefCell<Vec<String>> = const { RefCell::new(Vec::new()) };
    static PICK: Cell<Option<Purpose>> = const { Cell::new(None) };
    static SHADER_FILTERING: Cell<bool> = const { Cell::new(false) };
    static POOL: RefCell<Option<std::rc::Rc<crate::workers::Pool>>> = const { RefCell::new(None) };
}

/// The page's CPU workers (`crate::workers`), when it has several.
pub(crate) fn pool() -> Option<std::rc::Rc<crate::workers::Pool>> {
    POOL.with(|p| p.borrow().clone())
}

/// Whether the page asked for the shader's own filtering (`?filter=shader`).
pub(crate) fn shader_filtering() -> bool {
    SHADER_FILTERING.with(|f| f.get())
}

fn push(event: Event) {
    EVENTS.with(|e| e.borrow_mut().push(event));
    CTX.with(|c| {
        if let Some(c) = &*c.borrow() {
            c.request_repaint();
        }
    });
}

/// The events since the last call (the app takes them each frame).
pub fn take_events() -> Vec<Event> {
    let mut out = EVENTS.with(|e| std::mem::take(&mut *e.borrow_mut()));
    for e in GPU_ERRORS.with(|g| std::mem::take(&mut *g.borrow_mut())) {
        out.push(Event::Failed(e));
    }
    out
}

/// Milliseconds since the page's navigation started (`performance.now()`).
pub fn page_ms() -> f64 {
    web_sys::window()
        .and_then(|w| w.performance())
        .map(|p| p.now())
        .unwrap_or(0.0)
}

/// Marks the first full-quality frame (`state().first_full_page_ms`).
pub fn first_full_frame() {
    FIRST_FULL_MS.with(|f| {
        if f.get().is_none() {
            f.set(Some(page_ms()));
        }
    });
}

/// The app's state at its last frame (`window.voxray_state()` parses it).
pub fn publish_state(mut state: serde_json::Value) {
    state["first_full_page_ms"] = FIRST_FULL_MS.with(|f| f.get()).into();
    state["page_ms"] = page_ms().into();
    STATE.with(|s| *s.borrow_mut() = state.to_string());
}

/// The viewer's device, once the app has one (the benchmark renders on it).
pub(crate) fn set_gpu(ctx: Arc<GpuContext>) {
    // A browser's WebGPU reports errors through the page's event loop, not
    // to voxray's error scopes: they reach the status line from here.
    ctx.device.on_uncaptured_error(Arc::new(|e| {
        let text = e.to_string();
        web_sys::console::warn_1(&format!("voxray: GPU error: {text}").into());
        GPU_ERRORS.with(|g| g.borrow_mut().push(format!("GPU error: {text}")));
    }));
    GPU.with(|g| *g.borrow_mut() = Some(ctx));
}

/// Runs `f` in a later task of the page (after the current frame is drawn).
pub fn later(f: impl FnOnce() + 'static) {
    wasm_bindgen_futures::spawn_local(async move {
        next_task().await;
        f();
    });
}

/// Resolves in a later task of the event loop (`setTimeout(…, 0)`).
pub(crate) async fn next_task() {
    let promise = js_sys::Promise::new(&mut |resolve, _| {
        if let Some(w) = web_sys::window() {
            let _ = w.set_timeout_with_callback_and_timeout_and_arguments_0(&resolve, 0);
        }
    });
    let _ = JsFuture::from(promise).await;
}

fn js_text(e: &JsValue) -> String {
    e.as_string()
        .or_else(|| {
            e.dyn_ref::<js_sys::Error>()
                .map(|e| String::from(e.message()))
        })
        .unwrap_or_else(|| format!("{e:?}"))
}

/// Hands read bytes to the app as what `purpose` asked for.
fn deliver(purpose: Purpose, name: String, bytes: Vec<u8>) {
    match purpose {
        Purpose::LoadTransferFunction => match String::from_utf8(bytes) {
            Ok(text) => push(Event::TransferFunction { name, text }),
            Err(_) => push(Event::Failed(format!("{name}: not a text (JSON) file"))),
        },
        _ => push(Event::Volume { name, bytes }),
    }
}

/// The largest file the page reads: a wasm32 page has at most 4 GiB of
/// memory, and a volume is held as its file's bytes, its voxels and (for the
/// GPU, above 8 bits) a 32-bit float copy of each slab being uploaded.
const MAX_FILE_BYTES: f64 = 1024.0 * 1024.0 * 1024.0;

/// Reads a browser `File` and hands it over.
fn read_file(file: web_sys::File, purpose: Purpose) {
    let name = file.name();
    if file.size() > MAX_FILE_BYTES {
        push(Event::Failed(format!(
            "{name}: {:.1} GB is more than the page can hold (it reads files up to 1 GiB; the native viewer, voxray view, reads larger ones)",
            file.size() / 1e9
        )));
        return;
    }
    push(Event::Reading(name.clone()));
    wasm_bindgen_futures::spawn_local(async move {
        match JsFuture::from(file.array_buffer()).await {
            Ok(buf) => deliver(purpose, name, js_sys::Uint8Array::new(&buf).to_vec()),
            // What a dropped folder gives.
            Err(e) => push(Event::Failed(format!(
                "{name}: {} (if it is a folder, such as a DICOM series or OME-Zarr: a page cannot open folders; make one file of it with voxray convert)",
                js_text(&e)
            ))),
        }
    });
}

/// Reads a file dropped on the canvas (egui hands it over; reading it is asynchronous).
pub fn read_dropped(file: egui::DroppedFileHandle) {
    let name = file.path().display().to_string();
    let purpose = if name.to_ascii_lowercase().ends_with(".json") {
        Purpose::LoadTransferFunction
    } else {
        Purpose::OpenVolume
    };
    if let Some(f) = file.web_file() {
        read_file(f.clone(), purpose);
        return;
    }
    push(Event::Reading(name.clone()));
    wasm_bindgen_futures::spawn_local(async move {
        match file.bytes_async().await {
            Ok(bytes) => deliver(purpose, name, bytes),
            Err(e) => push(Event::Failed(format!("{name}: {e}"))),
        }
    });
}

/// Opens the page's file input (File ▸ Open…, Load transfer function…).
pub fn pick_file(purpose: Purpose) {
    PICK.with(|p| p.set(Some(purpose)));
    match file_input() {
        Some(input) => {
            input.set_value("");
            input.set_accept(if purpose == Purpose::LoadTransferFunction {
                ".json,application/json"
            } else {
                ""
            });
            input.click();
        }
        None => push(Event::Failed(
            "the page has no file input (#voxray-file); drop the file on the page instead".into(),
        )),
    }
}

fn file_input() -> Option<web_sys::HtmlInputElement> {
    web_sys::window()?
        .document()?
        .get_element_by_id("voxray-file")?
        .dyn_into()
        .ok()
}

/// Listens to the file input: a chosen file is read and opened.
fn watch_file_input() {
    let Some(input) = file_input() else { return };
    let target = input.clone();
    let on_change = Closure::<dyn FnMut(web_sys::Event)>::new(move |_: web_sys::Event| {
        let purpose = PICK.with(|p| p.take()).unwrap_or(Purpose::OpenVolume);
        if let Some(file) = target.files().and_then(|f| f.get(0)) {
            read_file(file, purpose);
        }
    });
    let _ = input.add_event_listener_with_callback("change", on_change.as_ref().unchecked_ref());
    // The listener lives as long as the page.
    on_change.forget();
}

/// Fetches a volume over HTTP (`?url=`): the server must allow the page's
/// origin to read it (CORS) unless it is the page's own.
fn fetch_volume(url: String) {
    push(Event::Reading(url.clone()));
    wasm_bindgen_futures::spawn_local(async move {
        let name = url
            .split(['?', '#'])
            .next()
            .unwrap_or(&url)
            .rsplit('/')
            .next()
            .filter(|s| !s.is_empty())
            .unwrap_or("volume")
            .to_string();
        let result: Result<Vec<u8>, String> = async {
            let window = web_sys::window().ok_or("no window")?;
            let resp = JsFuture::from(window.fetch_with_str(&url))
                .await
                .map_err(|e| js_text(&e))?;
            let resp: web_sys::Response = resp.dyn_into().map_err(|_| "not a response")?;
            if !resp.ok() {
                return Err(format!("HTTP {} {}", resp.status(), resp.status_text()));
            }
            let buf = JsFuture::from(resp.array_buffer().map_err(|e| js_text(&e))?)
                .await
                .map_err(|e| js_text(&e))?;
            Ok(js_sys::Uint8Array::new(&buf).to_vec())
        }
        .await;
        match result {
            Ok(bytes) => push(Event::Volume { name, bytes }),
            Err(e) => push(Event::Failed(format!("{url}: {e}"))),
        }
    });
}

/// Offers `bytes` as a download named `name`.
pub fn download(name: &str, mime: &str, bytes: &[u8]) {
    let result: Result<(), JsValue> = (|| {
        let parts = js_sys::Array::new();
        parts.push(&js_sys::Uint8Array::from(bytes));
        let options = web_sys::BlobPropertyBag::new();
        options.set_type(mime);
        let blob = web_sys::Blob::new_with_u8_array_sequence_and_options(&parts, &options)?;
        let url = web_sys::Url::create_object_url_with_blob(&blob)?;
        let document = web_sys::window()
            .and_then(|w| w.document())
            .ok_or("no document")?;
        let a: web_sys::HtmlAnchorElement = document.create_element("a")?.dyn_into()?;
        a.set_href(&url);
        a.set_download(name);
        a.click();
        // The download reads the blob after this returns: free it a while later.
        let revoke = Closure::once_into_js(move || {
            let _ = web_sys::Url::revoke_object_url(&url);
        });
        web_sys::window()
            .ok_or("no window")?
            .set_timeout_with_callback_and_timeout_and_arguments_0(
                revoke.unchecked_ref(),
                60_000,
            )?;
        Ok(())
    })();
    if let Err(e) = result {
        push(Event::Failed(format!(
            "{name}: download failed: {}",
            js_text(&e)
        )));
    }
}

/// Cuts the view (`rect` in points) out of a capture of the canvas and
/// downloads it as a PNG.
pub fn download_view(name: &str, img: &egui::ColorImage, rect: egui::Rect, ppp: f32) {
    let [w, h] = img.size;
    let x0 = ((rect.left() * ppp).round().max(0.0) as usize).min(w);
    let y0 = ((rect.top() * ppp).round().max(0.0) as usize).min(h);
    let x1 = ((rect.right() * ppp).round().max(0.0) as usize).clamp(x0, w);
    let y1 = ((rect.bottom() * ppp).round().max(0.0) as usize).clamp(y0, h);
    let (cw, ch) = (x1 - x0, y1 - y0);
    if cw == 0 || ch == 0 {
        push(Event::Failed(format!("{name}: the view is empty")));
        return;
    }
    let mut rgba = Vec::with_capacity(cw * ch * 4);
    for y in y0..y1 {
        for c in &img.pixels[y * w + x0..y * w + x1] {
            rgba.extend_from_slice(&c.to_array());
        }
    }
    match encode_png(cw as u32, ch as u32, &rgba) {
        Ok(png) => {
            download(name, "image/png", &png);
            push(Event::Message(format!("saved {name} ({cw}×{ch})")));
        }
        Err(e) => push(Event::Failed(format!("{name}: {e}"))),
    }
}

fn encode_png(w: u32, h: u32, rgba: &[u8]) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header()?;
        writer.write_image_data(rgba)?;
    }
    Ok(out)
}

fn query(key: &str) -> Option<String> {
    let search = web_sys::window()?.location().search().ok()?;
    web_sys::UrlSearchParams::new_with_str(&search)
        .ok()?
        .get(key)
}

/// Starts the viewer on the canvas with id `canvas_id`: the bundled sample
/// with its gallery preset (as `voxray view`), or `?url=`'s volume. `module`
/// is the page's compiled `WebAssembly.Module`: the CPU workers run it too
/// (one per core, `?workers=N` to choose; 0 or 1 for none; undefined: none).
#[wasm_bindgen]
pub async fn start(canvas_id: String, module: JsValue) -> Result<(), JsValue> {
    let _ = eframe::WebLogger::init(log::LevelFilter::Warn);
    let window = web_sys::window().ok_or("no window")?;
    let cores = window.navigator().hardware_concurrency() as usize;
    let workers = query("workers")
        .and_then(|n| n.parse::<usize>().ok())
        .unwrap_or(cores.clamp(1, 8));
    POOL.with(|p| *p.borrow_mut() = crate::workers::Pool::start(workers, &module));
    let document = window.document().ok_or("no document")?;
    let canvas: web_sys::HtmlCanvasElement = document
        .get_element_by_id(&canvas_id)
        .ok_or_else(|| format!("no element #{canvas_id}"))?
        .dyn_into()?;
    let backends = match query("backend").as_deref() {
        Some("webgl") | Some("gl") => Some(wgpu::Backends::GL),
        Some("webgpu") => Some(wgpu::Backends::BROWSER_WEBGPU),
        _ => None,
    };
    let mode = query("mode").and_then(|m| Mode::parse(&m));
    let (settings, view) = voxray_study::gallery::sample_preset(mode)
        .map_err(|e| e.to_string())?
        .unwrap_or_default();
    let mut settings = settings;
    if let Some(m) = mode {
        settings.mode = m;
    }
    let asked = match query("renderer").as_deref() {
        Some("cpu") => Some(RendererKind::Cpu),
        Some("gpu") => Some(RendererKind::Gpu),
        _ => None,
    };
    let no_gpu = query("gpu").as_deref() == Some("off");
    SHADER_FILTERING.with(|f| f.set(query("filter").as_deref() == Some("shader")));
    let url = query("url");
    let tf_editor = query("tf_editor").is_some_and(|v| v != "0");
    let options = eframe::WebOptions {
        wgpu_options: egui_wgpu::WgpuConfiguration {
            wgpu_setup: crate::wgpu_setup_on(backends),
            ..Default::default()
        },
        // The view is data: shown as rendered, without dithering noise.
        dithering: false,
        ..Default::default()
    };
    watch_file_input();
    let runner = eframe::WebRunner::new();
    runner
        .start(
            canvas,
            options,
            Box::new(move |cc| {
                CTX.with(|c| *c.borrow_mut() = Some(cc.egui_ctx.clone()));
                let render_state = if no_gpu {
                    None
                } else {
                    cc.wgpu_render_state.clone()
                };
                // A software rasterizer (SwiftShader, llvmpipe: what a browser
                // without a usable GPU draws WebGL2 with) runs the raycast
                // shader several times slower than the CPU renderer runs in
                // WebAssembly: the page starts on the CPU there, and says so.
                let software = render_state
                    .as_ref()
                    .map(|rs| rs.adapter.get_info())
                    .filter(|i| i.device_type == wgpu::DeviceType::Cpu);
                let renderer = asked.unwrap_or(if software.is_some() {
                    RendererKind::Cpu
                } else {
                    RendererKind::Gpu
                });
                if let (None, Some(_)) = (asked, &software) {
                    push(Event::Message(
                        "the GPU is a software rasterizer: the CPU renders faster here (Renderer ▸ GPU to compare)".into(),
                    ));
                }
                let app = ViewerApp::with_render_state(
                    &cc.egui_ctx,
                    render_state,
                    Options {
                        settings,
                        view,
                        renderer,
                        window_size: [1100.0, 720.0],
                        tf_editor,
                        ..Options::default()
                    },
                );
                if let Some(u) = url {
                    fetch_volume(u);
                }
                Ok(Box::new(app))
            }),
        )
        .await?;
    // The runner's event handlers hold it; keep this handle too.
    std::mem::forget(runner);
    Ok(())
}

/// The app's state at its last frame, as JSON (`ViewerApp::state_json` and
/// `first_full_page_ms`, `page_ms`).
#[wasm_bindgen]
pub fn state() -> String {
    STATE.with(|s| s.borrow().clone())
}

/// The benchmark scene's volume: 256³ (or `n`³) Marschner–Lobb as uint8, x
/// fastest, byte for byte `volgen.py`'s (the vtk.js side renders these bytes).
#[wasm_bindgen]
pub fn ml_volume(n: usize) -> Result<Vec<u8>, JsValue> {
    let v = voxray_core::synth::marschner_lobb(n).map_err(|e| e.to_string())?;
    match &v.data {
        voxray_core::VoxelData::U8(d) => Ok(d.to_vec()),
        _ => Err("not 8-bit".into()),
    }
}

/// Waits until the GPU has finished what was submitted: on WebGL2 as the
/// vtk.js peer does (`finish`, then a one-pixel `readPixels` of the canvas's
/// drawing buffer), on WebGPU for the queue's completion.
async fn gpu_sync(ctx: &GpuContext, gl: Option<&web_sys::WebGl2RenderingContext>) {
    if let Some(gl) = gl {
        gl.finish();
        let previous = gl
            .get_parameter(web_sys::WebGl2RenderingContext::READ_FRAMEBUFFER_BINDING)
            .ok()
            .and_then(|v| v.dyn_into::<web_sys::WebGlFramebuffer>().ok());
        gl.bind_framebuffer(web_sys::WebGl2RenderingContext::READ_FRAMEBUFFER, None);
        let mut px = [0u8; 4];
        let _ = gl.read_pixels_with_opt_u8_array(
            0,
            0,
            1,
            1,
            web_sys::WebGl2RenderingContext::RGBA,
            web_sys::WebGl2RenderingContext::UNSIGNED_BYTE,
            Some(&mut px),
        );
        gl.bind_framebuffer(
            web_sys::WebGl2RenderingContext::READ_FRAMEBUFFER,
            previous.as_ref(),
        );
        return;
    }
    let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = done.clone();
    ctx.queue.on_submitted_work_done(move || {
        flag.store(true, std::sync::atomic::Ordering::SeqCst);
    });
    while !done.load(std::sync::atomic::Ordering::SeqCst) {
        let _ = ctx.device.poll(wgpu::PollType::Poll);
        next_task().await;
    }
}

/// Times the benchmark scene in this page: `mode` composite, mip or
/// composite-shaded; `frames` frames after frame 0, each turned
/// 360/frames degrees about +z; `n`³ voxels, `image`² pixels; `renderer`
/// gpu (the viewer's device), cpu (the page's workers, as the viewer renders
/// on them where it has them) or cpu-1 (this thread; each frame also converted
/// to 8 bits and uploaded to a texture on the page's device, as the viewer
/// shows it). Returns JSON: frame 0's milliseconds (upload included), each
/// frame's, the backend and adapter.
#[wasm_bindgen]
pub async fn bench(
    mode: String,
    frames: u32,
    n: usize,
    image: u32,
    renderer: String,
) -> Result<String, JsValue> {
    let err = |e: voxray_core::Error| JsValue::from_str(&e.to_string());
    let (mode, shade) = match mode.as_str() {
        "composite" => (Mode::Composite, false),
        "composite-shaded" => (Mode::Composite, true),
        "mip" => (Mode::Mip, false),
        "iso" => (Mode::Iso, false),
        other => return Err(format!("unknown bench mode {other}").into()),
    };
    let settings = voxray_study::scene::settings(mode, shade);
    let t0 = page_ms();
    let volume = Arc::new(voxray_core::synth::marschner_lobb(n).map_err(err)?);
    let generate_ms = page_ms() - t0;
    let (mut cam, centre) = voxray_study::scene::camera(&volume, 1.0).map_err(err)?;
    let axis = Vec3::new(0.0, 0.0, 1.0);
    let step = 360.0 / frames.max(1) as f32;
    let mut times = Vec::new();
    let first_ms;
    let backend;
    if renderer == "cpu" || renderer == "cpu-1" {
        // The frame on screen: the viewer hands each CPU frame to egui as an
        // 8-bit texture; here it goes to one on the page's device likewise.
        let ctx = GPU.with(|g| g.borrow().clone());
        let shown = ctx.as_ref().map(|c| {
            c.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("bench cpu frame"),
                size: wgpu::Extent3d {
                    width: image,
                    height: image,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba8Unorm,
                usage: wgpu::TextureUsages::COPY_DST | wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            })
        });
        let show = |img: &voxray_core::image::Image| {
            if let (Some(c), Some(t)) = (&ctx, &shown) {
                c.queue.write_texture(
                    t.as_image_copy(),
                    &img.to_rgba8(),
                    wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(4 * image),
                        rows_per_image: None,
                    },
                    t.size(),
                );
                c.queue.submit([]);
            }
        };
        // As the viewer renders: on the page's workers where it has them.
        let pool = pool().filter(|p| p.broken().is_none() && renderer != "cpu-1");
        let r = voxray_cpu::CpuRenderer::new(volume.clone()).map_err(err)?;
        let frame = |cam: Camera| {
            let (r, pool, volume, settings) = (&r, pool.clone(), volume.clone(), settings.clone());
            async move {
                match pool {
                    Some(p) => {
                        let (mut img, _) = p
                            .render(&volume, &settings, &cam, image, image)
                            .await
                            .ok_or("the benchmark's frame was taken over")?
                            .map_err(err)?;
                        r.finish_bands(&settings, &cam, &mut img).map_err(err)?;
                        Ok::<_, JsValue>(img)
                    }
                    None => Ok(r.render(&settings, &cam, image, image).map_err(err)?.image),
                }
            }
        };
        let t = page_ms();
        show(&frame(cam).await?);
        first_ms = page_ms() - t;
        for _ in 0..frames {
            cam = cam.rotate_about(centre, axis, step);
            let t = page_ms();
            show(&frame(cam).await?);
            times.push(page_ms() - t);
            next_task().await;
        }
        backend = format!(
            "CPU (WebAssembly, {}){}",
            match &pool {
                Some(p) => format!("{} web workers", p.workers()),
                None => "1 thread".into(),
            },
            if ctx.is_some() {
                ", each frame uploaded as an 8-bit texture"
            } else {
                ""
            }
        );
    } else {
        let ctx = GPU
            .with(|g| g.borrow().clone())
            .ok_or("no GPU device in this page")?;
        let gl: Option<web_sys::WebGl2RenderingContext> = (ctx.adapter_info.backend
            == wgpu::Backend::Gl)
            .then(|| {
                web_sys::window()?
                    .document()?
                    .get_element_by_id("voxray-canvas")?
                    .dyn_into::<web_sys::HtmlCanvasElement>()
                    .ok()?
                    .get_context("webgl2")
                    .ok()
                    .flatten()?
                    .dyn_into()
                    .ok()
            })
            .flatten();
        let target = ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("bench"),
            size: wgpu::Extent3d {
                width: image,
                height: image,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: voxray_gpu::DISPLAY_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let t = page_ms();
        let r = GpuRenderer::new(ctx.clone(), volume.clone()).map_err(err)?;
        r.render_to_texture(&settings, &cam, &target).map_err(err)?;
        gpu_sync(&ctx, gl.as_ref()).await;
        first_ms = page_ms() - t;
        for _ in 0..frames {
            cam = cam.rotate_about(centre, axis, step);
            let t = page_ms();
            r.render_to_texture(&settings, &cam, &target).map_err(err)?;
            gpu_sync(&ctx, gl.as_ref()).await;
            times.push(page_ms() - t);
        }
        backend = format!(
            "GPU: {}{}",
            ctx.describe(),
            if gl.is_some() {
                ", synchronised by finish + readPixels"
            } else {
                ", synchronised by onSubmittedWorkDone"
            }
        );
    }
    Ok(serde_json::json!({
        "renderer": "voxray",
        "backend": backend,
        "mode": mode_name(mode, shade),
        "volume": [n, n, n],
        "image": [image, image],
        "generate_ms": generate_ms,
        "first_ms": first_ms,
        "times_ms": times,
    })
    .to_string())
}

fn mode_name(mode: Mode, shade: bool) -> String {
    if shade {
        format!("{}-shaded", mode.name())
    } else {
        mode.name().to_string()
    }
}
