//! stub
use super::{Progress, ReadOptions};
use crate::error::{Error, Result};
use crate::volume::Volume;
use std::path::Path;
pub fn read(path: &Path, _o: &ReadOptions, _p: Progress) -> Result<Volume> {
    Err(Error::file(path, "todo"))
}
