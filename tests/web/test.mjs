// The web page in headless Chromium (scripts/test-web.sh runs this):
//   node test.mjs --site DIR --voxray BIN [--out DIR] [--only NAME]
// --site: the built page (scripts/build-web.sh); --voxray: the native CLI, which renders the reference pictures
// (`voxray render --sample --backend cpu` at the page's view size); --out: where pictures and timings go
// (default: a temporary folder). Every test fails on any console error or uncaught exception in the page.
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { execFileSync } from 'node:child_process';
import { serve, launch, decodePng, encodePng, compare, WEBGPU_FLAGS } from './common.mjs';

const args = { site: null, voxray: null, out: null, only: null };
const av = process.argv.slice(2);
for (let i = 0; i < av.length; i++) args[av[i].replace(/^--/, '')] = av[++i];
for (const k of ['site', 'voxray']) if (!args[k]) { console.error(`test.mjs: --${k} is required`); process.exit(2); }
const out = args.out || fs.mkdtempSync(path.join(os.tmpdir(), 'voxray-web-'));
fs.mkdirSync(out, { recursive: true });

// ---------------------------------------------------------------- fixtures

/// A float32 .npy (indexed z, y, x): a ball of radius 0.8 with a linear fall-off, nx×ny×nz voxels.
function ballNpy(nx, ny, nz) {
  let header = `{'descr': '<f4', 'fortran_order': False, 'shape': (${nz}, ${ny}, ${nx}), }`;
  header += ' '.repeat(63 - ((10 + header.length) % 64)) + '\n';
  const head = Buffer.alloc(10);
  Buffer.from([0x93, 0x4e, 0x55, 0x4d, 0x50, 0x59, 1, 0]).copy(head);
  head.writeUInt16LE(header.length, 8);
  const data = new Float32Array(nx * ny * nz);
  for (let z = 0; z < nz; z++) for (let y = 0; y < ny; y++) for (let x = 0; x < nx; x++) {
    const r = Math.hypot(2 * x / (nx - 1) - 1, 2 * y / (ny - 1) - 1, 2 * z / (nz - 1) - 1);
    data[(z * ny + y) * nx + x] = Math.max(0, 1000 * (1 - r / 0.8));
  }
  return Buffer.concat([head, Buffer.from(header, 'latin1'), Buffer.from(data.buffer)]);
}
/// The voxels of a ball (radius 0.8 of the box, falling off linearly), x fastest, scaled to `top`.
function ballVoxels(nx, ny, nz, top) {
  const v = new Float64Array(nx * ny * nz);
  for (let z = 0; z < nz; z++) for (let y = 0; y < ny; y++) for (let x = 0; x < nx; x++) {
    const r = Math.hypot(2 * x / (nx - 1) - 1, 2 * y / (ny - 1) - 1, 2 * z / (nz - 1) - 1);
    v[(z * ny + y) * nx + x] = Math.round(Math.max(0, top * (1 - r / 0.8)));
  }
  return v;
}
/// A MetaImage .mha (header and voxels in one file) of a ball, int16 little-endian.
function ballMha(nx, ny, nz) {
  const head = `ObjectType = Image\nNDims = 3\nDimSize = ${nx} ${ny} ${nz}\nElementSpacing = 1 1 2\nElementType = MET_SHORT\n`
    + 'ElementByteOrderMSB = False\nElementDataFile = LOCAL\n';
  return Buffer.concat([Buffer.from(head, 'latin1'), Buffer.from(Int16Array.from(ballVoxels(nx, ny, nz, 3000)).buffer)]);
}
/// A legacy VTK file (binary STRUCTURED_POINTS) of a ball, uint8.
function ballVtk(nx, ny, nz) {
  const head = `# vtk DataFile Version 3.0\nball\nBINARY\nDATASET STRUCTURED_POINTS\nDIMENSIONS ${nx} ${ny} ${nz}\n`
    + `SPACING 1 1 1\nORIGIN 0 0 0\nPOINT_DATA ${nx * ny * nz}\nSCALARS v unsigned_char 1\nLOOKUP_TABLE default\n`;
  return Buffer.concat([Buffer.from(head, 'latin1'), Buffer.from(Uint8Array.from(ballVoxels(nx, ny, nz, 255)))]);
}
/// A uint8 .npy of nx×ny×nz voxels, a ramp along x.
function rampNpy(nx, ny, nz) {
  let header = `{'descr': '|u1', 'fortran_order': False, 'shape': (${nz}, ${ny}, ${nx}), }`;
  header += ' '.repeat(63 - ((10 + header.length) % 64)) + '\n';
  const head = Buffer.alloc(10);
  Buffer.from([0x93, 0x4e, 0x55, 0x4d, 0x50, 0x59, 1, 0]).copy(head);
  head.writeUInt16LE(header.length, 8);
  const data = Buffer.alloc(nx * ny * nz);
  for (let i = 0; i < data.length; i++) data[i] = Math.round((255 * (i % nx)) / (nx - 1));
  return Buffer.concat([head, Buffer.from(header, 'latin1'), data]);
}
const fixtures = path.join(out, 'fixtures');
fs.mkdirSync(fixtures, { recursive: true });
fs.writeFileSync(path.join(fixtures, 'ball.npy'), ballNpy(56, 48, 40));
fs.writeFileSync(path.join(fixtures, 'ball.mha'), ballMha(40, 36, 20));
fs.writeFileSync(path.join(fixtures, 'ball.vtk'), ballVtk(30, 30, 30));
// The native CLI writes the sample as NIfTI (gzipped), a format the page reads from bytes too.
execFileSync(args.voxray, ['convert', '--sample', path.join(fixtures, 'lobster.nii.gz'), '--force'], { stdio: 'inherit' });
// Wider than the largest 3-D texture of WebGL2 and WebGPU here (2048 per side on SwiftShader; 2048 is WebGPU's
// default limit and common in WebGL2), and thick enough to be seen.
fs.writeFileSync(path.join(fixtures, 'wide.npy'), rampNpy(4100, 64, 64));
fs.writeFileSync(path.join(fixtures, 'bad.nrrd'), 'NRRD0004\ntype: uchar\ndimension: 3\nsizes: 64 64 64\nencoding: raw\n\nnot enough voxels');

// ---------------------------------------------------------------- the page

const server = await serve({ '/fixtures/': fixtures, '/': args.site });
const browser = await launch();
// A second browser that offers WebGPU (on SwiftShader), started when a test needs it.
let webgpuBrowser = null;

/// Opens the page (`query` like '?renderer=cpu'), waits for its first full-quality frame; `webgpu`: in the browser
/// that offers WebGPU.
async function open(query = '', { webgpu = false } = {}) {
  if (webgpu && !webgpuBrowser) webgpuBrowser = await launch(WEBGPU_FLAGS);
  const context = await (webgpu ? webgpuBrowser : browser).newContext({ viewport: { width: 1100, height: 720 }, deviceScaleFactor: 1, acceptDownloads: true });
  const page = await context.newPage();
  const problems = [];
  page.on('console', (m) => { if (m.type() === 'error') problems.push(`console error: ${m.text()}`); });
  page.on('pageerror', (e) => problems.push(`uncaught: ${e.message}`));
  const t0 = Date.now();
  await page.goto(`${server.url}/${query}`);
  const p = {
    page, context, problems,
    state: () => page.evaluate(() => window.voxray_state && window.voxray_state()),
    /// Waits until a full-quality frame newer than `after` (a state) is on screen and nothing moves or loads.
    settled: async (after = null, timeout = 60000) => {
      await page.waitForFunction((n) => {
        if (window.voxray_failed) return true;
        const s = window.voxray_state && window.voxray_state();
        return s && s.full_frames > n && s.shown_full && !s.moving && !s.loading && !s.spinning;
      }, after ? after.full_frames : 0, { timeout, polling: 50 });
      const failed = await page.evaluate(() => window.voxray_failed);
      if (failed) throw new Error(`the page failed: ${failed}`);
      // Two more frames, so that the canvas shows what the state says.
      await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
      return p.state();
    },
    /// The view's pixels as { width, height, data }.
    view: async (s) => {
      const v = (s || (await p.state())).view;
      const png = await page.screenshot({ clip: { x: v.x, y: v.y, width: v.width, height: v.height } });
      return decodePng(png);
    },
    close: () => context.close(),
  };
  p.first = await p.settled();
  p.loadMs = Date.now() - t0;
  return p;
}

/// The native CPU render of the sample at the view's size, with the page's start settings (the sample's preset).
const references = {};
function reference(s, extra = []) {
  const key = `${s.view.width}x${s.view.height}${extra.join('_')}`;
  if (!references[key]) {
    const file = path.join(out, `reference-${key}.png`);
    execFileSync(args.voxray, ['render', '--sample', '--backend', 'cpu', '--size', `${s.view.width}x${s.view.height}`, ...extra, '-o', file, '--quiet'], { stdio: 'inherit' });
    references[key] = decodePng(fs.readFileSync(file));
  }
  return references[key];
}

/// The picture shows the volume: not one flat colour.
function notBlank(img) {
  const first = img.data.readUInt32LE(0);
  let other = 0;
  for (let i = 0; i < img.width * img.height; i++) if (img.data.readUInt32LE(4 * i) !== first) other++;
  return other / (img.width * img.height);
}

const check = (cond, what) => { if (!cond) throw new Error(what); };
const results = {};
const tests = [];
const test = (name, fn) => tests.push({ name, fn });

// ---------------------------------------------------------------- tests

test('the sample opens at start and matches the native CPU render; on a software GPU the page renders on the CPU', async () => {
  const p = await open();
  try {
    const s = p.first;
    check(s.volume.name === 'lobster' && s.gpu, `starts on the sample with a GPU device: ${JSON.stringify(s)}`);
    if (/SwiftShader|llvmpipe|software/i.test(s.gpu)) {
      check(s.renderer === 'cpu' && /software rasterizer/.test(s.message), `renderer ${s.renderer}, message ${s.message}`);
    }
    // The CPU renderer runs on a web worker per core (up to 8).
    const cores = await p.page.evaluate(() => navigator.hardwareConcurrency);
    check(s.cpu_threads === (cores < 2 ? 1 : Math.min(cores, 8)), `${s.cpu_threads} CPU threads on ${cores} cores`);
    const img = await p.view(s);
    fs.writeFileSync(path.join(out, 'web-start.png'), encodePng(img));
    check(notBlank(img) > 0.05, `the view is blank (${notBlank(img)})`);
    const d = compare(img, reference(s));
    results.start = { ...d, renderer: s.renderer, gpu: s.gpu, first_full_frame_ms: s.first_full_page_ms, frame_ms: s.frame_ms };
    console.log(`  ${s.renderer} vs native CPU: mean |Δ| ${d.mean.map((x) => x.toFixed(3)).join(' ')} /255, ${(100 * d.far).toFixed(2)} % of pixels past 8/255`);
    console.log(`  page load to first full frame: ${Math.round(s.first_full_page_ms)} ms (${s.renderer}, the frame ${Math.round(s.frame_ms)} ms)`);
    check(d.mean.every((m) => m <= 2), `mean difference ${d.mean} > 2/255`);
    check(p.problems.length === 0, p.problems.join('\n'));
  } finally { await p.close(); }
});

for (const [query, what] of [['?renderer=gpu', 'the texture unit\'s'], ['?renderer=gpu&filter=shader', 'the shader\'s own (as where float textures do not filter)']]) {
  test(`the GPU renderer (WebGL2) with ${what} filtering matches the native CPU render`, async () => {
    const p = await open(query);
    try {
      const s = p.first;
      check(s.renderer === 'gpu' && s.gpu_ready, `renderer ${s.renderer}, GPU ${s.gpu}, error ${s.gpu_error}`);
      check((s.gpu_filter === 'shader') === query.includes('filter=shader'), `filtering: ${s.gpu_filter}`);
      const img = await p.view(s);
      check(notBlank(img) > 0.05, 'the view is blank');
      const d = compare(img, reference(s));
      results[`gpu_${s.gpu_filter.replace(' ', '_')}`] = { ...d, gpu: s.gpu, first_full_frame_ms: s.first_full_page_ms, frame_ms: s.frame_ms };
      console.log(`  ${s.gpu}, ${s.gpu_filter} filtering vs native CPU: mean |Δ| ${d.mean.map((x) => x.toFixed(3)).join(' ')} /255, ${(100 * d.far).toFixed(2)} % past 8/255; first full frame ${Math.round(s.first_full_page_ms)} ms`);
      check(d.mean.every((m) => m <= 2), `mean difference ${d.mean} > 2/255`);
      check(p.problems.length === 0, p.problems.join('\n'));
    } finally { await p.close(); }
  });
}

test('WebGPU where the browser offers it: the GPU renderer on WebGPU matches the native CPU render', async () => {
  const p = await open('?renderer=gpu', { webgpu: true });
  try {
    const s = p.first;
    // No ?backend=: the page takes WebGPU because this browser offers an adapter (the other one falls back to WebGL2).
    check(s.renderer === 'gpu' && s.gpu_ready && /WebGpu/i.test(s.gpu), `renderer ${s.renderer}, GPU ${s.gpu}, error ${s.gpu_error}`);
    const img = await p.view(s);
    check(notBlank(img) > 0.05, 'the view is blank');
    const d = compare(img, reference(s));
    results.webgpu = { ...d, gpu: s.gpu, gpu_filter: s.gpu_filter, first_full_frame_ms: s.first_full_page_ms, frame_ms: s.frame_ms };
    console.log(`  ${s.gpu}, ${s.gpu_filter} filtering vs native CPU: mean |Δ| ${d.mean.map((x) => x.toFixed(3)).join(' ')} /255, ${(100 * d.far).toFixed(2)} % past 8/255; first full frame ${Math.round(s.first_full_page_ms)} ms`);
    check(d.mean.every((m) => m <= 2), `mean difference ${d.mean} > 2/255`);
    check(p.problems.length === 0, p.problems.join('\n'));
  } finally { await p.close(); }
});

test('the transfer-function editor opens in the page (README\'s screenshot)', async () => {
  const p = await open('?tf_editor=1');
  try {
    const s = p.first;
    check(s.tf_editor, 'the editor is not open');
    const withEditor = await p.view(s);
    const q = await open();
    const without = await q.view(q.first);
    await q.close();
    check(Math.max(...compare(withEditor, without).mean) > 1, 'the editor is not drawn over the view');
    await p.page.screenshot({ path: path.join(out, 'web-page.png') });
    check(p.problems.length === 0, p.problems.join('\n'));
  } finally { await p.close(); }
});

test('without a GPU raycaster (?gpu=off) the CPU renderer matches the native one, on the page\'s thread and in web workers alike', async () => {
  const p = await open('?gpu=off&workers=1');
  try {
    const s = p.first;
    check(s.renderer === 'cpu' && s.gpu === null && s.cpu_threads === 1, `renderer ${s.renderer}, GPU ${s.gpu}, ${s.cpu_threads} threads`);
    const one = await p.view(s);
    const d = compare(one, reference(s));
    console.log(`  wasm CPU vs native CPU: mean |Δ| ${d.mean.map((x) => x.toFixed(4)).join(' ')} /255 (frame ${Math.round(s.frame_ms)} ms)`);
    check(d.mean.every((m) => m <= 2), `mean difference ${d.mean} > 2/255`);
    // The web workers' frame, assembled from bands, is this one exactly.
    const q = await open('?gpu=off');
    try {
      check(q.first.cpu_threads > 1 || (await q.page.evaluate(() => navigator.hardwareConcurrency)) < 2, `${q.first.cpu_threads} CPU threads`);
      const w = compare(await q.view(q.first), one);
      check(w.mean.every((m) => m === 0), `workers and one thread differ: mean |Δ| ${w.mean}`);
      console.log(`  ${q.first.cpu_threads} web workers: the same picture (frame ${Math.round(q.first.frame_ms)} ms)`);
      check(q.problems.length === 0, q.problems.join('\n'));
    } finally { await q.close(); }
    check(p.problems.length === 0, p.problems.join('\n'));
  } finally { await p.close(); }
});

test('keys 0–4 switch modes and change the picture; a drag turns it; the step slider sets the step', async () => {
  const p = await open();
  try {
    let s = p.first;
    const { page } = p;
    const v = s.view;
    let before = await p.view(s);
    // Keys go to the canvas: give it the focus (a click without movement changes nothing).
    await page.mouse.click(v.x + v.width / 2, v.y + v.height / 2);
    const names = ['xray', 'mip', 'minip', 'composite', 'iso'];
    for (const k of [0, 1, 2, 4, 3]) {
      await page.keyboard.press(`Digit${k}`);
      const t = await p.settled(s);
      check(t.mode === names[k], `key ${k}: mode ${t.mode}`);
      const img = await p.view(t);
      const d = compare(img, before);
      check(Math.max(...d.mean) > 1, `key ${k} (${names[k]}): the picture hardly changed (${d.mean})`);
      before = img;
      s = t;
    }
    // A slow drag (no spin) to the right turns the volume about the view's up.
    const cx = v.x + v.width / 2, cy = v.y + v.height / 2;
    await page.mouse.move(cx - 100, cy);
    await page.mouse.down();
    for (let i = 1; i <= 20; i++) { await page.mouse.move(cx - 100 + 10 * i, cy); await page.waitForTimeout(30); }
    await page.waitForTimeout(300);
    await page.mouse.up();
    const turned = await p.settled(s);
    const e0 = s.camera.eye, e1 = turned.camera.eye;
    check(Math.hypot(e1[0] - e0[0], e1[1] - e0[1], e1[2] - e0[2]) > 10, `the drag did not move the eye: ${e0} → ${e1}`);
    check(!turned.spinning, 'a slow drag left it spinning');
    const dragged = await p.view(turned);
    check(Math.max(...compare(dragged, before).mean) > 1, 'the drag did not change the picture');
    // The step slider: a click at 70 % of its rail.
    const r = turned.step_slider;
    await page.mouse.click(r.x + 0.7 * r.width, r.y + r.height / 2);
    const stepped = await p.settled(turned);
    check(Math.abs(stepped.step - turned.step) > 1, `step ${turned.step} → ${stepped.step}`);
    check(Math.max(...compare(await p.view(stepped), dragged).mean) > 0.05, 'the step changed nothing on screen');
    console.log(`  modes ok; drag moved the eye ${e0.map(Math.round)} → ${e1.map(Math.round)}; step ${turned.step} → ${stepped.step}`);
    check(p.problems.length === 0, p.problems.join('\n'));
  } finally { await p.close(); }
});

/// Clicks the centre of a widget the app reports (`state.widgets[name]`) once it is drawn and has stayed in place for
/// a few frames (egui lays a new popup out in a first, hidden pass); the pointer first hovers it, and the press and
/// the release come in frames of their own, as a hand's would.
async function clickWidget(p, name, { tries: most = 200, quiet = false } = {}) {
  const frames = (n) => p.page.evaluate((n) => new Promise((r) => { const f = (k) => (k ? requestAnimationFrame(() => f(k - 1)) : r()); f(n); }), n);
  let last = null;
  for (let tries = 0; ; tries++) {
    const r = (await p.state())?.widgets?.[name];
    if (r && last && JSON.stringify(r) === JSON.stringify(last)) break;
    if (tries > most) {
      if (quiet) return false;
      throw new Error(`no widget ${name} on the page`);
    }
    last = r;
    await frames(3);
  }
  await p.page.mouse.move(last.x + last.width / 2, last.y + last.height / 2);
  await frames(2);
  await p.page.mouse.down();
  await frames(2);
  await p.page.mouse.up();
  await frames(2);
  return true;
}

/// Opens the menu `menu` and clicks its entry `item`. A click can land while the menu is still closing from the
/// previous pick (a slow frame on a loaded machine), so where the entry does not show, the menu is opened again.
async function pickFromMenu(p, menu, item) {
  for (let attempt = 0; attempt < 4; attempt++) {
    await clickWidget(p, menu);
    if (await clickWidget(p, item, { tries: 40, quiet: true })) return;
  }
  throw new Error(`no entry ${item} in the ${menu} menu`);
}

test('the menus: Interpolation ▸ Nearest Neighbor changes the picture; Renderer ▸ GPU and ▸ CPU switch renderers', async () => {
  const p = await open();
  try {
    let s = p.first;
    const linear = await p.view(s);
    check(s.interpolation === 'linear', `interpolation ${s.interpolation}`);
    await pickFromMenu(p, 'Interpolation', 'Nearest Neighbor');
    s = await p.settled(s);
    check(s.interpolation === 'nearest', `interpolation ${s.interpolation}`);
    const nearest = await p.view(s);
    const dn = compare(nearest, linear);
    check(Math.max(...dn.mean) > 0.2, `nearest looks like linear: mean |Δ| ${dn.mean}`);
    // Each renderer by the menu (the page starts on the CPU on a software GPU, else on the GPU).
    await p.page.waitForFunction(() => window.voxray_state().gpu_ready, null, { timeout: 30000 });
    for (const which of s.renderer === 'cpu' ? ['GPU', 'CPU'] : ['CPU', 'GPU']) {
      await pickFromMenu(p, 'Renderer', which);
      const t = await p.settled(s);
      check(t.renderer === which.toLowerCase(), `Renderer ▸ ${which}: renderer ${t.renderer}`);
      // Both draw the same picture.
      const d = compare(await p.view(t), nearest);
      check(d.mean.every((m) => m <= 2), `${which} differs: mean |Δ| ${d.mean}`);
      s = t;
    }
    console.log(`  nearest vs linear: mean |Δ| ${dn.mean.map((x) => x.toFixed(2)).join(' ')} /255`);
    check(p.problems.length === 0, p.problems.join('\n'));
  } finally { await p.close(); }
});

test('a fast drag leaves it spinning at reduced resolution (adaptive quality); Space stops it at full quality', async () => {
  const p = await open();
  try {
    const { page } = p;
    const s = p.first;
    const v = s.view;
    const cx = v.x + v.width / 2, cy = v.y + v.height / 2;
    await page.mouse.move(cx - 150, cy);
    await page.mouse.down();
    await page.waitForTimeout(100);
    for (let i = 1; i <= 6; i++) { await page.mouse.move(cx - 150 + 50 * i, cy); await page.waitForTimeout(15); }
    await page.mouse.up();
    await page.waitForFunction(() => window.voxray_state().spinning, null, { timeout: 10000, polling: 20 });
    // While it spins, frames come at a reduced size, adapted to the frame time.
    await page.waitForFunction((n) => { const t = window.voxray_state(); return t.frames > n + 3 && !t.shown_full; }, s.frames, { timeout: 30000, polling: 20 });
    const spinning = await p.state();
    const fullWidth = Math.round(v.width * v.pixels_per_point);
    check(spinning.spinning && spinning.shown_size[0] < fullWidth, `spinning ${spinning.spinning}, frame ${spinning.shown_size} of ${fullWidth} wide`);
    const e0 = spinning.camera.eye;
    // The spin turns the view within a few frames (given up to 5 s: frames are slow on a loaded machine).
    await page.waitForFunction((e0) => {
      const e = window.voxray_state().camera.eye;
      return Math.hypot(e[0] - e0[0], e[1] - e0[1], e[2] - e0[2]) > 1;
    }, e0, { timeout: 5000, polling: 20 }).catch(() => {});
    const e1 = (await p.state()).camera.eye;
    check(Math.hypot(e1[0] - e0[0], e1[1] - e0[1], e1[2] - e0[2]) > 1, 'the spin does not turn the view');
    await page.keyboard.press('Space');
    const stopped = await p.settled(spinning);
    check(!stopped.spinning && stopped.shown_full && stopped.shown_size[0] === fullWidth, `after Space: spinning ${stopped.spinning}, frame ${stopped.shown_size}`);
    console.log(`  spinning frames ${spinning.shown_size.join('×')} (scale ${spinning.interactive_scale.toFixed(2)}), at rest ${stopped.shown_size.join('×')}`);
    check(p.problems.length === 0, p.problems.join('\n'));
  } finally { await p.close(); }
});

test('files in the single-file formats open through the file input: NIfTI (.nii.gz), MetaImage (.mha), VTK (.vtk)', async () => {
  const p = await open();
  try {
    let s = p.first;
    for (const [file, name, dims] of [['lobster.nii.gz', 'lobster', '301,324,56'], ['ball.mha', 'ball', '40,36,20'], ['ball.vtk', 'ball', '30,30,30']]) {
      await p.page.setInputFiles('#voxray-file', path.join(fixtures, file));
      s = await p.settled(s);
      check(!s.error && s.volume.name === name && s.volume.dims.join() === dims, `${file}: ${JSON.stringify(s.volume)}, error ${s.error}`);
      check(notBlank(await p.view(s)) > 0.05, `${file} is not drawn`);
    }
    check(p.problems.length === 0, p.problems.join('\n'));
  } finally { await p.close(); }
});

test('a file given through the file input opens and renders; a bad one shows its error and the volume stays', async () => {
  const p = await open();
  try {
    const { page } = p;
    let s = p.first;
    await page.setInputFiles('#voxray-file', path.join(fixtures, 'ball.npy'));
    s = await p.settled(s);
    check(s.volume.name === 'ball' && s.volume.dims.join() === '56,48,40', `opened ${JSON.stringify(s.volume)}, error ${s.error}`);
    check(!s.error, `error: ${s.error}`);
    const ball = await p.view(s);
    check(notBlank(ball) > 0.05, 'the ball is not drawn');
    fs.writeFileSync(path.join(out, 'web-ball.png'), encodePng(ball));
    await page.setInputFiles('#voxray-file', path.join(fixtures, 'bad.nrrd'));
    await page.waitForFunction(() => window.voxray_state().error, null, { timeout: 30000 });
    s = await p.state();
    check(/bad\.nrrd/.test(s.error), `error names the file: ${s.error}`);
    check(s.volume.name === 'ball', `the current volume stays: ${s.volume.name}`);
    await page.screenshot({ path: path.join(out, 'web-error.png') });
    console.log(`  bad file: ${s.error}`);
    check(p.problems.length === 0, p.problems.join('\n'));
  } finally { await p.close(); }
});

test('a file dropped on the page opens; several files dropped say what the page can open', async () => {
  const p = await open();
  try {
    const { page } = p;
    let s = p.first;
    const drop = (names) => page.evaluate(async (names) => {
      const dt = new DataTransfer();
      for (const n of names) dt.items.add(new File([await (await fetch(`fixtures/${n}`)).arrayBuffer()], n));
      const canvas = document.getElementById('voxray-canvas');
      for (const type of ['dragenter', 'dragover', 'drop']) {
        canvas.dispatchEvent(new DragEvent(type, { dataTransfer: dt, bubbles: true, cancelable: true, clientX: 600, clientY: 300 }));
      }
    }, names);
    await drop(['ball.npy']);
    s = await p.settled(s);
    check(s.volume.name === 'ball' && !s.error, `dropped: ${s.volume.name}, error ${s.error}`);
    await drop(['ball.npy', 'bad.nrrd']);
    await page.waitForFunction(() => window.voxray_state().error, null, { timeout: 30000 });
    s = await p.state();
    check(/2 files dropped.*one file/.test(s.error) && s.volume.name === 'ball', `error ${s.error}`);
    check(p.problems.length === 0, p.problems.join('\n'));
  } finally { await p.close(); }
});

test('a volume past WebGL2\'s largest 3-D texture says so and renders on the CPU', async () => {
  const p = await open('?renderer=gpu');
  try {
    const { page } = p;
    let s = p.first;
    await page.setInputFiles('#voxray-file', path.join(fixtures, 'wide.npy'));
    s = await p.settled(s);
    check(s.volume.name === 'wide', `volume ${s.volume.name}, error ${s.error}`);
    check(/largest 3-D texture.*CPU renderer draws it/.test(s.gpu_error) && s.renderer === 'cpu', `GPU error ${s.gpu_error}, renderer ${s.renderer}`);
    const wide = await p.view(s);
    fs.writeFileSync(path.join(out, 'web-wide.png'), encodePng(wide));
    check(notBlank(wide) > 0.01, `the CPU did not draw it (${notBlank(wide)})`);
    console.log(`  ${s.gpu_error}`);
    check(p.problems.length === 0, p.problems.join('\n'));
  } finally { await p.close(); }
});

test('?url= fetches a volume over HTTP; a missing one says so', async () => {
  const p = await open('?url=fixtures/ball.npy');
  try {
    let s = p.first;
    if (s.volume.name !== 'ball') s = await p.settled(s);
    check(s.volume.name === 'ball', `volume ${s.volume.name}, error ${s.error}`);
  } finally { await p.close(); }
  const q = await open('?url=fixtures/missing.nrrd');
  try {
    await q.page.waitForFunction(() => window.voxray_state().error, null, { timeout: 30000 });
    const s = await q.state();
    check(/missing\.nrrd.*404/.test(s.error) && s.volume.name === 'lobster', `error ${s.error}, volume ${s.volume.name}`);
    // The failed fetch itself is the browser's console error (a 404), the one expected here.
    check(q.problems.every((m) => /404/.test(m)), q.problems.join('\n'));
  } finally { await q.close(); }
});

test('S downloads the view as a PNG', async () => {
  const p = await open();
  try {
    const s = p.first;
    const v = s.view;
    await p.page.mouse.click(v.x + v.width / 2, v.y + v.height / 2);
    await p.page.waitForTimeout(500);
    const now = await p.view();
    const [download] = await Promise.all([p.page.waitForEvent('download', { timeout: 30000 }), p.page.keyboard.press('KeyS')]);
    const file = path.join(out, 'download.png');
    await download.saveAs(file);
    const img = decodePng(fs.readFileSync(file));
    check(img.width === v.width && img.height === v.height, `downloaded ${img.width}×${img.height}, view ${v.width}×${v.height}`);
    check(/lobster-composite\.png/.test(download.suggestedFilename()), download.suggestedFilename());
    const d = compare(img, now);
    check(Math.max(...d.mean) < 1, `the download is not the view: mean |Δ| ${d.mean}`);
    check(p.problems.length === 0, p.problems.join('\n'));
  } finally { await p.close(); }
});

// ---------------------------------------------------------------- run

let failed = 0, ran = 0;
for (const t of tests) {
  if (args.only && !t.name.includes(args.only)) continue;
  ran++;
  const t0 = Date.now();
  try {
    await t.fn();
    console.log(`ok   ${t.name} (${((Date.now() - t0) / 1000).toFixed(1)} s)`);
  } catch (e) {
    failed++;
    console.log(`FAIL ${t.name} (${((Date.now() - t0) / 1000).toFixed(1)} s)\n  ${String(e.stack || e).split('\n').join('\n  ')}`);
  }
}
await browser.close();
if (webgpuBrowser) await webgpuBrowser.close();
await server.close();
fs.writeFileSync(path.join(out, 'results.json'), JSON.stringify(results, null, 1));
console.log(`${failed ? 'FAILED' : 'passed'}: ${ran - failed} of ${ran}; pictures and results.json in ${out}`);
// --only that matches nothing is a mistake, not a pass.
process.exit(failed || ran === 0 ? 1 : 0);
