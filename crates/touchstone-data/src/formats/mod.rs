//! One loader per on-disk format. Each documents the exact layout it reads; the layouts of the
//! shared datasets are described in `../shared/data/README.md`.

pub mod bigs2;
pub mod icub;
pub mod image;
pub mod npz;
pub mod putany;
pub mod qcat;
pub mod ts;
pub mod vulpi;

mod csvutil;
