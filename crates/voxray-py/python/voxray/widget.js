// voxray.Widget's page side: shows the frames the kernel renders, sends the
// pointer's drags and the wheel's zoom (one at a time: the next once the
// kernel has answered), and binds the controls to the widget's traits.

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

function render({ model, el: host }) {
  const root = el("div", { class: "voxray-widget" });
  const view = el("div", { class: "voxray-view" });
  const img = el("img", { alt: "voxray frame", draggable: "false" });
  view.append(img);

  // Controls.
  const mode = el("select", { class: "voxray-mode" });
  const tf = el("select", { class: "voxray-tf" });
  const step = el("input", { type: "range", min: "-2.3", max: "1.6", step: "0.01", class: "voxray-step" });
  const stepText = el("span");
  const shade = el("input", { type: "checkbox", class: "voxray-shade" });
  const auto = el("input", { type: "checkbox", class: "voxray-window-auto" });
  const lo = el("input", { type: "range", min: "0", max: "1000", class: "voxray-window-min" });
  const hi = el("input", { type: "range", min: "0", max: "1000", class: "voxray-window-max" });
  const winText = el("span");
  const status = el("span", { class: "voxray-status" });
  const error = el("div", { class: "voxray-error" });
  const controls = el(
    "div",
    { class: "voxray-controls" },
    el("label", {}, "mode", mode),
    el("label", {}, "tf", tf),
    el("label", {}, "step", step, stepText),
    el("label", {}, shade, "shade"),
    el("label", {}, auto, "auto window"),
    el("label", {}, "window", lo, hi, winText),
    status,
  );
  root.append(view, controls, error);
  host.append(root);

  function options(select, values, current) {
    select.replaceChildren(...values.map((v) => el("option", { value: v }, v === "" ? "(default)" : v)));
    select.value = current;
  }
  const bounds = () => model.get("window_bounds");
  const toSlider = (v) => {
    const [a, b] = bounds();
    return String(Math.round(((v - a) / (b - a || 1)) * 1000));
  };
  const fromSlider = (s) => {
    const [a, b] = bounds();
    return a + (Number(s) / 1000) * (b - a);
  };

  function sync() {
    options(mode, model.get("modes"), model.get("mode"));
    options(tf, model.get("presets"), model.get("tf"));
    const s = model.get("step");
    step.value = String(Math.log(s));
    stepText.textContent = s.toFixed(2);
    shade.checked = model.get("shade");
    shade.disabled = model.get("mode") !== "composite";
    const w = model.get("window");
    auto.checked = w === null;
    lo.disabled = hi.disabled = w === null;
    const [a, b] = bounds();
    const [wa, wb] = w === null ? [a, b] : w;
    lo.value = toSlider(wa);
    hi.value = toSlider(wb);
    winText.textContent = w === null ? "auto" : `${wa.toPrecision(4)}:${wb.toPrecision(4)}`;
    view.style.width = `${model.get("width")}px`;
    view.style.height = `${model.get("height")}px`;
    error.textContent = model.get("error");
  }

  const set = (name, value) => {
    model.set(name, value);
    model.save_changes();
  };
  mode.addEventListener("change", () => set("mode", mode.value));
  tf.addEventListener("change", () => set("tf", tf.value));
  step.addEventListener("change", () => set("step", Math.round(Math.exp(Number(step.value)) * 100) / 100));
  shade.addEventListener("change", () => set("shade", shade.checked));
  auto.addEventListener("change", () => {
    if (auto.checked) set("window", null);
    else set("window", bounds().slice());
  });
  const setWindow = () => {
    let a = fromSlider(lo.value);
    let b = fromSlider(hi.value);
    if (a > b) [a, b] = [b, a];
    set("window", [a, b]);
  };
  lo.addEventListener("change", setWindow);
  hi.addEventListener("change", setWindow);

  // Frames.
  let url = null;
  function showFrame() {
    const data = model.get("frame");
    if (!data || data.byteLength === 0) return;
    const next = URL.createObjectURL(new Blob([data], { type: model.get("frame_format") }));
    img.src = next;
    if (url) URL.revokeObjectURL(url);
    url = next;
    root.dataset.frameId = String(model.get("frame_id"));
    root.dataset.quality = model.get("quality");
    status.textContent = `${model.get("quality")} ${model.get("render_ms").toFixed(0)} ms`;
  }

  // Moves, one in flight at a time; the rest add up meanwhile.
  let inflight = false;
  let pending = null; // {kind, ...}
  let wantEnd = false;
  function flush() {
    if (inflight) return;
    if (pending) {
      const p = pending;
      pending = null;
      inflight = true;
      if (p.type === "drag") {
        model.send({ ...p, width: view.clientWidth, height: view.clientHeight });
      } else {
        model.send(p);
      }
    } else if (wantEnd) {
      wantEnd = false;
      inflight = true;
      model.send({ type: "end" });
    }
  }
  model.on("msg:custom", (msg) => {
    if (msg && msg.type === "ack") {
      inflight = false;
      flush();
    }
  });

  const pos = (e) => {
    const r = view.getBoundingClientRect();
    return { x: e.clientX - r.left, y: e.clientY - r.top };
  };
  let last = null;
  let button = 0;
  view.addEventListener("pointerdown", (e) => {
    e.preventDefault();
    view.setPointerCapture(e.pointerId);
    last = pos(e);
    button = e.shiftKey || e.button === 1 ? 1 : 0;
  });
  view.addEventListener("pointermove", (e) => {
    if (last === null) return;
    const p = pos(e);
    if (button === 1) {
      if (pending && pending.type === "pan") {
        pending.dx += p.x - last.x;
        pending.dy += p.y - last.y;
      } else {
        pending = { type: "pan", dx: p.x - last.x, dy: p.y - last.y, height: view.clientHeight };
      }
    } else if (pending && pending.type === "drag") {
      pending.x1 = p.x;
      pending.y1 = p.y;
    } else {
      pending = { type: "drag", x0: last.x, y0: last.y, x1: p.x, y1: p.y };
    }
    last = p;
    flush();
  });
  const up = (e) => {
    if (last === null) return;
    last = null;
    wantEnd = true;
    flush();
  };
  view.addEventListener("pointerup", up);
  view.addEventListener("pointercancel", up);
  view.addEventListener("dblclick", () => {
    pending = { type: "reset" };
    flush();
  });
  let wheelTimer = null;
  view.addEventListener(
    "wheel",
    (e) => {
      e.preventDefault();
      const f = Math.exp(-e.deltaY * 0.0015);
      if (pending && pending.type === "zoom") pending.factor *= f;
      else pending = { type: "zoom", factor: f };
      flush();
      clearTimeout(wheelTimer);
      wheelTimer = setTimeout(() => {
        wantEnd = true;
        flush();
      }, 250);
    },
    { passive: false },
  );

  for (const name of ["mode", "tf", "step", "shade", "window", "window_bounds", "width", "height", "error", "modes", "presets"]) {
    model.on(`change:${name}`, sync);
  }
  model.on("change:frame", showFrame);
  sync();
  showFrame();
  return () => {
    if (url) URL.revokeObjectURL(url);
  };
}

export default { render };
