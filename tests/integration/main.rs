//! The integration tests, one binary (one link of the engine instead of one per file): each
//! module tests one part of the engine as a user or a caller of the library meets it.

mod bench;
mod bending;
mod check;
mod cli;
mod common;
mod converge;
mod docs;
mod error_bars;
mod exact_solution;
mod falling_mass;
mod forces;
mod friction;
mod gpu;
mod hdf5;
mod lanes;
mod lift_off;
mod outputs;
mod plot;
mod regimes;
mod schemes;
mod shard;
mod slurm;
mod snap;
mod statuses;
mod stop;
mod sweep;
mod xarray;
