//! Writing outputs: atomically (completely or not at all), never over an input, with the
//! provenance (tool version, input hashes) that makes a run reproducible.

pub(crate) mod analysis;
pub(crate) mod control_plots;
pub mod html;
pub(crate) mod plot;
pub(crate) mod provenance;
pub mod raster;
pub(crate) mod tables;

pub use analysis::{Display, OUTPUTS as ANALYSIS_OUTPUTS, PNG_OUTPUTS, folder_names};
pub use plot::AccelUnit;
pub(crate) use provenance::{gravity_input, gravity_json};
pub use tables::ACCEL_HEADER;

pub use crate::output::{
    Destination, Filler, OutputDir, check_distinct, guard_inputs, sha256_hex, text_file,
    write_atomic, write_atomic_all,
};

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
