//! The initial chain at rest (docs/model.md, "Geometry and initial state"), discretised.
//!
//! Dimensionless: `L = 1`, pulley of radius `R = pi2` centred at the origin.
//!
//! - Free side: nodes `0..=n` (with `n = segments_per_length`, `ds = 1/n`) at
//!   `(-R, -1 + i ds)`, so node `n` sits exactly at the first contact point C = `(-R, 0)`
//!   and the free side is exactly `L` long (the exact solution's `s_C(0) = L`).
//! - Arc: the following nodes lie on the circle, each chord of length `ds` turning by
//!   `dtheta = 2 asin(ds / (2R))`, as many as fit in the half circle. The nodes sit on the
//!   circle of radius `R` itself, so the polygon's mean radius of curvature
//!   `ds / dtheta = R (1 - (ds/R)^2 / 24 + ...)` differs from `R` only at second order.
//! - Pulled side: the next node is placed on the vertical `x = +R` at distance `ds` from the
//!   last arc node (the half circle rarely holds a whole number of chords; this closes it
//!   without any node inside the disk), then straight down to the pulled end, as many
//!   segments as make the pulled side `pulled_length` long to within one segment.

use crate::math::Vec2;
use std::f64::consts::PI;

/// A discretised initial chain.
#[derive(Debug, Clone)]
pub struct InitialChain {
    /// Node positions, free end first (units of `L`).
    pub x: Vec<Vec2>,
    /// Segment length (units of `L`).
    pub ds: f64,
    /// Index of the node at the first contact point C (`= segments_per_length`).
    pub i_contact: usize,
    /// Number of chords on the circle at rest.
    pub n_arc_chords: usize,
    /// Length of the pulled side as discretised (from `y = 0` down to the pulled end).
    pub pulled_length: f64,
}

/// Why no chain could be built.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// A chord of length `ds` cannot touch a circle of diameter below `ds`.
    #[error("segment length {ds} is not below the pulley diameter {diameter}")]
    SegmentLongerThanDiameter {
        /// Segment length.
        ds: f64,
        /// `2 R`.
        diameter: f64,
    },
}

/// Builds the chain at rest for `pi2 = R/L`, a pulled side of `pulled_length` (units of `L`)
/// and `segments_per_length` segments per `L`.
pub fn initial_chain(
    pi2: f64,
    pulled_length: f64,
    segments_per_length: u32,
) -> Result<InitialChain, GeometryError> {
    let r = pi2;
    let n = segments_per_length as usize;
    let ds = 1.0 / n as f64;
    if ds >= 2.0 * r {
        return Err(GeometryError::SegmentLongerThanDiameter {
            ds,
            diameter: 2.0 * r,
        });
    }
    let mut x = Vec::new();
    for i in 0..=n {
        x.push(Vec2::new(-r, -1.0 + i as f64 * ds));
    }
    let dtheta = 2.0 * (ds / (2.0 * r)).asin();
    let n_arc = (PI / dtheta).floor() as usize;
    for k in 1..=n_arc {
        let th = PI - k as f64 * dtheta;
        x.push(Vec2::new(r * th.cos(), r * th.sin()));
    }
    let last = *x.last().expect("free side is not empty");
    let dx = r - last.x;
    let mut y = last.y - (ds * ds - dx * dx).sqrt();
    x.push(Vec2::new(r, y));
    // At least one further segment, then as many as bring the end to -pulled_length.
    let n_down = (((pulled_length + y) / ds).round() as usize).max(1);
    for _ in 0..n_down {
        y -= ds;
        x.push(Vec2::new(r, y));
    }
    Ok(InitialChain {
        x,
        ds,
        i_contact: n,
        n_arc_chords: n_arc,
        pulled_length: -y,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_have_length_ds_and_no_node_is_inside_the_disk() {
        for (pi2, n) in [(0.5 / PI, 50), (0.5, 40), (0.02, 400), (2.0, 20)] {
            let c = initial_chain(pi2, 1.0, n).unwrap();
            for k in 0..c.x.len() - 1 {
                let l = (c.x[k + 1] - c.x[k]).norm();
                assert!((l - c.ds).abs() < 1e-13, "segment {k}: {l} vs {}", c.ds);
            }
            for (i, p) in c.x.iter().enumerate() {
                assert!(p.norm() >= pi2 * (1.0 - 1e-13), "node {i} inside the disk");
            }
            assert_eq!(c.x[c.i_contact], Vec2::new(-pi2, 0.0));
            assert!((c.pulled_length - 1.0).abs() <= c.ds);
        }
    }

    #[test]
    fn refuses_a_pulley_smaller_than_a_segment() {
        assert!(initial_chain(0.01, 1.0, 40).is_err());
    }
}
