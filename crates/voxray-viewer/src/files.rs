//! A small file chooser drawn with egui: a path field, the folder's entries,
//! and a button. Native dialogs would need a desktop portal or GTK at run
//! time; this one works wherever the window does (Xvfb, tests). A page uses
//! its file input and downloads instead (`crate::web`); only `Purpose` is used there.
#![cfg_attr(target_arch = "wasm32", allow(dead_code))]

use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Purpose {
    OpenVolume,
    SaveImage,
    LoadTransferFunction,
    SaveTransferFunction,
    /// A turntable: frames turning about the view's vertical axis (GIF, PNG sequence, MP4).
    SaveTurntable,
}

impl Purpose {
    fn title(self) -> &'static str {
        match self {
            Purpose::OpenVolume => "Open volume",
            Purpose::SaveImage => "Save image",
            Purpose::LoadTransferFunction => "Load transfer function",
            Purpose::SaveTransferFunction => "Save transfer function",
            Purpose::SaveTurntable => "Export turntable (.gif, .png frames or .mp4)",
        }
    }
    fn saves(self) -> bool {
        matches!(
            self,
            Purpose::SaveImage | Purpose::SaveTransferFunction | Purpose::SaveTurntable
        )
    }
    fn action(self) -> &'static str {
        if self.saves() {
            "Save"
        } else {
            "Open"
        }
    }
}

pub struct FileDialog {
    pub purpose: Purpose,
    dir: PathBuf,
    /// The path field: a name in `dir`, or a whole path.
    name: String,
    entries: Vec<(String, bool)>,
}

impl FileDialog {
    pub fn new(purpose: Purpose, start: &Path, name: &str) -> Self {
        let dir = if start.is_dir() {
            start.to_path_buf()
        } else {
            start
                .parent()
                .filter(|p| p.is_dir())
                .map(Path::to_path_buf)
                .unwrap_or_else(|| PathBuf::from("."))
        };
        let mut d = FileDialog {
            purpose,
            dir,
            name: name.to_string(),
            entries: Vec::new(),
        };
        d.list();
        d
    }

    fn list(&mut self) {
        self.entries.clear();
        if let Ok(rd) = std::fs::read_dir(&self.dir) {
            for e in rd.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if name.starts_with('.') {
                    continue;
                }
                let is_dir = e.file_type().map(|t| t.is_dir()).unwrap_or(false);
                self.entries.push((name, is_dir));
            }
        }
        // Folders first, then by name: a stable, predictable listing.
        self.entries
            .sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    }

    /// The chosen path once the user confirms; `open` goes false on cancel.
    pub fn show(&mut self, ctx: &egui::Context, open: &mut bool) -> Option<PathBuf> {
        let mut chosen = None;
        let mut keep = true;
        egui::Window::new(self.purpose.title())
            .collapsible(false)
            .default_size([420.0, 360.0])
            .show(ctx, |ui| {
                ui.label(self.dir.display().to_string());
                ui.horizontal(|ui| {
                    // Plain text: the default fonts have no arrow or folder glyphs.
                    if ui.button("Up").clicked() {
                        if let Some(p) = self.dir.parent() {
                            self.dir = p.to_path_buf();
                            self.list();
                        }
                    }
                    ui.add(
                        egui::TextEdit::singleline(&mut self.name)
                            .desired_width(260.0)
                            .hint_text("file name or path"),
                    );
                });
                egui::ScrollArea::vertical()
                    .max_height(240.0)
                    .show(ui, |ui| {
                        let mut go = None;
                        for (name, is_dir) in &self.entries {
                            let label = if *is_dir {
                                format!("{name}/")
                            } else {
                                name.clone()
                            };
                            let r = ui.selectable_label(!*is_dir && *name == self.name, label);
                            if r.clicked() {
                                if *is_dir {
                                    go = Some(self.dir.join(name));
                                } else {
                                    self.name = name.clone();
                                }
                            }
                            if r.double_clicked() && !*is_dir {
                                chosen = Some(self.dir.join(name));
                            }
                        }
                        if let Some(d) = go {
                            self.dir = d;
                            self.list();
                        }
                    });
                ui.horizontal(|ui| {
                    let ok = ui.button(self.purpose.action()).clicked()
                        || ui.input(|i| i.key_pressed(egui::Key::Enter));
                    if ok && !self.name.trim().is_empty() {
                        let p = PathBuf::from(self.name.trim());
                        chosen = Some(if p.is_absolute() { p } else { self.dir.join(p) });
                    }
                    if ui.button("Cancel").clicked() {
                        keep = false;
                    }
                });
            });
        if chosen.is_some() || !keep {
            *open = false;
        }
        chosen
    }
}
