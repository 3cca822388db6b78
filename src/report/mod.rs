//! Writing outputs: atomically (completely or not at all), never over an input, with the
//! provenance (tool version, input hashes) that makes a run reproducible.

use sha2::{Digest, Sha256};

pub mod output;
pub mod plot;
pub mod tables;

pub use output::{
    Destination, Filler, OutputDir, check_distinct, guard_inputs, text_file, write_atomic,
    write_atomic_all,
};

/// The tool version written into every output.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Hex sha256 of a file's bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_known_value() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
