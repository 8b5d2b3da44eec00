//! Runs stepped side by side in SIMD lanes (`cpu/wide/`, at four and at eight lanes) give
//! each run the single-run path's results bit for bit, whatever their statuses, and the sweep
//! scheduler forms the lane groups itself.

use atwood::cpu::run::run_scene;
use atwood::cpu::wide::{Width, lanes_take, run_group};
use atwood::engine::{CpuWork, Engine, plan_cpu_work};
use atwood::scene::Scene;
use atwood::summary::{RunSummary, Status};
use std::f64::consts::PI;
use std::sync::atomic::AtomicBool;

fn scene(pi2: f64, pi3: f64, cfl: f64, t_end: f64) -> Scene {
    Scene {
        cfl,
        t_end,
        ..Scene::with_defaults(pi2, pi3, 100)
    }
}

fn strip(s: &RunSummary) -> serde_json::Value {
    let mut v = serde_json::to_value(s).unwrap();
    v.as_object_mut().unwrap().remove("wall_s");
    v
}

/// Runs `scenes` in one lane group at each width (in their order, so lanes are refilled as
/// runs end) and asserts that each run reports once, with its single-run path's summary bit
/// for bit (`wall_s` aside); `what(i)` names run `i` in a failure. Then asserts that the
/// single runs' statuses include snapped, compressed, unstable and completed.
fn assert_lanes_are_single_runs(scenes: &[Scene], what: impl Fn(usize) -> String) {
    assert!(scenes.iter().all(lanes_take));
    let singles: Vec<RunSummary> = scenes.iter().map(run_scene).collect();
    let order: Vec<usize> = (0..scenes.len()).collect();
    for width in Width::ALL {
        assert!(scenes.len() > width.lanes(), "the lanes are refilled");
        let mut got: Vec<Option<RunSummary>> = vec![None; scenes.len()];
        run_group(
            width,
            scenes,
            &order,
            &AtomicBool::new(false),
            &mut |i, s| {
                assert!(got[i].is_none(), "run {i} reported twice");
                got[i] = Some(s);
            },
        );
        for (i, lane) in got.iter().enumerate() {
            let lane = lane
                .as_ref()
                .unwrap_or_else(|| panic!("run {i} not reported ({width:?})"));
            assert_eq!(
                strip(lane),
                strip(&singles[i]),
                "run {i}: {}, {width:?}",
                what(i)
            );
        }
    }
    let statuses: Vec<Status> = singles.iter().map(|s| s.status).collect();
    for want in [
        Status::Snapped,
        Status::Compressed,
        Status::Unstable,
        Status::Completed,
    ] {
        assert!(statuses.contains(&want), "no {want:?} among {statuses:?}");
    }
}

/// One chain, eleven runs: more than the lanes, so lanes are refilled as runs end; runs that
/// snap, one compressed before its lift-off, two that fail within steps (above the stability
/// limit), one that ends before its lift-off, one on a fixed step. At either width, each
/// lane's summary is the single-run path's, every field bit for bit (`wall_s` aside), steps
/// and status included. (A width whose instructions this processor lacks runs the same code
/// in SSE2 registers: the same results, slower.)
#[test]
fn each_lane_is_its_single_run_bit_for_bit() {
    let r = 0.5 / PI;
    let mut scenes = vec![
        scene(r, 0.0, 0.5, 1.5),
        scene(r, 8.0, 0.5, 1.5),
        scene(r, 0.0, 4.0, 1.0),
        scene(r, 0.5, 0.5, 1.5),
        scene(r, 1.0, 0.5, 1.5),
        scene(r, 0.0, 0.5, 0.6),
        scene(r, 0.25, 0.5, 1.5),
        scene(r, 2.0, 0.5, 1.5),
        scene(r, 0.0, 1.0, 1.0),
        scene(r, 0.75, 0.25, 1.3),
    ];
    scenes.push(Scene {
        dt: Some(2e-4),
        ..scene(r, 0.1, 0.5, 1.2)
    });
    assert_lanes_are_single_runs(&scenes, |i| format!("pi3 {}", scenes[i].pi3));
}

/// Runs on different chains share a lane group: pulleys of six sizes and one longer pulled
/// side (232 to 515 nodes at 100 per L, both parities), so that the shorter chains are padded
/// at both ends; statuses mixed (snapped, compressed, unstable within steps, ended
/// before the lift-off). More runs than lanes, in an order that refills lanes with other
/// chains. At either width each lane's summary is its single-run path's, bit for bit.
#[test]
fn lanes_of_different_chains_are_their_single_runs_bit_for_bit() {
    let mut scenes = vec![
        scene(0.5 / PI, 0.0, 0.5, 1.5),
        scene(0.1, 0.5, 0.5, 1.3),
        scene(0.3, 8.0, 0.5, 1.5),
        scene(0.2, 0.0, 4.0, 1.0),
        scene(0.13, 1.0, 0.5, 1.5),
        scene(0.3, 0.0, 0.5, 0.6),
        scene(0.1, 2.0, 0.5, 1.5),
        scene(0.5 / PI, 0.25, 0.5, 1.4),
        scene(0.13, 0.75, 0.25, 1.2),
        scene(1.0, 0.1, 0.5, 1.5),
    ];
    scenes.push(Scene {
        pulled_length: 1.3,
        ..scene(0.13, 0.0, 0.5, 1.2)
    });
    let nodes: Vec<usize> = scenes
        .iter()
        .map(|s| {
            atwood::scene::chain::initial_chain(s.pi2, s.pulled_length, s.segments_per_length)
                .unwrap()
                .x
                .len()
        })
        .collect();
    assert!(nodes.iter().any(|n| n % 2 == 0) && nodes.iter().any(|n| n % 2 == 1));
    assert_lanes_are_single_runs(&scenes, |i| {
        let sc = &scenes[i];
        format!("pi2 {}, pi3 {}, {} nodes", sc.pi2, sc.pi3, nodes[i])
    });
}

/// A sweep through the engine: the scheduler groups the runs by chain (two pulley sizes, one
/// of them under-resolved; and a fast-projection run, which runs alone) and the results are
/// those with the lanes off, on one thread and on two.
#[test]
fn the_scheduler_groups_runs_by_chain_and_changes_no_result() {
    let mut scenes = Vec::new();
    for pi3 in [0.0, 0.25, 0.5, 0.75] {
        scenes.push(scene(0.5 / PI, pi3, 0.5, 1.5));
        scenes.push(scene(0.02, pi3, 0.5, 0.9));
    }
    scenes.push(Scene {
        scheme: atwood::scene::Scheme::FastProjection,
        ..scene(0.5 / PI, 0.0, 0.5, 1.0)
    });
    for width in Width::ALL {
        let plan = plan_cpu_work(&scenes, 2, Some(width));
        let groups: Vec<(&Width, &Vec<usize>)> = plan
            .iter()
            .filter_map(|w| match w {
                CpuWork::Lanes(w, g) => Some((w, g)),
                CpuWork::One(_) => None,
            })
            .collect();
        assert_eq!(groups.len(), 2, "{plan:?}");
        for (w, g) in &groups {
            assert_eq!(g.len(), 4);
            assert!(g.iter().all(|&i| scenes[i].pi2 == scenes[g[0]].pi2));
            // Four runs take four lanes where the processor has them, not eight.
            assert_eq!(**w, width.for_runs(4));
            assert!(w.lanes() <= width.lanes());
        }
        assert!(plan.contains(&CpuWork::One(8)));
    }
    assert!(
        plan_cpu_work(&scenes, 2, None)
            .iter()
            .all(|w| matches!(w, CpuWork::One(_)))
    );
    let off = Engine::cpu(Some(1))
        .unwrap()
        .with_lanes(None)
        .run_all(&scenes)
        .unwrap();
    for (threads, width) in [(1, Width::X4), (2, Width::X4), (2, Width::X8)] {
        // Lanes on even where they do not pay (Width::best): the results are the same.
        let on = Engine::cpu(Some(threads))
            .unwrap()
            .with_lanes(Some(width))
            .run_all(&scenes)
            .unwrap();
        for (i, (a, b)) in on.iter().zip(&off).enumerate() {
            assert_eq!(
                strip(&a.0),
                strip(&b.0),
                "run {i}, {threads} threads, {width:?}"
            );
        }
    }
    assert!(off.iter().any(|r| r.0.status == Status::UnderResolved));
}

/// Asserts that the scheduler, on one thread with lanes of `width`, runs every one of
/// `scenes` alone.
fn assert_all_alone(scenes: &[Scene], width: Width) {
    let plan = plan_cpu_work(scenes, 1, Some(width));
    assert!(
        plan.iter().all(|w| matches!(w, CpuWork::One(_))),
        "{plan:?}"
    );
}

/// The scheduler puts runs in lanes only where the estimates say the lanes pay, and mixes
/// chains of different lengths in a group only up to `MAX_PADDING`:
/// - two runs of a chain would leave half of four lanes idle: they run alone;
/// - four runs of which one takes three times the others' steps (`pi3 = 8`) would leave three
///   lanes idle for most of the group's steps: alone;
/// - a dense sweep over `pi2` alone (every run its own chain, 232 to 295 nodes) forms groups
///   of neighbouring chains, none padded by more than `MAX_PADDING`, and gives the results of
///   the lanes off.
#[test]
fn lanes_are_formed_where_they_pay_and_pad_at_most_max_padding() {
    use atwood::cpu::wide::MAX_PADDING;
    use atwood::scene::chain::initial_chain;
    let nodes = |s: &Scene| {
        initial_chain(s.pi2, s.pulled_length, s.segments_per_length)
            .unwrap()
            .x
            .len() as f64
    };
    for width in Width::ALL {
        assert_all_alone(
            &[scene(0.2, 0.0, 0.5, 1.0), scene(0.2, 0.5, 0.5, 1.0)],
            width,
        );
        let uneven: Vec<Scene> = [0.0, 0.1, 0.2, 8.0]
            .into_iter()
            .map(|pi3| scene(0.2, pi3, 0.5, 1.0))
            .collect();
        assert_all_alone(&uneven, width);
        let even: Vec<Scene> = [0.0, 0.1, 0.2, 0.3]
            .into_iter()
            .map(|pi3| scene(0.2, pi3, 0.5, 1.0))
            .collect();
        let plan = plan_cpu_work(&even, 1, Some(width));
        assert!(
            matches!(&plan[..], [CpuWork::Lanes(_, g)] if g.len() == 4),
            "{plan:?}"
        );
    }
    let sweep: Vec<Scene> = (0..24)
        .map(|k| scene(0.1 + 0.2 * k as f64 / 23.0, 0.25, 0.5, 1.2))
        .collect();
    for width in Width::ALL {
        let plan = plan_cpu_work(&sweep, 1, Some(width));
        let mut seen: Vec<usize> = Vec::new();
        let mut mixed = 0;
        for w in &plan {
            match w {
                CpuWork::Lanes(_, g) => {
                    let n: Vec<f64> = g.iter().map(|&i| nodes(&sweep[i])).collect();
                    let (lo, hi) = (
                        n.iter().cloned().fold(f64::INFINITY, f64::min),
                        n.iter().cloned().fold(0.0, f64::max),
                    );
                    assert!(hi <= MAX_PADDING * lo + 2.0, "{n:?} in {plan:?}");
                    mixed += usize::from(hi > lo);
                    seen.extend(g);
                }
                CpuWork::One(i) => seen.push(*i),
            }
        }
        assert!(
            mixed >= 2,
            "chains of different lengths share groups: {plan:?}"
        );
        seen.sort();
        assert_eq!(seen, (0..sweep.len()).collect::<Vec<_>>());
    }
    let off = Engine::cpu(Some(1))
        .unwrap()
        .with_lanes(None)
        .run_all(&sweep)
        .unwrap();
    for (threads, width) in [(1, Width::X8), (2, Width::X4)] {
        let on = Engine::cpu(Some(threads))
            .unwrap()
            .with_lanes(Some(width))
            .run_all(&sweep)
            .unwrap();
        for (i, (a, b)) in on.iter().zip(&off).enumerate() {
            assert_eq!(
                strip(&a.0),
                strip(&b.0),
                "run {i}, {threads} threads, {width:?}"
            );
        }
    }
}

/// A chain of many runs is split so that every worker has groups to step.
#[test]
fn large_chains_are_shared_among_the_workers() {
    let scenes: Vec<Scene> = (0..40)
        .map(|k| scene(0.2, 0.05 * k as f64, 0.5, 1.0))
        .collect();
    for width in Width::ALL {
        let plan = plan_cpu_work(&scenes, 2, Some(width));
        assert_eq!(plan.len(), 4, "{plan:?}");
        let mut all: Vec<usize> = plan
            .iter()
            .flat_map(|w| match w {
                CpuWork::Lanes(w, g) => {
                    // Ten runs a group: more than either width holds at once.
                    assert_eq!(*w, width, "{plan:?}");
                    g.clone()
                }
                CpuWork::One(i) => vec![*i],
            })
            .collect();
        all.sort();
        assert_eq!(all, (0..40).collect::<Vec<_>>());
    }
}

/// A group takes the narrowest width that holds its runs at once, among the widths the
/// processor has the instructions for and no wider than the one asked for; the widest width
/// the processor has is the engine's default.
#[test]
fn a_group_takes_the_narrowest_width_that_holds_it() {
    for width in Width::ALL {
        for runs in 1..=20 {
            let w = width.for_runs(runs);
            assert!(w.lanes() <= width.lanes());
            if w != width {
                assert!(w.fits() && runs <= w.lanes(), "{width:?} {runs} -> {w:?}");
            }
            if runs > Width::X4.lanes() {
                assert_eq!(w, width, "{runs} runs");
            }
        }
    }
    if Width::X4.fits() {
        assert_eq!(Width::X8.for_runs(4), Width::X4);
        assert_eq!(Width::X8.for_runs(5), Width::X8);
    }
    match Width::best() {
        Some(b) => {
            assert!(b.fits());
            assert!(
                Width::ALL
                    .iter()
                    .all(|w| !w.fits() || w.lanes() <= b.lanes())
            );
        }
        None => assert!(Width::ALL.iter().all(|w| !w.fits())),
    }
}

/// On more than one thread, costly lane groups are halved until every worker has two shares
/// and no share is more than one worker's part: two chains of eight runs on two threads
/// become four groups of four (a worker would otherwise step the large pulley's chain alone
/// while the other idles). Chains that already give every worker its shares keep the groups
/// of the first split, and one thread halves nothing.
#[test]
fn costly_groups_are_halved_until_every_worker_has_its_share() {
    let eight = |pi2: f64| (0..8).map(move |k| scene(pi2, 0.125 * k as f64, 0.5, 1.0));
    let two: Vec<Scene> = eight(0.1).chain(eight(1.0)).collect();
    let groups = |plan: &[CpuWork]| -> Vec<(Width, Vec<usize>)> {
        plan.iter()
            .map(|w| match w {
                CpuWork::Lanes(w, g) => (*w, g.clone()),
                CpuWork::One(i) => panic!("run {i} alone in {plan:?}"),
            })
            .collect()
    };
    let same_chain =
        |scenes: &[Scene], g: &[usize]| g.iter().all(|&i| scenes[i].pi2 == scenes[g[0]].pi2);
    for width in Width::ALL {
        let halved = groups(&plan_cpu_work(&two, 2, Some(width)));
        assert_eq!(halved.len(), 4, "{halved:?}");
        for (w, g) in &halved {
            assert_eq!(g.len(), 4, "{halved:?}");
            assert!(same_chain(&two, g));
            assert_eq!(*w, width.for_runs(4));
        }
        let lanes = width.lanes();
        let whole = groups(&plan_cpu_work(&two, 1, Some(width)));
        assert_eq!(whole.len(), 16 / lanes, "one thread: {whole:?}");
        assert!(whole.iter().all(|(w, g)| g.len() == lanes && *w == width));
        // Four chains of nearly equal length: one span of 32 runs, in groups of
        // max(lanes, 32 / 4) = 8, four shares on two workers already; a chain's runs are
        // neighbours in node order, so each group is one chain.
        let four: Vec<Scene> = [0.2, 0.21, 0.22, 0.23]
            .into_iter()
            .flat_map(eight)
            .collect();
        let kept = groups(&plan_cpu_work(&four, 2, Some(width)));
        assert_eq!(kept.len(), 4, "{kept:?}");
        assert!(
            kept.iter()
                .all(|(w, g)| g.len() == 8 && *w == width && same_chain(&four, g))
        );
    }
}

/// On more than one thread the scheduler halves a costly group so that every worker has
/// shares; each half is placed as a group is: in lanes only where they pay. Eight runs of a
/// chain, the last at a `pi3` whose estimated steps are about 1.55 times the others': as
/// eight they pay in lanes (its steps are a share of all eight runs'), but the half that
/// holds it would leave three of four lanes idle for a third of its steps.
#[test]
fn halved_groups_are_placed_where_their_lanes_pay() {
    let mut chain: Vec<Scene> = (0..7)
        .map(|k| scene(0.2, 0.005 * k as f64, 0.5, 0.3))
        .collect();
    chain.push(scene(0.2, 1.4, 0.5, 0.3));
    // Eight lanes: at four, eight runs are formed into two groups of four, each checked as it
    // is formed, and nothing is halved.
    {
        let width = Width::X8;
        // The premises, by the scheduler's own estimates: the eight pay in lanes, the half
        // with the long run does not.
        let one = plan_cpu_work(&chain, 1, Some(width));
        assert!(
            matches!(&one[..], [CpuWork::Lanes(_, g)] if g.len() == 8),
            "{one:?}"
        );
        assert_all_alone(&chain[4..], width);
        let two = plan_cpu_work(&chain, 2, Some(width));
        assert!(
            two.contains(&CpuWork::Lanes(width.for_runs(4), vec![0, 1, 2, 3])),
            "{two:?}"
        );
        for i in 4..8 {
            assert!(two.contains(&CpuWork::One(i)), "run {i}: {two:?}");
        }
        assert_eq!(two.len(), 5, "{two:?}");
    }
    let off = Engine::cpu(Some(1))
        .unwrap()
        .with_lanes(None)
        .run_all(&chain)
        .unwrap();
    let on = Engine::cpu(Some(2)).unwrap().run_all(&chain).unwrap();
    for (i, (a, b)) in on.iter().zip(&off).enumerate() {
        assert_eq!(strip(&a.0), strip(&b.0), "run {i}");
    }
}
