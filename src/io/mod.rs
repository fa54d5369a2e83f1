//! Reading and writing the program's files (the formats of `../shared/CONTRACT.md`).

pub mod frames;
