//! The panels around the view: the menu bar, the controls on the left and
//! the status line.

use super::ViewerApp;
use crate::files::Purpose;
use crate::model::{mode_index, RendererKind, MODES, SLIDER_MAX};
use voxray_core::{Interpolation, Mode, Projection, Vec3};

impl ViewerApp {
    pub(super) fn menus(&mut self, ui: &mut egui::Ui) {
        // Only what is drawn this frame: a menu's items while it is open.
        self.widget_rects.clear();
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                let ctx = ui.ctx().clone();
                if ui.button("Open…").clicked() {
                    self.ask(Purpose::OpenVolume, "", &ctx);
                    ui.close();
                }
                if ui.button("Save image…").clicked() {
                    let name = format!("{}-{}.png", self.model.volume.name, self.model.settings.mode.name());
                    self.ask(Purpose::SaveImage, &name, &ctx);
                    ui.close();
                }
                if ui.button("Load transfer function…").clicked() {
                    self.ask(Purpose::LoadTransferFunction, "", &ctx);
                    ui.close();
                }
                if ui.button("Save transfer function…").clicked() {
                    let name = format!("{}.json", self.model.tf.name.replace(' ', "_"));
                    self.ask(Purpose::SaveTransferFunction, &name, &ctx);
                    ui.close();
                }
                // A page is closed by its browser; its turntables come from the CLI.
                #[cfg(not(target_arch = "wasm32"))]
                {
                    if ui.button("Export turntable…").clicked() {
                        let name = format!("{}-turntable.gif", self.model.volume.name);
                        self.ask(Purpose::SaveTurntable, &name, &ctx);
                        ui.close();
                    }
                    ui.separator();
                    if ui.button("Quit").clicked() {
                        ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                    }
                }
            });
            ui.menu_button("Volume rendering", |ui| {
                for (i, (m, label)) in MODES.iter().enumerate() {
                    let r = ui.radio(self.model.settings.mode == *m, format!("{label}    {i}"));
                    // The accessible name is the label alone (tests and screen readers).
                    r.widget_info(|| {
                        egui::WidgetInfo::labeled(egui::Role::RadioButton, true, *label)
                    });
                    if r.clicked() {
                        self.model.set_mode(*m);
                        ui.close();
                    }
                }
            });
            let menu = ui.menu_button("Interpolation", |ui| {
                for (m, label) in [
                    (Interpolation::Nearest, "Nearest Neighbor"),
                    (Interpolation::Linear, "Linear"),
                    (Interpolation::Cubic, "Cubic B-spline"),
                ] {
                    // Its fetches reach past a brick's apron (`bricks::check_settings`).
                    let enabled = m != Interpolation::Cubic || self.model.bricked.is_none();
                    let r = ui
                        .add_enabled(
                            enabled,
                            egui::RadioButton::new(self.model.settings.interpolation == m, label),
                        )
                        .on_hover_text(if m == Interpolation::Cubic {
                            "Smooth cubic B-spline reconstruction (eight trilinear fetches a sample): no trilinear creases, at several times the cost"
                        } else {
                            label
                        })
                        .on_disabled_hover_text("Not available for bricked volumes yet");
                    self.widget_rects.insert(label, r.rect);
                    if r.clicked() {
                        self.model.settings.interpolation = m;
                        self.model.touch();
                        ui.close();
                    }
                }
            });
            self.widget_rects
                .insert("Interpolation", menu.response.rect);
            let menu = ui.menu_button("Renderer", |ui| {
                let gpu_ok = self.gpu.as_ref().is_some_and(|g| g.ready());
                let r = ui.add_enabled(
                    gpu_ok,
                    egui::RadioButton::new(self.model.renderer == RendererKind::Gpu, "GPU"),
                );
                self.widget_rects.insert("GPU", r.rect);
                if r.clicked() {
                    self.model.renderer = RendererKind::Gpu;
                    self.model.touch();
                    ui.close();
                }
                let r = ui.radio(self.model.renderer == RendererKind::Cpu, "CPU");
                self.widget_rects.insert("CPU", r.rect);
                if r.clicked() {
                    self.model.renderer = RendererKind::Cpu;
                    self.model.touch();
                    ui.close();
                }
            });
            self.widget_rects.insert("Renderer", menu.response.rect);
            ui.menu_button("View", |ui| {
                if ui
                    .checkbox(&mut self.show_tf, "Transfer function editor")
                    .clicked()
                {
                    ui.close();
                }
                if ui.button("Reset view    R").clicked() {
                    self.reset_view();
                    ui.close();
                }
                if ui.button("Start/stop spin    Space").clicked() {
                    self.toggle_spin();
                    ui.close();
                }
                let mut ortho = self.model.cam.base.projection == Projection::Orthographic;
                if ui.checkbox(&mut ortho, "Orthographic").changed() {
                    self.model.set_orthographic(ortho);
                }
            });
        });
    }

    pub(super) fn controls(&mut self, ui: &mut egui::Ui) {
        let before = self.model.settings();
        let mode = self.model.settings.mode;
        ui.heading(MODES[mode_index(mode)].1);
        let step = ui.add(
            egui::Slider::new(&mut self.model.settings.step, 0.1..=5.0)
                .step_by(0.1)
                .text("Ray step size"),
        );
        // The rail: the first slider_width points of the widget.
        self.step_rect = egui::Rect::from_min_size(
            step.rect.min,
            egui::vec2(ui.spacing().slider_width, step.rect.height()),
        );
        let (rlo, rhi) = self.model.mode_range(mode);
        let data = |v: f32| rlo + (rhi - rlo) * v / SLIDER_MAX;
        let i = mode_index(mode);
        let (mut a, mut b) = self.model.window_sliders[i];
        ui.horizontal(|ui| {
            ui.add(
                egui::Slider::new(&mut a, 0.0..=SLIDER_MAX)
                    .step_by(1.0)
                    .text("Min"),
            );
            ui.label(format!("= {:.5}", data(a)));
        });
        ui.horizontal(|ui| {
            ui.add(
                egui::Slider::new(&mut b, 0.0..=SLIDER_MAX)
                    .step_by(1.0)
                    .text("Max"),
            );
            ui.label(format!("= {:.5}", data(b)));
        });
        self.model.window_sliders[i] = (a, b);
        let (lo, hi) = (
            self.model.volume.value_range().0 as f32,
            self.model.volume.value_range().1 as f32,
        );
        if mode == Mode::Iso {
            ui.add(egui::Slider::new(&mut self.model.iso_value, lo..=hi.max(lo + 1e-6)).text("Isovalue"));
        }
        if mode == Mode::Composite {
            ui.add(
                egui::Slider::new(&mut self.model.settings.alpha_exponent, 0.1..=10.0)
                    .logarithmic(true)
                    .text("Alpha exponent"),
            );
            ui.checkbox(&mut self.model.settings.opacity_correction, "Opacity correction");
            ui.checkbox(&mut self.model.settings.shade, "Shading");
            // A bricked view's bands each have their own step, and the
            // segment table is built for one (`bricks::check_settings`).
            ui.add_enabled_ui(self.model.bricked.is_none(), |ui| {
                ui.checkbox(&mut self.model.settings.preintegrated, "Pre-integrated")
                    .on_hover_text("Look up each segment between two samples in a pre-integrated table: thin features of the transfer function show at coarse steps")
                    .on_disabled_hover_text("Not available for bricked volumes yet");
            });
        }
        if matches!(mode, Mode::Xray | Mode::Mip | Mode::Minip) {
            ui.checkbox(&mut self.model.colorize, "Colour by transfer function");
        }
        let mut jitter = self.model.settings.jitter.is_some();
        if ui.checkbox(&mut jitter, "Jitter").changed() {
            self.model.settings.jitter = jitter.then_some(1);
        }
        if (mode == Mode::Composite && self.model.settings.shade) || mode == Mode::Iso {
            ui.separator();
            ui.label("Phong");
            let p = &mut self.model.settings.phong;
            ui.add(egui::Slider::new(&mut p.ambient, 0.0..=1.0).text("Ambient"));
            ui.add(egui::Slider::new(&mut p.diffuse, 0.0..=1.0).text("Diffuse"));
            ui.add(egui::Slider::new(&mut p.specular, 0.0..=1.0).text("Specular"));
            ui.add(egui::Slider::new(&mut p.shininess, 1.0..=128.0).text("Shininess"));
        }
        ui.separator();
        ui.horizontal(|ui| {
            ui.label("Background");
            ui.color_edit_button_rgb(&mut self.model.settings.background);
        });
        if ui.button("Transfer function…").clicked() {
            self.show_tf = true;
        }
        ui.separator();
        self.clipping(ui);
        self.channels(ui);
        if !self.picker.markers().is_empty() {
            ui.separator();
            ui.horizontal(|ui| {
                ui.label(format!("{} markers", self.picker.markers().len()));
                if ui.button("Clear markers").clicked() {
                    self.picker.clear();
                }
            });
        }
        if self.model.settings() != before {
            self.model.touch();
        }
    }

    /// Several channels: each one shown or hidden, an intensity channel's
    /// window, a label volume's opacity and each label shown or hidden.
    fn channels(&mut self, ui: &mut egui::Ui) {
        let Some(ch) = self.model.channels.clone() else { return };
        ui.separator();
        ui.label("Channels");
        let mut changed = false;
        for i in 1..ch.count {
            let Some(c) = self.model.settings.channels.get_mut(i - 1) else { break };
            changed |= ui.checkbox(&mut c.visible, ch.names[i].as_str()).changed();
            if !c.visible {
                continue;
            }
            match ch.kinds[i] {
                voxray_core::channels::ChannelKind::Intensity => {
                    let (lo, hi, _) = ch.stats[i];
                    let (lo, hi) = (lo as f32, (hi as f32).max(lo as f32 + 1e-6));
                    let (mut a, mut b) = c.window.unwrap_or((lo, hi));
                    changed |= ui.add(egui::Slider::new(&mut a, lo..=hi).text(format!("{} min", ch.names[i]))).changed();
                    changed |= ui.add(egui::Slider::new(&mut b, lo..=hi).text(format!("{} max", ch.names[i]))).changed();
                    if a != c.window.map_or(lo, |w| w.0) || b != c.window.map_or(hi, |w| w.1) {
                        c.window = Some((a.min(b), b.max(a)));
                    }
                }
                voxray_core::channels::ChannelKind::Labels => {
                    changed |= ui
                        .add(egui::Slider::new(&mut c.label_opacity, 0.0..=1.0).text("Label opacity"))
                        .changed();
                    for &label in &ch.labels[i] {
                        let mut shown = !c.hidden_labels.contains(&label);
                        ui.horizontal(|ui| {
                            let [r, g, b] = voxray_core::channels::label_color(label).map(|v| (v * 255.0) as u8);
                            let (rect, _) = ui.allocate_exact_size(egui::vec2(12.0, 12.0), egui::Sense::hover());
                            ui.painter().rect_filled(rect, 2.0, egui::Color32::from_rgb(r, g, b));
                            if ui.checkbox(&mut shown, format!("Label {label}")).changed() {
                                changed = true;
                                if shown {
                                    c.hidden_labels.retain(|&l| l != label);
                                } else {
                                    c.hidden_labels.push(label);
                                }
                            }
                        });
                    }
                }
            }
        }
        if changed {
            self.model.touch();
        }
    }

    /// The clip plane and the crop box: on and off, and their places (the
    /// handles over the view drag the same values).
    fn clipping(&mut self, ui: &mut egui::Ui) {
        let mut cut = *self.model.cut();
        ui.label("Clipping");
        ui.checkbox(&mut cut.plane, "Clip plane");
        if cut.plane {
            let reach = 0.5 * self.model.volume.box_size().length();
            ui.add(egui::Slider::new(&mut cut.offset, -reach..=reach).text("Plane position"));
            ui.horizontal(|ui| {
                ui.label("Normal");
                for (label, n) in [
                    ("X", Vec3::new(1.0, 0.0, 0.0)),
                    ("Y", Vec3::new(0.0, 1.0, 0.0)),
                    ("Z", Vec3::new(0.0, 0.0, 1.0)),
                ] {
                    if ui.button(label).clicked() {
                        cut.normal = n;
                    }
                }
                // Cuts away the half nearer the eye: a look inside.
                if ui.button("View").clicked() {
                    cut.normal = -self.model.camera().forward;
                }
                if ui.button("Flip").clicked() {
                    cut.normal = -cut.normal;
                    cut.offset = -cut.offset;
                }
            });
        }
        ui.checkbox(&mut cut.crop, "Crop box");
        if cut.crop {
            let dims = self.model.bricked.unwrap_or(self.model.volume.dims);
            for (a, axis) in ["x", "y", "z"].iter().enumerate() {
                let last = (dims[a] - 1) as f32;
                let [mut lo, mut hi] = cut.crop_box[a];
                ui.add(egui::Slider::new(&mut lo, 0.0..=last).text(format!("Crop {axis} min")));
                ui.add(egui::Slider::new(&mut hi, 0.0..=last).text(format!("Crop {axis} max")));
                cut.crop_box[a] = [lo, hi];
            }
        }
        if cut.plane || cut.crop {
            // Iso and shaded composite light the cut with its normal
            // (`RenderSettings::cap`); bricked frames do not yet.
            ui.add_enabled_ui(self.model.bricked.is_none(), |ui| {
                ui.checkbox(&mut self.model.settings.cap, "Cap the cut")
                    .on_hover_text("Iso and shaded composite: light the cut face with its normal, so it looks solid")
                    .on_disabled_hover_text("Not available for bricked volumes yet");
            });
        }
        self.model.set_cut(cut);
    }

    pub(super) fn status(&self, ui: &mut egui::Ui) {
        ui.horizontal_wrapped(|ui| {
            let v = &self.model.volume;
            match self.model.bricked {
                Some([x, y, z]) => {
                    ui.label(format!("{} · {x}×{y}×{z} · bricked", v.name));
                }
                None => {
                    let [x, y, z] = v.dims;
                    let [sx, sy, sz] = v.spacing;
                    ui.label(format!("{} · {x}×{y}×{z} · spacing {sx}×{sy}×{sz}", v.name));
                }
            }
            ui.separator();
            let who = match (self.model.renderer, &self.gpu) {
                (RendererKind::Gpu, Some(g)) => format!("GPU: {}", g.describe()),
                _ if cfg!(target_arch = "wasm32") => match self.cpu.threads() {
                    1 => "CPU: 1 thread (WebAssembly)".to_string(),
                    n => format!("CPU: {n} web workers (WebAssembly)"),
                },
                _ => format!("CPU: {} threads", self.cpu.threads()),
            };
            ui.label(who);
            ui.separator();
            ui.label(format!("{:.1} ms per frame", self.frame_ms));
            if let Some(st) = self.gpu.as_ref().and_then(|g| g.bricked()) {
                if self.model.renderer == RendererKind::Gpu {
                    ui.separator();
                    let levels: Vec<String> =
                        st.bands.iter().map(|b| b.level.to_string()).collect();
                    ui.label(format!("level {}", levels.join("/")));
                    if st.pending > 0 {
                        ui.spinner();
                        ui.label(format!("{} bricks pending", st.pending));
                    } else {
                        ui.label(format!("{} bricks", st.resident));
                    }
                }
            }
            if let Some(l) = &self.loading {
                ui.separator();
                let (done, total) = l.progress();
                if total > 0 {
                    // The reader says how far it is: a real progress bar.
                    ui.add(
                        egui::ProgressBar::new((done as f32 / total as f32).clamp(0.0, 1.0))
                            .desired_width(120.0)
                            .show_percentage(),
                    );
                } else {
                    ui.spinner();
                }
                ui.label(format!(
                    "loading {} ({:.1} MB) … {:.1} s",
                    l.label,
                    l.bytes as f64 / 1e6,
                    l.started.elapsed().as_secs_f32()
                ));
            }
            if let Some((done, total)) = self.turntable_progress() {
                ui.separator();
                ui.add(
                    egui::ProgressBar::new(done as f32 / total as f32)
                        .desired_width(120.0)
                        .show_percentage(),
                );
                ui.label(format!("exporting turntable: frame {done} of {total}"));
            }
            if self.model.renderer == RendererKind::Cpu && self.cpu.busy() {
                ui.separator();
                ui.spinner();
                ui.label("rendering on the CPU…");
            }
            if let Some(e) = &self.error {
                ui.separator();
                ui.colored_label(egui::Color32::from_rgb(255, 110, 100), e);
            } else if let Some(m) = &self.message {
                ui.separator();
                ui.label(m);
            }
            if let Some(e) = &self.gpu_error {
                ui.separator();
                ui.colored_label(egui::Color32::from_rgb(255, 190, 90), e);
            }
        });
    }

}
