//! A study, not a timed benchmark: errors against the exact pre-lift-off solution (snapshot
//! and window mean) over 100..1600 segments per L, for two scenes. Run it with
//! `cargo bench --bench exact_study`; docs/results.md has its tables.
use atwood::report::verify::pre_liftoff_errors;
use atwood::scene::Scene;
fn main() {
    for (pi2, pi3) in [(0.5 / std::f64::consts::PI, 0.0), (0.5, 1.0)] {
        for n in [100u32, 200, 400, 800, 1600] {
            let s = Scene::with_defaults(pi2, pi3, n);
            for e in pre_liftoff_errors(&s, &[0.2, 0.4, 0.6]) {
                println!(
                    "pi2={pi2:.3} pi3={pi3} n={n} t={:.3} T={:.2e} P={:.2e} Tm={:.2e} Pm={:.2e} sC={:.2e} v={:.2e} vm={:.2e}",
                    e.t,
                    e.tension_rel_l2,
                    e.pressure_rel_l2,
                    e.tension_mean_rel_l2,
                    e.pressure_mean_rel_l2,
                    e.s_c_rel_err,
                    e.speed_rel_err,
                    e.speed_mean_rel_err
                );
            }
        }
    }
}
