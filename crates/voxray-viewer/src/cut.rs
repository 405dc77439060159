//! The cut's handles over the view. The clip plane shows as its outline
//! where it crosses the box, with a round handle at its centre that drags it
//! along its normal and a knob at the end of its normal that turns it; the
//! crop box shows as its edges, with a square handle on each face that drags
//! that face. Positions come from the camera's projection (`Camera::project`),
//! so the handles sit on the picture whatever the view.

use crate::model::{Cut, ViewModel};
use egui::{Color32, Pos2, Stroke, Vec2};
use voxray_core::Vec3;

/// What a handle moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Handle {
    /// The plane, along its normal.
    Plane,
    /// The plane's normal (the knob).
    Turn,
    /// A crop face: axis 0–2, side 0 (low) or 1 (high).
    Face(usize, usize),
}

impl Handle {
    /// The handle's name (tests find handles by it).
    pub fn name(self) -> &'static str {
        match self {
            Handle::Plane => "clip plane",
            Handle::Turn => "clip plane normal",
            Handle::Face(0, 0) => "crop x min",
            Handle::Face(0, _) => "crop x max",
            Handle::Face(1, 0) => "crop y min",
            Handle::Face(1, _) => "crop y max",
            Handle::Face(_, 0) => "crop z min",
            Handle::Face(_, _) => "crop z max",
        }
    }
}

/// How near (points) the pointer must be to take a handle.
const GRAB: f32 = 10.0;

/// The handle being dragged, and where the handles were at the last frame.
#[derive(Default)]
pub struct CutHandles {
    active: Option<Handle>,
    hovered: Option<Handle>,
    shown: Vec<(Handle, Pos2)>,
}

/// The box the cut lives in: the volume's (world), and the crop box's.
fn crop_world(model: &ViewModel) -> (Vec3, Vec3) {
    let size = model.volume.box_size();
    let dims = model.bricked.unwrap_or(model.volume.dims);
    if !model.cut.crop {
        return (Vec3::ZERO, size);
    }
    // Level 0's spacing: the box over its voxel indices.
    let sp = [0, 1, 2].map(|a| size.get(a) / (dims[a] - 1).max(1) as f32);
    let b = model.cut.crop_box;
    (
        Vec3::new(b[0][0] * sp[0], b[1][0] * sp[1], b[2][0] * sp[2]),
        Vec3::new(b[0][1] * sp[0], b[1][1] * sp[1], b[2][1] * sp[2]),
    )
}

/// Corner `i` (bits: x, y, z high) of the box [lo, hi].
fn corner(lo: Vec3, hi: Vec3, i: usize) -> Vec3 {
    Vec3::new(
        if i & 1 == 0 { lo.x } else { hi.x },
        if i & 2 == 0 { lo.y } else { hi.y },
        if i & 4 == 0 { lo.z } else { hi.z },
    )
}

/// A point on the plane nearest the box centre, and the knob's place.
fn plane_points(model: &ViewModel) -> (Vec3, Vec3) {
    let c = model.centre();
    let n = model.cut.normal;
    let p0 = c + n * model.cut.offset;
    (p0, p0 + n * (0.3 * model.volume.box_size().length()))
}

/// Where the plane crosses the box's edges, in order around the plane.
fn plane_outline(model: &ViewModel, lo: Vec3, hi: Vec3) -> Vec<Vec3> {
    let n = model.cut.normal;
    let d = model.cut.plane_of(model.centre())[3];
    let corner = |i: usize| corner(lo, hi, i);
    let mut pts = Vec::new();
    for a in 0..8usize {
        for bit in [1usize, 2, 4] {
            let b = a | bit;
            if b == a {
                continue;
            }
            let (pa, pb) = (corner(a), corner(b));
            let (fa, fb) = (n.dot(pa) - d, n.dot(pb) - d);
            if (fa < 0.0) != (fb < 0.0) {
                pts.push(pa + (pb - pa) * (fa / (fa - fb)));
            }
        }
    }
    if pts.len() < 3 {
        return Vec::new();
    }
    let mid = pts.iter().fold(Vec3::ZERO, |s, p| s + *p) / pts.len() as f32;
    let u = (pts[0] - mid).normalize();
    let w = n.cross(u);
    pts.sort_by(|p, q| {
        let ang = |v: Vec3| (v - mid).dot(w).atan2((v - mid).dot(u));
        ang(*p).total_cmp(&ang(*q))
    });
    pts
}

impl CutHandles {
    /// Where each handle is now, in points (those in front of the eye).
    pub fn positions(&self, model: &ViewModel, rect: egui::Rect) -> Vec<(Handle, Pos2)> {
        let cam = model.camera();
        let at = |p: Vec3| {
            cam.project(p, rect.width(), rect.height())
                .map(|(x, y)| rect.min + Vec2::new(x, y))
        };
        let mut out = Vec::new();
        if model.cut.plane {
            let (p0, knob) = plane_points(model);
            out.extend(at(p0).map(|p| (Handle::Plane, p)));
            out.extend(at(knob).map(|p| (Handle::Turn, p)));
        }
        if model.cut.crop {
            let (lo, hi) = crop_world(model);
            let mid = (lo + hi) * 0.5;
            for a in 0..3 {
                for side in 0..2 {
                    let mut f = mid.to_array();
                    f[a] = if side == 0 { lo.get(a) } else { hi.get(a) };
                    out.extend(at(Vec3::from_array(f)).map(|p| (Handle::Face(a, side), p)));
                }
            }
        }
        out
    }

    /// Where the handles were at the last frame, by name.
    pub fn shown(&self) -> Vec<(&'static str, Pos2)> {
        self.shown.iter().map(|(h, p)| (h.name(), *p)).collect()
    }

    /// Takes, drags and lets go of a handle. True while a handle has the
    /// pointer (the trackball must not turn the view then).
    pub fn interact(&mut self, model: &mut ViewModel, ui: &egui::Ui, resp: &egui::Response) -> bool {
        let rect = resp.rect;
        let handles = self.positions(model, rect);
        let pointer = ui.input(|i| i.pointer.hover_pos());
        let nearest = |p: Pos2| {
            handles
                .iter()
                .map(|(h, q)| (*h, q.distance(p)))
                .filter(|(_, d)| *d <= GRAB)
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(h, _)| h)
        };
        self.hovered = pointer.filter(|p| rect.contains(*p)).and_then(nearest);
        if resp.drag_started_by(egui::PointerButton::Primary) {
            let from = ui.input(|i| i.pointer.press_origin()).or(pointer);
            self.active = from.and_then(nearest);
        }
        let Some(h) = self.active else {
            return false;
        };
        if resp.drag_stopped() || !ui.input(|i| i.pointer.primary_down()) {
            self.active = None;
            return true;
        }
        let delta = resp.drag_delta();
        if delta != Vec2::ZERO {
            let cam = model.camera();
            let at = |p: Vec3| {
                cam.project(p, rect.width(), rect.height())
                    .map(|(x, y)| Vec2::new(x, y))
            };
            // World units moved along `dir` from `p` when the pointer moves by
            // `delta`: its part along the direction's picture on screen.
            let along = |p: Vec3, dir: Vec3, len: f32| -> f32 {
                match (at(p), at(p + dir * len)) {
                    (Some(a), Some(b)) if (b - a).length() > 2.0 => {
                        let v = b - a;
                        delta.dot(v) / v.length_sq() * len
                    }
                    // Seen end on: up the screen moves it forward.
                    _ => -delta.y * len / rect.height().max(1.0),
                }
            };
            let mut cut: Cut = model.cut;
            let len = 0.25 * model.volume.box_size().length();
            match h {
                Handle::Plane => {
                    let (p0, _) = plane_points(model);
                    cut.offset += along(p0, cut.normal, len);
                }
                Handle::Turn => {
                    // The knob follows the pointer across the screen (at its own
                    // depth) and the normal points from the plane's centre to it.
                    let (p0, knob) = plane_points(model);
                    let mut per_point = 2.0 * cam.half_height / rect.height().max(1.0);
                    if cam.projection == voxray_core::Projection::Perspective {
                        per_point *= (knob - cam.eye).dot(cam.forward).max(1e-3);
                    }
                    let moved = knob + (cam.right * delta.x - cam.up * delta.y) * per_point;
                    cut.normal = (moved - p0).normalize();
                }
                Handle::Face(a, side) => {
                    let (lo, hi) = crop_world(model);
                    let mut f = ((lo + hi) * 0.5).to_array();
                    f[a] = if side == 0 { lo.get(a) } else { hi.get(a) };
                    let mut e = [0.0f32; 3];
                    e[a] = 1.0;
                    let world = along(Vec3::from_array(f), Vec3::from_array(e), len);
                    let dims = model.bricked.unwrap_or(model.volume.dims);
                    let spacing = model.volume.box_size().get(a) / (dims[a] - 1).max(1) as f32;
                    cut.crop_box[a][side] += world / spacing;
                }
            }
            model.set_cut(cut);
        }
        true
    }

    /// Draws the plane's outline, the crop box's edges and the handles.
    pub fn paint(&mut self, model: &ViewModel, painter: &egui::Painter, rect: egui::Rect) {
        self.shown = self.positions(model, rect);
        if self.shown.is_empty() {
            return;
        }
        let cam = model.camera();
        let at = |p: Vec3| {
            cam.project(p, rect.width(), rect.height())
                .map(|(x, y)| rect.min + Vec2::new(x, y))
        };
        let (lo, hi) = crop_world(model);
        let crop_colour = Color32::from_rgb(90, 200, 255);
        let plane_colour = Color32::from_rgb(255, 210, 80);
        if model.cut.crop {
            let corner = |i: usize| corner(lo, hi, i);
            for a in 0..8usize {
                for bit in [1usize, 2, 4] {
                    if a & bit == 0 {
                        if let (Some(p), Some(q)) = (at(corner(a)), at(corner(a | bit))) {
                            painter.line_segment([p, q], Stroke::new(1.0, crop_colour));
                        }
                    }
                }
            }
        }
        if model.cut.plane {
            let outline: Vec<Pos2> = plane_outline(model, lo, hi).into_iter().filter_map(at).collect();
            if outline.len() >= 3 {
                painter.add(egui::Shape::closed_line(outline, Stroke::new(1.5, plane_colour)));
            }
            let (p0, knob) = plane_points(model);
            if let (Some(a), Some(b)) = (at(p0), at(knob)) {
                painter.line_segment([a, b], Stroke::new(1.5, plane_colour));
            }
        }
        for (h, p) in &self.shown {
            let hot = Some(*h) == self.active || Some(*h) == self.hovered;
            let r = if hot { 7.0 } else { 5.0 };
            match h {
                Handle::Plane => {
                    painter.circle(*p, r, plane_colour, Stroke::new(1.0, Color32::BLACK));
                }
                Handle::Turn => {
                    painter.circle(*p, r, Color32::WHITE, Stroke::new(2.0, plane_colour));
                }
                Handle::Face(..) => {
                    painter.rect(
                        egui::Rect::from_center_size(*p, Vec2::splat(2.0 * r)),
                        1.0,
                        crop_colour,
                        Stroke::new(1.0, Color32::BLACK),
                        egui::StrokeKind::Middle,
                    );
                }
            }
        }
    }
}
