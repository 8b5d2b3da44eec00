//! A study, not a timed benchmark: the lift-off rule's dependence on its free choices,
//! `t_lo / t_lo_theory - 1` over 100..1600 segments per L for the four verification scenes
//! (pi2 in {1/(2 pi), 0.5}, pi3 in {0, 1}), for a given arc-end skip and time window (and
//! optionally CFL): `cargo bench --bench lift_off_study -- SKIP WINDOW [CFL]` (defaults: the
//! engine's rule, 2 and 0.5, at cfl 0.5). docs/results.md has its tables.
use atwood::cpu::run::run_scene_with;
use atwood::events::liftoff::{ARC_END_SKIP, LO_WINDOW, LiftOffRule};
use atwood::scene::Scene;
fn main() {
    // `cargo bench` passes `--bench`: only the numbers are ours.
    let a: Vec<String> = std::env::args()
        .skip(1)
        .filter(|x| !x.starts_with("--"))
        .collect();
    let arg = |k: usize| a.get(k).map(|s| s.parse::<f64>().expect("a number"));
    let skip = arg(0).map_or(ARC_END_SKIP, |x| x as usize);
    let window = arg(1).unwrap_or(LO_WINDOW);
    let cfl = arg(2).unwrap_or(0.5);
    let ns: Vec<u32> = vec![100, 200, 400, 800, 1600];
    for (pi2, pi3) in [
        (0.5 / std::f64::consts::PI, 0.0),
        (0.5 / std::f64::consts::PI, 1.0),
        (0.5, 0.0),
        (0.5, 1.0),
    ] {
        let mut line = format!("pi2={pi2:.4} pi3={pi3} skip={skip} W={window} cfl={cfl}:");
        for &n in &ns {
            let s = run_scene_with(
                &Scene {
                    cfl,
                    t_end: 1.05,
                    ..Scene::with_defaults(pi2, pi3, n)
                },
                LiftOffRule {
                    arc_end_skip: skip,
                    window,
                },
            );
            line += &format!(" {:+.2e}", s.t_lo_rel_err.unwrap_or(f64::NAN));
        }
        println!("{line}");
    }
}
