//! The transfer-function editor: the volume's histogram under the opacity
//! curve, and a colour bar with its points, over the value axis of the
//! current window (the points' positions are fractions of that window, as
//! in `voxray_core::tf`). Click adds a point, drag moves it, right-click
//! deletes it; a colour picker sets the selected colour point.

use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2};
use voxray_core::tf::{ColorPoint, OpacityPoint, TransferFunction};

/// Counts of the volume's values over its value range.
#[derive(Clone, Debug, Default)]
pub struct Histogram {
    /// Counts of equal bins over `range` (256 in `of`).
    pub counts: Vec<u64>,
    /// The volume's value range (min, max), in data units.
    pub range: (f32, f32),
}

impl Histogram {
    /// The histogram of `volume`: 256 bins over its value range.
    pub fn of(volume: &voxray_core::Volume) -> Self {
        Histogram {
            counts: volume.histogram(256),
            range: (volume.value_range().0 as f32, volume.value_range().1 as f32),
        }
    }
    /// Count of the bin holding value `v` (0 outside the range).
    fn at(&self, v: f32) -> u64 {
        let (lo, hi) = self.range;
        let n = self.counts.len();
        if n == 0 || !(v >= lo && v <= hi) {
            return 0;
        }
        let i = if hi > lo {
            (((v - lo) / (hi - lo)) * n as f32) as usize
        } else {
            0
        };
        self.counts[i.min(n - 1)]
    }
}

/// What the editor asks of the app.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Request {
    /// Load a transfer function (ParaView colour-map JSON).
    Load,
    /// Save the transfer function as ParaView JSON, over the current window.
    Save,
}

/// What the editor keeps between frames: the histogram's scale, the selection, a drag.
pub struct EditorState {
    /// Draw the histogram's counts on a log scale (the default: scans are mostly
    /// background, which flattens a linear one).
    pub log_scale: bool,
    /// Index of the selected colour point.
    pub selected_color: Option<usize>,
    dragging: Option<Handle>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Handle {
    Opacity(usize),
    Color(usize),
}

impl Default for EditorState {
    fn default() -> Self {
        // Log counts: scans are mostly background, which flattens a linear histogram.
        EditorState {
            log_scale: true,
            selected_color: None,
            dragging: None,
        }
    }
}

const HANDLE_RADIUS: f32 = 6.0;
/// Curve height and colour-bar height, in points.
const CURVE_HEIGHT: f32 = 160.0;
const BAR_HEIGHT: f32 = 22.0;

/// Draws the editor; returns true when `tf` changed, and a load/save request.
pub fn editor(
    ui: &mut egui::Ui,
    tf: &mut TransferFunction,
    hist: &Histogram,
    window: (f32, f32),
    state: &mut EditorState,
) -> (bool, Option<Request>) {
    let mut changed = false;
    let mut request = None;
    ui.horizontal(|ui| {
        egui::ComboBox::from_label("Preset")
            .selected_text(tf.name.clone())
            .show_ui(ui, |ui| {
                for name in voxray_core::tf::preset_names() {
                    if ui.selectable_label(tf.name == name, name).clicked() {
                        if let Some(p) = voxray_core::tf::preset(name) {
                            *tf = p;
                            state.selected_color = None;
                            changed = true;
                        }
                    }
                }
            });
        ui.checkbox(&mut state.log_scale, "Log scale");
        if ui.button("Load…").clicked() {
            request = Some(Request::Load);
        }
        if ui.button("Save…").clicked() {
            request = Some(Request::Save);
        }
    });
    let width = ui.available_width().max(200.0);
    // The opacity curve over the histogram.
    let (resp, painter) =
        ui.allocate_painter(Vec2::new(width, CURVE_HEIGHT), Sense::click_and_drag());
    let resp = resp.on_hover_text("click: add a point · drag: move · right-click: delete");
    resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Canvas, true, "Opacity curve"));
    let rect = resp.rect;
    let to_screen = |x: f32, a: f32| {
        Pos2::new(
            rect.left() + x.clamp(0.0, 1.0) * rect.width(),
            rect.bottom() - a.clamp(0.0, 1.0) * rect.height(),
        )
    };
    let from_screen = |p: Pos2| {
        (
            ((p.x - rect.left()) / rect.width()).clamp(0.0, 1.0),
            ((rect.bottom() - p.y) / rect.height()).clamp(0.0, 1.0),
        )
    };
    painter.rect_filled(rect, 2.0, ui.visuals().extreme_bg_color);
    draw_histogram(&painter, rect, hist, window, state.log_scale);
    // The curve as the renderer sees it: sampled from the table's rule.
    let curve: Vec<Pos2> = (0..=128)
        .map(|i| {
            let t = i as f32 / 128.0;
            to_screen(t, tf.opacity_at(t))
        })
        .collect();
    painter.add(egui::Shape::line(
        curve,
        Stroke::new(2.0, Color32::from_rgb(240, 240, 240)),
    ));
    for (i, p) in tf.opacity.iter().enumerate() {
        let c = to_screen(p.x, p.alpha);
        let hot = state.dragging == Some(Handle::Opacity(i));
        painter.circle(
            c,
            HANDLE_RADIUS,
            if hot { Color32::YELLOW } else { Color32::WHITE },
            Stroke::new(1.0, Color32::BLACK),
        );
    }
    let hit_opacity = |pos: Pos2, tf: &TransferFunction| {
        tf.opacity
            .iter()
            .position(|p| to_screen(p.x, p.alpha).distance(pos) <= HANDLE_RADIUS + 2.0)
    };
    // A drag starts once the pointer has moved a little: hit-test where it was pressed.
    let press = ui.input(|i| i.pointer.press_origin());
    if let Some(pos) = press {
        if resp.drag_started_by(egui::PointerButton::Primary) {
            state.dragging = hit_opacity(pos, tf).map(Handle::Opacity);
        }
    }
    if resp.dragged_by(egui::PointerButton::Primary) {
        if let (Some(Handle::Opacity(i)), Some(pos)) = (state.dragging, resp.interact_pointer_pos())
        {
            if i < tf.opacity.len() {
                let (x, a) = from_screen(pos);
                tf.opacity[i].x = x;
                tf.opacity[i].alpha = a;
                changed = true;
            }
        }
    }
    if resp.drag_stopped() {
        if matches!(state.dragging, Some(Handle::Opacity(_))) {
            tf.sort();
        }
        state.dragging = None;
    }
    if resp.clicked() {
        if let Some(pos) = resp.interact_pointer_pos() {
            if hit_opacity(pos, tf).is_none() {
                let (x, a) = from_screen(pos);
                tf.opacity.push(OpacityPoint::new(x, a));
                tf.sort();
                changed = true;
            }
        }
    }
    if resp.secondary_clicked() {
        if let Some(pos) = resp.interact_pointer_pos() {
            if let Some(i) = hit_opacity(pos, tf) {
                tf.opacity.remove(i);
                changed = true;
            }
        }
    }

    // The colour bar with its points.
    let (bresp, bpainter) =
        ui.allocate_painter(Vec2::new(width, BAR_HEIGHT), Sense::click_and_drag());
    let bresp = bresp.on_hover_text("click: add a colour point · drag: move · right-click: delete");
    bresp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Canvas, true, "Colour bar"));
    let bar = bresp.rect;
    let n = 64;
    for i in 0..n {
        let (t0, t1) = (i as f32 / n as f32, (i + 1) as f32 / n as f32);
        let c = tf.color_at((t0 + t1) * 0.5);
        let r = Rect::from_min_max(
            Pos2::new(bar.left() + t0 * bar.width(), bar.top()),
            Pos2::new(bar.left() + t1 * bar.width() + 0.5, bar.bottom()),
        );
        bpainter.rect_filled(r, 0.0, rgb(c));
    }
    let cx = |x: f32| bar.left() + x.clamp(0.0, 1.0) * bar.width();
    for (i, p) in tf.colors.iter().enumerate() {
        let c = Pos2::new(cx(p.x), bar.center().y);
        let sel = state.selected_color == Some(i);
        bpainter.circle(
            c,
            HANDLE_RADIUS,
            rgb(p.rgb),
            Stroke::new(
                if sel { 3.0 } else { 1.5 },
                if sel { Color32::YELLOW } else { Color32::WHITE },
            ),
        );
    }
    let hit_color = |pos: Pos2, tf: &TransferFunction| {
        tf.colors
            .iter()
            .position(|p| (cx(p.x) - pos.x).abs() <= HANDLE_RADIUS + 2.0)
    };
    if let Some(pos) = press {
        if bresp.drag_started_by(egui::PointerButton::Primary) {
            state.dragging = hit_color(pos, tf).map(Handle::Color);
            if let Some(Handle::Color(i)) = state.dragging {
                state.selected_color = Some(i);
            }
        }
    }
    if bresp.dragged_by(egui::PointerButton::Primary) {
        if let (Some(Handle::Color(i)), Some(pos)) = (state.dragging, bresp.interact_pointer_pos())
        {
            if i < tf.colors.len() {
                tf.colors[i].x = ((pos.x - bar.left()) / bar.width()).clamp(0.0, 1.0);
                changed = true;
            }
        }
    }
    if bresp.drag_stopped() {
        if let Some(Handle::Color(i)) = state.dragging {
            // Keep the selection on the moved point through the sort.
            let moved = tf.colors[i.min(tf.colors.len() - 1)];
            tf.sort();
            state.selected_color = tf.colors.iter().position(|c| *c == moved);
        }
        state.dragging = None;
    }
    if bresp.clicked() {
        if let Some(pos) = bresp.interact_pointer_pos() {
            match hit_color(pos, tf) {
                Some(i) => state.selected_color = Some(i),
                None => {
                    let x = ((pos.x - bar.left()) / bar.width()).clamp(0.0, 1.0);
                    let p = ColorPoint {
                        x,
                        rgb: tf.color_at(x),
                    };
                    tf.colors.push(p);
                    tf.sort();
                    state.selected_color = tf.colors.iter().position(|c| *c == p);
                    changed = true;
                }
            }
        }
    }
    if bresp.secondary_clicked() {
        if let Some(pos) = bresp.interact_pointer_pos() {
            if let Some(i) = hit_color(pos, tf) {
                tf.colors.remove(i);
                state.selected_color = None;
                changed = true;
            }
        }
    }
    // Value axis labels in data units.
    ui.horizontal(|ui| {
        ui.label(format!("{:.4}", window.0));
        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
            ui.label(format!("{:.4}", window.1));
        });
    });
    ui.horizontal(|ui| match state.selected_color {
        Some(i) if i < tf.colors.len() => {
            let v = window.0 + tf.colors[i].x * (window.1 - window.0);
            ui.label(format!("Colour point at {v:.4}:"));
            if ui.color_edit_button_rgb(&mut tf.colors[i].rgb).changed() {
                changed = true;
            }
        }
        _ => {
            ui.label("Click a colour point to set its colour.");
        }
    });
    ui.label(format!(
        "{} opacity points, {} colour points",
        tf.opacity.len(),
        tf.colors.len()
    ));
    if changed {
        tf.name = if tf.name.ends_with(" (edited)") {
            tf.name.clone()
        } else {
            format!("{} (edited)", tf.name)
        };
    }
    (changed, request)
}

fn rgb(c: [f32; 3]) -> Color32 {
    let b = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    Color32::from_rgb(b(c[0]), b(c[1]), b(c[2]))
}

fn draw_histogram(
    painter: &egui::Painter,
    rect: Rect,
    hist: &Histogram,
    window: (f32, f32),
    log: bool,
) {
    let cols = (rect.width() / 2.0).max(1.0) as usize;
    let vals: Vec<u64> = (0..cols)
        .map(|i| {
            let t = (i as f32 + 0.5) / cols as f32;
            hist.at(window.0 + t * (window.1 - window.0))
        })
        .collect();
    let scale = |c: u64| {
        if log {
            ((c as f64) + 1.0).ln()
        } else {
            c as f64
        }
    };
    let max = vals.iter().map(|&c| scale(c)).fold(0.0, f64::max);
    if max <= 0.0 {
        return;
    }
    let colour = Color32::from_rgba_unmultiplied(120, 140, 170, 110);
    for (i, &c) in vals.iter().enumerate() {
        let h = (scale(c) / max) as f32 * rect.height();
        let x0 = rect.left() + i as f32 * rect.width() / cols as f32;
        let x1 = rect.left() + (i + 1) as f32 * rect.width() / cols as f32;
        painter.rect_filled(
            Rect::from_min_max(
                Pos2::new(x0, rect.bottom() - h),
                Pos2::new(x1, rect.bottom()),
            ),
            0.0,
            colour,
        );
    }
}
