//! Reading the picture: the point under the pointer (`voxray_cpu::pick`:
//! the first sample past half opacity in composite, the maximum in MIP, the
//! surface in iso, …) with its voxel, world and patient position and value,
//! shown in the view's lower left corner; a click pins a marker there, drawn over the view
//! until the markers are cleared. The CPU picks for both renderers (one ray:
//! microseconds), from the same settings and camera as the frame.

use crate::model::ViewModel;
use egui::{Color32, Pos2, Stroke, Vec2};
use voxray_cpu::pick::Pick;

/// The picker: a CPU renderer of the volume shown (made at the first pick
/// of each volume), the pick under the pointer, and the pinned markers.
#[derive(Default)]
pub struct Picker {
    renderer: Option<(u64, voxray_cpu::CpuRenderer)>,
    hover: Option<Pick>,
    markers: Vec<Pick>,
}

impl Picker {
    /// The pick under the pointer at the last frame.
    pub fn hover(&self) -> Option<&Pick> {
        self.hover.as_ref()
    }
    /// The pinned markers, oldest first.
    pub fn markers(&self) -> &[Pick] {
        &self.markers
    }
    /// Removes every marker.
    pub fn clear(&mut self) {
        self.markers.clear();
    }

    /// What lies under `pos` (points) in the view `rect`.
    pub fn pick_at(&mut self, model: &ViewModel, rect: egui::Rect, pos: Pos2) -> Option<Pick> {
        if !rect.contains(pos) {
            return None;
        }
        let fresh = self.renderer.as_ref().is_none_or(|(g, _)| *g != model.generation);
        if fresh {
            self.renderer = voxray_cpu::CpuRenderer::new(model.volume.clone())
                .ok()
                .map(|r| (model.generation, r));
        }
        let (_, r) = self.renderer.as_ref()?;
        // The view in points: a pick does not depend on the pixel count.
        let (w, h) = (rect.width().round().max(1.0), rect.height().round().max(1.0));
        let p = pos - rect.min;
        // The settings as the CPU, which holds a bricked view's coarsest level, takes them.
        let settings = model.settings_for(crate::model::RendererKind::Cpu);
        r.pick(&settings, &model.camera(), p.x, p.y, w as u32, h as u32)
            .ok()
            .flatten()
    }

    /// Picks under the pointer as it hovers the view, and pins a marker
    /// where it clicks (a click, not a drag).
    pub fn interact(&mut self, model: &ViewModel, ui: &egui::Ui, resp: &egui::Response) {
        let rect = resp.rect;
        self.hover = match resp.hover_pos() {
            Some(p) if !ui.input(|i| i.pointer.any_down()) || resp.clicked() => {
                self.pick_at(model, rect, p)
            }
            // While a drag turns the view, the last pick stays.
            Some(_) => self.hover,
            None => None,
        };
        // The pick just made under the click (a click is a frame without a press held).
        if resp.clicked() {
            self.markers.extend(self.hover);
        }
    }

    /// Draws the markers (a numbered cross at each, where it is in front of
    /// the eye) and, in the view's lower left corner, what lies under the
    /// pointer (there rather than on the status line, whose height would
    /// change with it and move the view).
    pub fn paint(&self, model: &ViewModel, painter: &egui::Painter, rect: egui::Rect) {
        if let Some(p) = &self.hover {
            let text = describe(p);
            let font = egui::FontId::proportional(13.0);
            let galley = painter.layout_no_wrap(text, font, Color32::WHITE);
            let at = rect.left_bottom() + Vec2::new(8.0, -8.0 - galley.size().y);
            painter.rect_filled(
                egui::Rect::from_min_size(at, galley.size()).expand(4.0),
                3.0,
                Color32::from_black_alpha(170),
            );
            painter.galley(at, galley, Color32::WHITE);
        }
        if self.markers.is_empty() {
            return;
        }
        let cam = model.camera();
        let colour = Color32::from_rgb(255, 80, 200);
        for (i, m) in self.markers.iter().enumerate() {
            let Some((x, y)) = cam.project(m.position, rect.width(), rect.height()) else {
                continue;
            };
            let c = rect.min + Vec2::new(x, y);
            let s = 6.0;
            painter.line_segment([c - Vec2::new(s, 0.0), c + Vec2::new(s, 0.0)], Stroke::new(2.0, colour));
            painter.line_segment([c - Vec2::new(0.0, s), c + Vec2::new(0.0, s)], Stroke::new(2.0, colour));
            painter.text(
                c + Vec2::new(s + 2.0, -s - 2.0),
                egui::Align2::LEFT_BOTTOM,
                (i + 1).to_string(),
                egui::FontId::proportional(13.0),
                colour,
            );
        }
    }
}

/// A pick in words: voxel, world and patient position, value.
pub fn describe(p: &Pick) -> String {
    let [i, j, k] = p.voxel;
    let w = p.position;
    let mut s = format!(
        "voxel {i}, {j}, {k} · world {:.1}, {:.1}, {:.1}",
        w.x, w.y, w.z
    );
    if let Some([l, pp, sup]) = p.patient {
        s += &format!(" · LPS {l:.1}, {pp:.1}, {sup:.1}");
    }
    s += &format!(" · value {}", format_value(p.value));
    s
}

fn format_value(v: f32) -> String {
    if v.fract() == 0.0 && v.abs() < 1e7 {
        format!("{v:.0}")
    } else {
        format!("{v:.4}")
    }
}
