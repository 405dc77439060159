//! Comparing folders a test wrote: every file below a folder with its bytes,
//! and whether two folders hold the same files (two ways of writing one
//! OME-Zarr image, for example).

use std::collections::BTreeMap;
use std::path::Path;

/// Every file below `dir`, by path relative to it (`/`-separated on every
/// system), with its bytes.
pub fn files_under(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.expect("a folder entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).expect("below dir");
                let rel = rel
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy())
                    .collect::<Vec<_>>()
                    .join("/");
                let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                out.insert(rel, bytes);
            }
        }
    }
    out
}

/// Ok(the number of files) when `a` and `b` hold the same files with the
/// same bytes; else which file is missing or differs.
pub fn same_files(a: &Path, b: &Path) -> Result<usize, String> {
    let (fa, fb) = (files_under(a), files_under(b));
    for k in fa.keys().chain(fb.keys()) {
        match (fa.get(k), fb.get(k)) {
            (Some(x), Some(y)) if x == y => {}
            (Some(_), Some(_)) => {
                return Err(format!(
                    "{k} differs between {} and {}",
                    a.display(),
                    b.display()
                ))
            }
            (Some(_), None) => return Err(format!("{k} is in {} only", a.display())),
            _ => return Err(format!("{k} is in {} only", b.display())),
        }
    }
    Ok(fa.len())
}
