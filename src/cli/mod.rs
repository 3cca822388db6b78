//! The command-line arguments of the subcommands that other front ends share (`analyze`,
//! `fit`, `curvature`, `simulate`, `screen`, and how to read an input), with the parsers that
//! refuse a value outside its domain and the settings each argument set makes.
//!
//! The binary parses them and prints; the Python package (`python/`) parses its keyword
//! arguments, named as these flags, with the same parsers, so that one setting means one
//! thing in both. The other subcommands' arguments live in the binary alone. Nothing here
//! prints.

pub mod allocator;
pub mod analyze;
pub mod args;
pub mod fit;
pub mod screen;
pub mod simulate;
