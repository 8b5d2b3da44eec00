//! Prints the runs of nodes in contact at a few times (study of the arch geometry).
use atwood::events::liftoff::LiftOffRule;
use atwood::run::run_scene_observed;
use atwood::scene::Scene;
fn main() {
    let n: u32 = std::env::args().nth(1).map_or(250, |s| s.parse().unwrap());
    let sc = Scene {
        t_end: 1.42,
        ..Scene::with_defaults(0.5 / std::f64::consts::PI, 0.0, n)
    };
    let mut next = 0.7;
    run_scene_observed(&sc, LiftOffRule::default(), &mut |st| {
        if st.t_obs < next {
            return;
        }
        next += 0.05;
        let c = &st.contact_obs;
        let mut runs = Vec::new();
        let mut i = 0;
        while i < c.len() {
            if c[i] {
                let s = i;
                while i < c.len() && c[i] {
                    i += 1;
                }
                runs.push((s, i));
            } else {
                i += 1;
            }
        }
        let ang = |k: usize| st.x_obs[k].y.atan2(st.x_obs[k].x).to_degrees();
        println!(
            "t={:.3} runs={:?} angles={:?}",
            st.t_obs,
            runs,
            runs.iter()
                .map(|r| (ang(r.0) as i32, ang(r.1 - 1) as i32))
                .collect::<Vec<_>>()
        );
    });
}
