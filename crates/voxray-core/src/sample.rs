//! The bundled sample volume: the lobster (CT of a lobster in resin,
//! 301×324×56 uint8, spacing 1×1×1.4). Courtesy of the VolVis distribution of
//! SUNY Stony Brook, NY, USA (http://www.volvis.org); see data/README.md.

use crate::volume::Volume;
use std::path::Path;

const LOBSTER_NRRD: &[u8] = include_bytes!("../data/lobster.nrrd");

/// The credit to print wherever an image of the sample is published.
pub const LOBSTER_CREDIT: &str =
    "Lobster: VolVis distribution of SUNY Stony Brook, NY, USA (http://www.volvis.org)";

/// The bundled lobster (301×324×56 uint8), read from the NRRD built into the crate.
pub fn lobster() -> Volume {
    crate::formats::nrrd::from_bytes(Path::new("lobster.nrrd"), LOBSTER_NRRD.to_vec())
        .expect("the bundled lobster is a valid NRRD")
}
