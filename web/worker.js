// A web worker of the voxray page: its own instance of the page's WebAssembly (the page sends the compiled module),
// holding a copy of the volume and rendering bands of rows of CPU frames (crates/voxray-viewer/src/workers.rs).
// Messages in: { module }, then { meta, voxels } per volume and { seq, job, y0, y1 } per band. Out, per band:
// { seq, y0, pixels } (RGBA floats, moved, not copied) or { seq, error }.
import init, * as voxray from './voxray_viewer.js';

let ready = null;
let failed = null;
onmessage = async (e) => {
  const m = e.data;
  if (m.module) {
    ready = init({ module_or_path: m.module }).catch((err) => { failed = `could not start: ${err}`; });
    return;
  }
  await ready;
  try {
    if (failed) throw new Error(failed);
    if (m.meta) {
      voxray.worker_volume(m.meta, m.voxels);
    } else {
      const pixels = voxray.worker_band(m.job, m.y0, m.y1);
      postMessage({ seq: m.seq, y0: m.y0, pixels }, [pixels.buffer]);
    }
  } catch (err) {
    postMessage({ seq: m.seq, error: String(err && err.message ? err.message : err) });
  }
};
