use atwood::cpu::step::Stepper;
use atwood::geometry::initial_chain;
use atwood::gpu::GpuContext;
use atwood::gpu::step::field;
use atwood::run::{next_dt, run_scene};
use atwood::scene::Scene;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let pi2: f64 = args[1].parse().unwrap();
    let pi3: f64 = args[2].parse().unwrap();
    let n: u32 = args[3].parse().unwrap();
    let steps: u32 = args[4].parse().unwrap();
    let mut scene = Scene::with_defaults(pi2, pi3, n);
    let ctx = GpuContext::new().unwrap();
    let t = std::time::Instant::now();
    let (nodes, st, smp) = ctx.step_run(&scene, steps).unwrap();
    for s in smp
        .iter()
        .skip(st.samples_written.saturating_sub(4) as usize)
        .take(5)
    {
        eprintln!("{s:?}");
    }
    eprintln!("gpu {:.2}s state {:?}", t.elapsed().as_secs_f64(), st);
    let chain = initial_chain(pi2, scene.pulled_length, n).unwrap();
    let mut cpu = Stepper::new(chain.x.clone(), chain.ds, pi2, pi3);
    let tb = (1.0 + pi3) * (chain.x.len() - 1) as f64 * chain.ds;
    let mut prev = None;
    for _ in 0..steps {
        let h = next_dt(&cpu, &scene, tb, prev);
        let r = cpu.step(h).unwrap();
        prev = Some(h);
        let nc = cpu.contact.iter().filter(|&&c| c).count();
        let first = cpu.contact.iter().position(|&c| c);
        if std::env::var("VERBOSE").is_ok() {
            eprintln!(
                "cpu t {:.5} iters {} contacts {nc} first {first:?} tmin {:?}",
                cpu.t, r.newton_iters, cpu.tension_range_obs
            );
        }
    }
    let mut dmax = 0.0f64;
    let mut vmax = 0.0f64;
    for (i, nd) in nodes.iter().enumerate() {
        let x = nd.vec[field::X];
        let v = nd.vec[field::V];
        dmax = dmax.max(((x[0] - cpu.x[i].x).powi(2) + (x[1] - cpu.x[i].y).powi(2)).sqrt());
        vmax = vmax.max(((v[0] - cpu.v[i].x).powi(2) + (v[1] - cpu.v[i].y).powi(2)).sqrt());
    }
    println!(
        "t cpu {} gpu {}  max|dx| {dmax:e} max|dv| {vmax:e}",
        cpu.t, st.t
    );
    if std::env::var("VERBOSE").is_ok() {
        let gc: Vec<usize> = nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| n.flags[0] != 0)
            .map(|(i, _)| i)
            .collect();
        let cc: Vec<usize> = cpu
            .contact
            .iter()
            .enumerate()
            .filter(|(_, c)| **c)
            .map(|(i, _)| i)
            .collect();
        println!("gpu contact {gc:?}\ncpu contact {cc:?}");
        for (i, nd) in nodes.iter().enumerate() {
            let x = nd.vec[field::X];
            let d = ((x[0] - cpu.x[i].x).powi(2) + (x[1] - cpu.x[i].y).powi(2)).sqrt();
            if d > 1e-9 {
                print!("{i}:{d:.1e} ");
            }
        }
        println!();
        let w: Vec<f64> = nodes.iter().take(64).map(|n| n.scal[1]).collect();
        println!("exit {w:?}");
    }
    if args.len() > 5 {
        scene.t_end = args[5].parse().unwrap();
        let t = std::time::Instant::now();
        let c = run_scene(&scene);
        let tc = t.elapsed().as_secs_f64();
        let mut g = None;
        let t = std::time::Instant::now();
        ctx.run_scenes(
            std::slice::from_ref(&scene),
            64,
            &mut |_, s| g = Some(s),
            &|| false,
        )
        .unwrap();
        let tg = t.elapsed().as_secs_f64();
        let g = g.unwrap();
        println!("cpu {tc:.2}s gpu {tg:.2}s");
        println!("status {:?} {:?}", c.status, g.status);
        println!("reason {:?} | {:?}", c.status_reason, g.status_reason);
        println!("steps {} {}", c.steps, g.steps);
        println!("t_lo {:?} {:?}", c.t_lo, g.t_lo);
        println!("t_star {:?} {:?}", c.t_star, g.t_star);
        println!("alpha {:?} {:?}", c.alpha, g.alpha);
        println!("t_kpeak {:?} {:?}", c.t_kpeak, g.t_kpeak);
        println!("energy {:?} {:?}", c.energy_balance, g.energy_balance);
        println!(
            "tension {} {} / {} {}",
            c.min_tension, c.max_tension, g.min_tension, g.max_tension
        );
    }
}
