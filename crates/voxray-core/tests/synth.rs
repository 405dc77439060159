//! The benchmark volume is byte for byte the one the peers render.

use sha2::{Digest, Sha256};

#[test]
fn marschner_lobb_matches_volgen_py() {
    // SHA-256 of `volgen.marschner_lobb(n).tobytes()` computed with numpy.
    for (n, expected) in [
        (
            41,
            "74e30138785d6f553a25b920d7b941437e6f2391de83b77cf7c0019ca4f4f91f",
        ),
        (
            64,
            "844b5dfe8253523fe0ba32c590cd4c203f0a9a3aa0ac8755bb82ff01d8695995",
        ),
        (
            256,
            "6ac41283e567b7b798015ab5a14454a13ba965bfc8f954e00c0787b548b9aa66",
        ),
    ] {
        let v = voxray_core::synth::marschner_lobb(n).unwrap();
        let hash = Sha256::digest(v.data.to_le_bytes());
        let hex: String = hash.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hex, expected, "Marschner–Lobb {n}³ differs from volgen.py");
    }
}
