//! Lift-off rule study: `t_lo / t_lo_theory - 1` over 100..1600 segments per L for the four
//! scenes of issue 2, for a given arc-end skip and time window (and optionally CFL).
use atwood::events::liftoff::LiftOffRule;
use atwood::run::run_scene_with;
use atwood::scene::Scene;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let skip: usize = a[1].parse().unwrap();
    let window: f64 = a[2].parse().unwrap();
    let cfl: f64 = a.get(3).map(|s| s.parse().unwrap()).unwrap_or(0.5);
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
