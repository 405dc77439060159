//! What the page's tests (and anyone scripting the viewer) read of its state.

use super::ViewerApp;
use crate::model::{mode_index, RendererKind};

impl ViewerApp {
    /// What the page's tests read (`window.voxray_state()` in the browser):
    /// the settings, the frames, the messages and where the view is.
    pub fn state_json(&self) -> serde_json::Value {
        let s = self.model.settings();
        let cam = self.model.camera();
        let v = &self.model.volume;
        let r = self.view_rect;
        let handles: serde_json::Map<_, _> = self
            .cut_handles
            .shown()
            .iter()
            .map(|(n, p)| (n.to_string(), serde_json::json!([p.x, p.y])))
            .collect();
        let mut state = serde_json::json!({
            "mode": s.mode.name(),
            "mode_index": mode_index(s.mode),
            "step": s.step,
            "interpolation": s.interpolation.name(),
            "window": s.window.map(|(a, b)| [a, b]),
            "iso_value": s.iso_value,
            "shade": s.shade,
            "preintegrated": s.preintegrated,
            "cap": s.cap,
            "transfer_function": self.model.tf.name,
            "renderer": match self.model.renderer { RendererKind::Gpu => "gpu", RendererKind::Cpu => "cpu" },
            "gpu": self.gpu.as_ref().map(|g| g.describe()),
            "gpu_filter": self.gpu.as_ref().map(|g| {
                let c = g.context();
                if c.hw_filter { "texture unit" } else { "shader" }
            }),
            "gpu_texture_blocks": self.gpu.as_ref().map(|g| g.context().texture_blocks),
            "gpu_ready": self.gpu.as_ref().is_some_and(|g| g.ready()),
            "cpu_threads": self.cpu.threads(),
            "gpu_error": self.gpu_error,
            "volume": { "name": v.name, "dims": v.dims, "spacing": v.spacing },
            "frames": self.frames,
            "full_frames": self.full_frames,
            "shown_full": self.shown.as_ref().is_some_and(|k| k.full),
            // The last frame's pixels: smaller than the view's while it moves.
            "shown_size": self.shown.as_ref().map(|k| k.size),
            "interactive_scale": self.interactive_scale,
            "first_full_s": self.first_full_s,
            "frame_ms": self.frame_ms,
            "moving": self.moving(),
            "bricks_pending": self.bricks().map(|b| b.1),
            "spinning": self.motion.spin.is_some(),
            "loading": self.loading.as_ref().map(|l| l.label.clone()),
            "error": self.error,
            "message": self.message,
            "tf_editor": self.show_tf,
            "camera": {
                "eye": [cam.eye.x, cam.eye.y, cam.eye.z],
                "forward": [cam.forward.x, cam.forward.y, cam.forward.z],
                "up": [cam.up.x, cam.up.y, cam.up.z],
                "half_height": cam.half_height,
            },
            "view": {
                "x": r.left(), "y": r.top(), "width": r.width(), "height": r.height(),
                "pixels_per_point": self.pixels_per_point,
            },
            "step_slider": {
                "x": self.step_rect.left(), "y": self.step_rect.top(),
                "width": self.step_rect.width(), "height": self.step_rect.height(),
            },
            "widgets": self.widget_rects.iter().map(|(k, r)| {
                (k.to_string(), serde_json::json!({
                    "x": r.left(), "y": r.top(), "width": r.width(), "height": r.height(),
                }))
            }).collect::<serde_json::Map<_, _>>(),
        });
        // Apart: one json! with them all passes the macro's recursion limit.
        state["clip_planes"] = serde_json::json!(s.clip_planes);
        state["crop"] = serde_json::json!(s.crop);
        state["cut_handles"] = serde_json::Value::Object(handles);
        let pick = |p: &voxray_cpu::pick::Pick| {
            serde_json::json!({
                "voxel": p.voxel,
                "position": [p.position.x, p.position.y, p.position.z],
                "value": p.value,
                "patient": p.patient,
            })
        };
        state["pick"] = self.picker.hover().map(pick).into();
        state["markers"] = self.picker.markers().iter().map(pick).collect();
        state
    }

}
