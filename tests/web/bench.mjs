// voxray's web page against vtk.js's vtkVolumeMapper on the benchmark scene (../shared/bench/peers/SCENE.md),
// side by side in one headless Chromium (SwiftShader: WebGL2 through ANGLE, WebGPU through Dawn), several rounds,
// the order rotated each round. voxray runs three ways: its CPU renderer (WebAssembly, 1 thread: what the page
// renders with where the GPU is a software one, as here), its GPU renderer on WebGL2 (vtk.js's API) and on WebGPU.
//   node bench.mjs --site DIR --vtkjs DIR --volume ml_256.raw [--rounds 3] [--frames 20]
//        [--modes composite,mip] [--runs cpu,webgl,webgpu] [--out results.json]
// (--runs also takes cpu1: the CPU renderer on the page's one thread, without its workers)
// --site: the built page (scripts/build-web.sh); --vtkjs: a folder with page.html and dist/bench.js (the peers'
// js/ folder, bundled); --volume: volgen.py's bytes, which voxray's own Marschner–Lobb must equal (checked).
// Prints a markdown table and one JSON line per run.
import fs from 'node:fs';
import os from 'node:os';
import { serve, launch, median, WEBGPU_FLAGS } from './common.mjs';
import { createHash } from 'node:crypto';

const args = { rounds: 3, frames: 20, modes: 'composite,mip', runs: 'cpu,webgl,webgpu', out: null, site: null, vtkjs: null, volume: null, size: 256, image: 512 };
const av = process.argv.slice(2);
for (let i = 0; i < av.length; i++) {
  const k = av[i].replace(/^--/, '');
  args[k] = ['rounds', 'frames', 'size', 'image'].includes(k) ? parseInt(av[++i], 10) : av[++i];
}
for (const k of ['site', 'vtkjs', 'volume']) if (!args[k]) { console.error(`bench.mjs: --${k} is required`); process.exit(2); }

// SCENE.md's transfer functions, as volgen.py gives them to every peer.
const tf = {
  opacity: [[0, 0.0], [128, 0.0], [255, 0.1]],
  mipOpacity: [[0, 0.0], [255, 1.0]],
  color: [[0, [0.5, 0.5, 0.5]], [128, [0.6, 0.6, 0.6]], [192, [0.2, 0.45, 1.0]], [255, [1.0, 0.45, 0.1]]],
};
const volume = fs.readFileSync(args.volume);
const volumeSha = createHash('sha1').update(volume).digest('hex');
const volDir = fs.mkdtempSync(`${os.tmpdir()}/voxray-bench-`);
fs.copyFileSync(args.volume, `${volDir}/volume.raw`);

const server = await serve({ '/voxray/': args.site, '/vtkjs/': args.vtkjs, '/data/': volDir });
// One browser for all: it offers WebGL2 (vtk.js, voxray ?backend=webgl) and WebGPU, both on SwiftShader.
const browser = await launch(WEBGPU_FLAGS);
const errors = [];
const rows = [];
// voxray renders its own Marschner–Lobb: once, check that it is volgen.py's, byte for byte.
let volumeChecked = false;

async function vtkjs(mode) {
  const ctx = await browser.newContext({ viewport: { width: args.image, height: args.image }, deviceScaleFactor: 1 });
  const page = await ctx.newPage();
  page.on('pageerror', (e) => errors.push(`vtk.js: ${e.message}`));
  await page.goto(`${server.url}/vtkjs/page.html`);
  await page.waitForFunction(() => window.benchReady === true);
  const r = await page.evaluate((o) => window.runBench(o).then((r) => ({ ...r, png: null })), {
    url: '/data/volume.raw', size: args.size, image: args.image, frames: args.frames, mode: mode === 'composite-shaded' ? 'composite' : mode,
    shade: mode === 'composite-shaded', sample: 0.5, png: false, ...tf,
  });
  await ctx.close();
  return { renderer: 'vtk.js', mode, first_ms: r.first * 1e3, times_ms: r.times.map((t) => t * 1e3), backend: r.gl_renderer };
}

const RUNS = {
  cpu: { label: 'voxray CPU', renderer: 'cpu', backend: 'webgl' },
  cpu1: { label: 'voxray CPU 1 thread', renderer: 'cpu-1', backend: 'webgl' },
  webgl: { label: 'voxray WebGL2', renderer: 'gpu', backend: 'webgl' },
  webgpu: { label: 'voxray WebGPU', renderer: 'gpu', backend: 'webgpu' },
};
async function voxray(mode, run) {
  const { renderer, backend } = RUNS[run];
  const ctx = await browser.newContext({ viewport: { width: 1100, height: 720 }, deviceScaleFactor: 1 });
  const page = await ctx.newPage();
  page.on('pageerror', (e) => errors.push(`voxray: ${e.message}`));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`voxray console: ${m.text()}`); });
  await page.goto(`${server.url}/voxray/?backend=${backend}`);
  await page.waitForFunction(() => window.voxray_failed || (window.voxray_state && window.voxray_state()?.full_frames > 0), null, { timeout: 120000 });
  const failed = await page.evaluate(() => window.voxray_failed);
  if (failed) throw new Error(`voxray page failed: ${failed}`);
  if (!volumeChecked) {
    volumeChecked = true;
    const sha = await page.evaluate(async (n) => {
      const d = await crypto.subtle.digest('SHA-1', window.voxray.ml_volume(n));
      return [...new Uint8Array(d)].map((b) => b.toString(16).padStart(2, '0')).join('');
    }, args.size);
    if (sha !== volumeSha) throw new Error(`voxray's Marschner–Lobb (${sha}) is not volgen.py's (${volumeSha})`);
  }
  const r = JSON.parse(await page.evaluate((a) => window.voxray.bench(a.mode, a.frames, a.size, a.image, a.renderer),
    { mode, frames: args.frames, size: args.size, image: args.image, renderer }));
  await ctx.close();
  if (backend === 'webgpu' && renderer === 'gpu' && !/WebGpu/.test(r.backend)) throw new Error(`not on WebGPU: ${r.backend}`);
  return { renderer: RUNS[run].label, mode, first_ms: r.first_ms, times_ms: r.times_ms, backend: r.backend };
}

const modes = args.modes.split(',');
const runs = args.runs.split(',');
for (const r of runs) if (!RUNS[r]) { console.error(`bench.mjs: unknown run ${r} (cpu, cpu1, webgl, webgpu)`); process.exit(2); }
const results = [];
for (let round = 0; round < args.rounds; round++) {
  for (const mode of modes) {
    // Rotate the order, so that no one always meets a warmer or a busier machine.
    const all = ['vtk.js', ...runs];
    const order = all.map((_, i) => all[(i + round) % all.length]);
    for (const who of order) {
      const r = who === 'vtk.js' ? await vtkjs(mode) : await voxray(mode, who);
      r.round = round;
      r.median_ms = median(r.times_ms);
      r.loadavg = os.loadavg()[0];
      results.push(r);
      rows.push(r);
      console.log(JSON.stringify({ ...r, times_ms: r.times_ms.map((t) => Math.round(t * 10) / 10) }));
    }
  }
}
await browser.close();
await server.close();
fs.rmSync(volDir, { recursive: true, force: true });

const fmt = (ms) => `${Math.round(ms)} ms`;
const table = ['| mode | vtk.js (vtkVolumeMapper, WebGL2) |' + runs.map((r) => ` ${RUNS[r].label} | vtk.js / it |`).join(''),
  '|---|---|' + runs.map(() => '---|---|').join('')];
const summary = {};
for (const mode of modes) {
  const of = (who) => median(results.filter((r) => r.mode === mode && r.renderer === who).map((r) => r.median_ms));
  const v = of('vtk.js');
  summary[mode] = { vtkjs_ms: v };
  let row = `| ${mode} | ${fmt(v)} |`;
  for (const run of runs) {
    const x = of(RUNS[run].label);
    summary[mode][run] = { ms: x, vtkjs_over: v / x };
    row += ` ${fmt(x)} | ${(v / x).toFixed(2)}× |`;
  }
  table.push(row);
}
const backends = [...new Set(results.map((r) => `${r.renderer}: ${r.backend}`))];
console.log(`\nmedians of ${args.frames} frames, then of ${args.rounds} rounds; load average ${Math.min(...results.map((r) => r.loadavg)).toFixed(1)}–${Math.max(...results.map((r) => r.loadavg)).toFixed(1)}\n${backends.join('\n')}`);
console.log(table.join('\n'));
if (args.out) fs.writeFileSync(args.out, JSON.stringify({ summary, results, errors }, null, 1));
if (errors.length) { console.error('errors:\n' + errors.join('\n')); process.exit(1); }
