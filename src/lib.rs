//! atwood: a chain sliding over a frictionless pulley with one end pulled at constant
//! acceleration (a degenerate Atwood machine), integrated for many parameter points.
//!
//! Dimensionless units throughout: `L = a = rho = 1`, so lengths are `sbar`, times
//! `tbar = t / sqrt(L/a)`, forces are in units of `rho a L` (docs/model.md).
//!
//! Data flows one way (docs/architecture.md): a [`scene::Scene`] (read from TOML, or one point
//! of a [`sweep`]) becomes a chain ([`scene::chain`]); the [`engine`] runs scenes on a backend,
//! the CPU path ([`cpu`]) or the WGSL kernels ([`gpu`]); the [`events`] read each step's state;
//! the run's record ([`summary::record`]) ends it with a [`summary::RunSummary`] and a status;
//! the [`store`] writes HDF5; the [`report`]s (check, converge, bench) judge and tabulate runs.
#![warn(missing_docs)]

pub mod cpu;
pub mod engine;
pub mod events;
pub mod exact;
pub mod gpu;
pub mod json;
pub mod math;
pub mod plot;
pub mod report;
pub mod scene;
pub mod store;
pub mod summary;
pub mod sweep;
