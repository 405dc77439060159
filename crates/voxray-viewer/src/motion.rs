//! Interaction with the view: the pointer turns (trackball), zooms and pans
//! the model's camera; a fast release leaves it spinning; the view counts as
//! moving while any of that goes on and for a moment after the last change
//! (frames are drawn smaller then).

use crate::model::ViewModel;
use crate::trackball::{self, Spin, SPIN_THRESHOLD};
use egui::PointerButton;
use std::time::Duration;
use voxray_core::Vec3;

/// How long after the last change the view counts as still moving.
pub const SETTLE: Duration = Duration::from_millis(250);

/// The pointer's drag in progress and the spin it left.
#[derive(Default)]
pub struct Motion {
    drag_last: Option<egui::Pos2>,
    /// Recent rotation steps of a drag: (time, world axis, degrees).
    drag_history: Vec<(f64, Vec3, f32)>,
    /// egui's clock at the previous `interact`: whether a drag's last step
    /// came in the frame just before its release.
    previous_interact: f64,
    pub(crate) spin: Option<Spin>,
}

impl Motion {
    /// Whether the view is moving: dragged, spinning, or changed within `SETTLE`.
    pub fn moving(&self, model: &ViewModel) -> bool {
        self.drag_last.is_some()
            || self.spin.is_some()
            || model.now - model.last_change < SETTLE.as_secs_f64()
    }

    /// Starts a spin about the screen's vertical axis, or stops one.
    pub fn toggle_spin(&mut self, model: &mut ViewModel) {
        self.spin = match self.spin {
            Some(_) => None,
            None => Some(Spin {
                axis: model.cam.base.up,
                speed: 45.0,
            }),
        };
        model.touch();
    }

    /// Turns, zooms and pans the model's camera from the pointer over the view.
    pub fn interact(&mut self, model: &mut ViewModel, ui: &egui::Ui, resp: &egui::Response) {
        let rect = resp.rect;
        let now = ui.input(|i| i.time);
        let shift = ui.input(|i| i.modifiers.shift);
        if resp.is_pointer_button_down_on() && ui.input(|i| i.pointer.any_pressed()) {
            // Any click stops a spin.
            self.spin = None;
        }
        let centre = model.centre();
        if let Some(pos) = resp.interact_pointer_pos() {
            let delta = resp.drag_delta();
            if resp.dragged_by(PointerButton::Primary) && !shift {
                let prev = self.drag_last.unwrap_or(pos - delta);
                let (w, h) = (rect.width(), rect.height());
                let a = trackball::sphere_point(prev.x - rect.left(), prev.y - rect.top(), w, h);
                let b = trackball::sphere_point(pos.x - rect.left(), pos.y - rect.top(), w, h);
                if let Some((axis, deg)) = trackball::arc(a, b) {
                    let world = model.cam.to_world(axis);
                    model.cam.turn(centre, world, deg);
                    self.drag_history.push((now, world, deg));
                    model.touch();
                }
                self.drag_last = Some(pos);
            } else if resp.dragged_by(PointerButton::Secondary) {
                if delta.y != 0.0 {
                    model.cam.zoom_by((-delta.y * 0.01).exp());
                    model.touch();
                }
                self.drag_last = Some(pos);
            } else if resp.dragged_by(PointerButton::Middle)
                || (resp.dragged_by(PointerButton::Primary) && shift)
            {
                if delta != egui::Vec2::ZERO {
                    model.cam.pan(centre, delta.x, delta.y, rect.height());
                    model.touch();
                }
                self.drag_last = Some(pos);
            }
        }
        if resp.drag_stopped() {
            self.release(now);
            model.touch();
        }
        if !resp.dragged() && self.drag_last.is_some() && !ui.input(|i| i.pointer.any_down()) {
            self.drag_last = None;
            self.drag_history.clear();
        }
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                model.cam.zoom_by((scroll * 0.0015).exp());
                model.touch();
            }
        }
        self.previous_interact = now;
        if let Some(s) = self.spin {
            let dt = ui.input(|i| i.stable_dt).min(0.1);
            model.cam.turn(centre, s.axis, s.speed * dt);
            model.touch();
            ui.ctx().request_repaint();
        }
    }

    /// A drag ends: a fast release leaves the volume spinning at the release
    /// speed: the pointer moved within the last 0.1 s, or (where frames come
    /// slower than that: the page's CPU renderer, a software GPU) in the
    /// frame just before, if that was at most 0.35 s ago.
    fn release(&mut self, now: f64) {
        let moved_last_frame = self
            .drag_history
            .last()
            .is_some_and(|(t, _, _)| *t == self.previous_interact && now - t <= 0.35);
        let since = match self.drag_history.last() {
            Some((t, _, _)) if moved_last_frame => t - 0.1,
            _ => now - 0.1,
        };
        let recent: Vec<_> = self
            .drag_history
            .iter()
            .filter(|(t, _, _)| *t >= since)
            .collect();
        if let (Some(first), Some(last)) = (recent.first(), recent.last()) {
            let span = (now - first.0).max(1.0 / 60.0) as f32;
            let deg: f32 = recent.iter().map(|(_, _, d)| d).sum();
            let speed = deg / span;
            if speed > SPIN_THRESHOLD {
                self.spin = Some(Spin {
                    axis: last.1,
                    speed,
                });
            }
        }
        self.drag_history.clear();
        self.drag_last = None;
    }
}
