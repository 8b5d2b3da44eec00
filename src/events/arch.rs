//! Arch geometry after lift-off (docs/model.md): the contact points C (where the free side meets
//! the disk) and C* (where contact resumes), the chain length between them off the pulley
//! `Delta s = s_C* - s_C`, the angle `theta*` they subtend at the centre, and the excess
//! length `Delta L = Delta s - R theta*`.
//!
//! - C is where the free side crosses `y = 0` (it hangs at `x = -R` past the disk's leftmost
//!   point `(-R, 0)`, the rest position of C, touching or grazing it), at angle `pi`; `s_C`
//!   is the hanging length, linearly interpolated between nodes.
//! - C* is the first node of the main contact arc (the longest run of nodes in contact).
//!
//! Before lift-off both are the same point up to the node spacing: `0 <= Delta s < ds` and
//! `Delta L` is of order `ds^3 / R^2`.

use crate::events::liftoff::main_arc;
use crate::math::Vec2;
use std::f64::consts::PI;

/// The arch of one configuration (lengths in units of `L`, angles in radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arch {
    /// Material coordinate of C.
    pub s_c: f64,
    /// Material coordinate of C*.
    pub s_c_star: f64,
    /// `s_C* - s_C`.
    pub delta_s: f64,
    /// Angle from C to C* at the centre.
    pub theta_star: f64,
    /// `Delta s - R theta*`.
    pub delta_l: f64,
}

/// The arch of configuration `x` with contact set `contact`, or `None` without a contact arc
/// or without a crossing of `y = 0` by the free side below it.
pub fn arch(x: &[Vec2], contact: &[bool], ds: f64, radius: f64) -> Option<Arch> {
    let (c_star, end) = main_arc(contact);
    if end <= c_star {
        return None;
    }
    // Free side: the first segment (from the free end) that crosses y = 0 upwards.
    let j = (0..c_star).find(|&j| x[j].y < 0.0 && x[j + 1].y >= 0.0)?;
    let (ya, yb) = (x[j].y, x[j + 1].y);
    let s_c = (j as f64 + (-ya / (yb - ya))) * ds;
    let s_c_star = c_star as f64 * ds;
    let p = x[c_star];
    let theta_star = PI - p.y.atan2(p.x).rem_euclid(2.0 * PI);
    let delta_s = s_c_star - s_c;
    Some(Arch {
        s_c,
        s_c_star,
        delta_s,
        theta_star,
        delta_l: delta_s - radius * theta_star,
    })
}
