//! The view itself: renders a frame when what it shows has changed (smaller
//! while it moves, the full-quality frame once it settles) and draws it.

use super::ViewerApp;
use crate::frames::FrameKey;
use crate::model::RendererKind;
use egui::Sense;
use std::time::Duration;

/// What a frame may take while the view moves (about 10 frames per second
/// with the UI's own time on top).
const MOVING_FRAME_MS: f32 = 70.0;

impl ViewerApp {
    /// Renders the view if what it shows has changed, and draws the frame.
    pub(super) fn view(&mut self, ui: &mut egui::Ui) -> [u32; 2] {
        let (resp, painter) = ui.allocate_painter(ui.available_size(), Sense::click_and_drag());
        resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Canvas, true, "Volume view"));
        // A press on a handle drags the cut; anywhere else it turns the view.
        if !self.cut_handles.interact(&mut self.model, ui, &resp) {
            self.motion.interact(&mut self.model, ui, &resp);
            self.picker.interact(&self.model, ui, &resp);
        }
        let rect = resp.rect;
        let ppp = ui.ctx().pixels_per_point();
        self.view_rect = rect;
        self.pixels_per_point = ppp;
        let full = [
            ((rect.width() * ppp).round() as u32).max(1),
            ((rect.height() * ppp).round() as u32).max(1),
        ];
        let moving = self.moving();
        // While the view moves: fewer pixels and a longer step keep it
        // interactive; the full-quality frame follows when it stops.
        let scale = if moving { self.interactive_scale } else { 1.0 };
        let size = full.map(|v| ((v as f32 * scale).round() as u32).max(1));
        let mut settings = self.model.settings();
        if moving {
            settings.step = (settings.step * 2.0).min(5.0);
        }
        let key = FrameKey {
            generation: self.model.generation,
            renderer: self.model.renderer,
            settings: settings.clone(),
            camera: self.model.camera(),
            size,
            full: !moving,
        };
        let camera = key.camera;
        match self.model.renderer {
            RendererKind::Gpu => {
                if self.shown.as_ref() != Some(&key) {
                    if let Some(g) = &mut self.gpu {
                        match g.render(&settings, &camera, size, key.full) {
                            Ok(ms) => {
                                // A bricked view with bricks still pending is
                                // drawn again; only the converged frame counts
                                // as the full-quality one.
                                let converged = g.bricked().is_none_or(|b| b.pending == 0);
                                // Natively the time is known now; in the
                                // browser it comes with the frame's completion.
                                match ms {
                                    Some(ms) => {
                                        self.frame_ms = ms;
                                        if key.full {
                                            if converged {
                                                self.count_full();
                                            }
                                        } else {
                                            self.adapt_scale(ms);
                                        }
                                    }
                                    // Come back to see the completion (`gpu_completions`).
                                    None => {
                                        ui.ctx().request_repaint_after(Duration::from_millis(5))
                                    }
                                }
                                self.frames += 1;
                                if !converged {
                                    // Bricks are still coming: the same view is drawn
                                    // again next frame, with more of them.
                                    ui.ctx().request_repaint();
                                } else {
                                    if key.full {
                                        self.painted_since_full = 0;
                                    }
                                    self.shown = Some(key);
                                }
                            }
                            Err(e) => {
                                self.error = Some(e.to_string());
                                self.shown = Some(key);
                            }
                        }
                    }
                }
                if let Some(id) = self.gpu.as_ref().and_then(|g| g.texture_id()) {
                    painter.image(
                        id,
                        rect,
                        egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                        egui::Color32::WHITE,
                    );
                }
            }
            RendererKind::Cpu => {
                if let Some(done) = self.cpu.poll() {
                    match done.result {
                        Ok(img) => {
                            let rgb = img.to_rgb8();
                            let ci = egui::ColorImage::from_rgb(
                                [img.width as usize, img.height as usize],
                                &rgb,
                            );
                            match &mut self.cpu_texture {
                                Some(t) => t.set(ci, egui::TextureOptions::LINEAR),
                                None => {
                                    self.cpu_texture = Some(ui.ctx().load_texture(
                                        "cpu frame",
                                        ci,
                                        egui::TextureOptions::LINEAR,
                                    ))
                                }
                            }
                            self.frame_ms = done.ms;
                            if done.key.full {
                                self.count_full();
                            } else {
                                self.adapt_scale(done.ms);
                            }
                            self.frames += 1;
                            if done.key.full {
                                self.painted_since_full = 0;
                            }
                            self.shown = Some(done.key);
                        }
                        Err(e) => self.error = Some(e.to_string()),
                    }
                }
                if self.shown.as_ref() != Some(&key) {
                    self.cpu.request(key, settings, camera, size);
                }
                if let Some(t) = &self.cpu_texture {
                    painter.image(
                        t.id(),
                        rect,
                        egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                        egui::Color32::WHITE,
                    );
                }
            }
        }
        self.cut_handles.paint(&self.model, &painter, rect);
        self.picker.paint(&self.model, &painter, rect);
        if moving {
            ui.ctx().request_repaint_after(Duration::from_millis(30));
        }
        full
    }

    /// A full-quality frame is finished.
    pub(super) fn count_full(&mut self) {
        self.full_frames += 1;
        if self.first_full_s.is_none() {
            self.first_full_s = Some(self.started.elapsed().as_secs_f64());
            #[cfg(target_arch = "wasm32")]
            crate::web::first_full_frame();
        }
    }

    /// In the browser: the GPU frames whose completion came since the last UI frame.
    #[cfg(target_arch = "wasm32")]
    pub(super) fn gpu_completions(&mut self, ctx: &egui::Context) {
        let Some(g) = &mut self.gpu else { return };
        let done = g.finished();
        let pending = g.pending();
        for (full, ms) in done {
            self.frame_ms = ms;
            if full {
                self.count_full();
            } else {
                self.adapt_scale(ms);
            }
        }
        if pending {
            ctx.request_repaint_after(Duration::from_millis(5));
        }
    }

    /// Cost goes with the pixel count: scale each axis by the square root of
    /// the time ratio, damped, within limits that keep the picture readable.
    pub(super) fn adapt_scale(&mut self, ms: f32) {
        if ms > 0.0 {
            let ideal = self.interactive_scale * (MOVING_FRAME_MS / ms).sqrt();
            self.interactive_scale = (0.5 * (self.interactive_scale + ideal)).clamp(0.15, 0.75);
        }
    }

}
