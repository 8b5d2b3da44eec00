//! Error bars (`numerics.error_estimate = true`, docs/numerics.md, "Error bars"): the run is
//! repeated at half the resolution ([`coarse_scene`]) and each value's error is estimated from
//! the two levels ([`with_error_bars`]): the grid convergence index of two grids (Roache),
//! `SAFETY_FACTOR |v - v_half| / (2^ASSUMED_ORDER - 1)`. Only the mesh is halved, not the
//! step: the convergence study shows the step's error below the mesh's at the default cfl
//! (docs/results.md: halving the cfl changes no error by more than halving the mesh does).
//! A run whose regime differs at half the resolution is `unconverged`.

use super::{Health, RunSummary};
use crate::scene::{Output, Scene};

/// The order of convergence assumed with two levels: the lowest the convergence study
/// observed for these values at the meshes in use (docs/results.md: `t_lo` 0.8 to 2.5,
/// `t_kpeak` 1.0 to 1.5, `alpha` 1.2).
pub const ASSUMED_ORDER: f64 = 1.0;
/// The safety factor of the two-grid convergence index with an assumed order (Roache, 1994:
/// 3 for two grids, 1.25 only where three grids give an observed order).
pub const SAFETY_FACTOR: f64 = 3.0;

/// The run at half the resolution that gives `scene`'s error bars: half the segments per `L`,
/// the same step rule, no series and no error estimate of its own.
pub fn coarse_scene(scene: &Scene) -> Scene {
    Scene {
        segments_per_length: scene.segments_per_length / 2,
        error_estimate: false,
        output: Output::default(),
        ..*scene
    }
}

/// The error bar of a value measured at both levels.
pub fn error_bar(fine: Option<f64>, coarse: Option<f64>) -> Option<f64> {
    match (fine, coarse) {
        (Some(a), Some(b)) => {
            Some(SAFETY_FACTOR * (a - b).abs() / (2f64.powf(ASSUMED_ORDER) - 1.0))
        }
        _ => None,
    }
}

/// `fine` with the error bars from the run at half its resolution, `coarse`, and its health
/// `unconverged` where the two regimes differ. Error bars are missing where either level did
/// not measure the value.
pub fn with_error_bars(mut fine: RunSummary, coarse: &RunSummary) -> RunSummary {
    fine.t_lo_err = error_bar(fine.t_lo, coarse.t_lo);
    fine.s_c_lo_err = error_bar(fine.s_c_lo, coarse.s_c_lo);
    fine.t_star_err = error_bar(fine.t_star, coarse.t_star);
    fine.alpha_err = error_bar(fine.alpha, coarse.alpha);
    fine.t_kpeak_err = error_bar(fine.t_kpeak, coarse.t_kpeak);
    fine.beta_err = error_bar(fine.beta, coarse.beta);
    // The local exponents sit on the same grid of t* - t (powers of two).
    fine.alpha_local_err = fine
        .alpha_local
        .iter()
        .filter_map(|&[tau, a]| {
            let c = coarse.alpha_local.iter().find(|r| r[0] == tau)?;
            Some([tau, error_bar(Some(a), Some(c[1]))?])
        })
        .collect();
    if fine.regime != coarse.regime && fine.health == Health::Resolved {
        fine.health = Health::Unconverged;
        fine.status_reason = format!(
            "{}; unconverged: {} at {} per L",
            fine.status_reason,
            coarse.regime.as_str(),
            coarse.segments_per_length
        );
    }
    fine
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::summary::Regime;

    #[test]
    fn the_bar_is_the_two_grid_index_and_a_regime_change_is_unconverged() {
        let fine = RunSummary {
            t_lo: Some(0.8170),
            t_star: Some(1.40),
            alpha_local: vec![[0.5, 0.6], [0.25, 0.7]],
            regime: Regime::Snapped,
            ..RunSummary::default()
        };
        let coarse = RunSummary {
            t_lo: Some(0.8180),
            t_star: None,
            alpha_local: vec![[0.25, 0.8]],
            regime: Regime::Snapped,
            ..RunSummary::default()
        };
        let s = with_error_bars(fine.clone(), &coarse);
        assert!((s.t_lo_err.unwrap() - 3e-3).abs() < 1e-12);
        assert_eq!(s.t_star_err, None);
        assert_eq!(s.alpha_local_err.len(), 1);
        assert!((s.alpha_local_err[0][1] - 0.3).abs() < 1e-12);
        assert_eq!(s.health, Health::Resolved);
        let other = RunSummary {
            regime: Regime::LiftedOff,
            ..coarse
        };
        assert_eq!(with_error_bars(fine, &other).health, Health::Unconverged);
    }
}
