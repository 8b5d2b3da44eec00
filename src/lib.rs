//! atwood: a chain sliding over a frictionless pulley with one end pulled at constant
//! acceleration (a degenerate Atwood machine), integrated for many parameter points.
//!
//! Dimensionless units throughout: `L = a = rho = 1`, so lengths are `sbar`, times
//! `tbar = t / sqrt(L/a)`, forces are in units of `rho a L`. See `../shared/MODEL.md`.
//!
//! Data flows one way: a [`scene::Scene`] becomes a chain ([`geometry`]), the chain is
//! stepped ([`cpu::step`]), the [`events`] read each step's state, and [`run`] gathers a
//! summary with a status.
#![warn(missing_docs)]

pub mod bench;
pub mod check;
pub mod converge;
pub mod cpu;
pub mod events;
pub mod exact;
pub mod geometry;
pub mod gpu;
pub mod run;
pub mod scene;
pub mod store;
pub mod sweep;
pub mod verify;
