//! The WGSL kernels: validated by naga (no GPU needed), mirrored structs checked against
//! naga's layout, and each kernel run on an adapter against its CPU twin: `step` node by node
//! after hundreds of steps, and whole runs and a sweep summary by summary.
//!
//! Without an adapter with SHADER_F64 the GPU tests print why and pass, unless
//! `ATWOOD_REQUIRE_GPU=1` (CI, on lavapipe), where they fail.

use atwood::cpu::run::{next_dt, run_scene};
use atwood::cpu::step::{Slip, Stepper};
use atwood::gpu::KERNELS;
use atwood::gpu::step::{
    Book, GpuNode, HistRecord, RunState, StepParams, StepSample, StepVariant, code, field,
    partition, plane,
};
use atwood::math::Vec2;
use atwood::scene::chain::initial_chain;
use atwood::scene::{Scene, Stop};
use atwood::summary::{Regime, RunSummary, Status};
use std::f64::consts::PI;

use crate::common::gpu_context as context;

fn module(src: &str) -> naga::Module {
    naga::front::wgsl::parse_str(src).expect("WGSL parses")
}

#[test]
fn every_kernel_validates_with_f64() {
    for (name, src) in KERNELS {
        let m = module(src);
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::FLOAT64,
        )
        .validate(&m)
        .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    }
}

/// Every kernel at every workgroup size it is compiled for stays within the budget, and the
/// count grows with the size only in the arrays sized by `WG` (the sums and the reduced system
/// are not: 17.3 KiB at 64, under 24 KiB at 256).
#[test]
fn workgroup_memory_is_counted_and_bounded() {
    use atwood::gpu::step::WORKGROUP_SIZES;
    use atwood::gpu::{WORKGROUP_MEMORY_BUDGET, check_workgroup_memory, workgroup_bytes};
    let (step_name, step_src) = KERNELS[0];
    let at = |wg: u32| check_workgroup_memory(step_name, step_src, &[("WG", wg as f64)], 32768);
    let sizes: Vec<u32> = WORKGROUP_SIZES.iter().map(|&w| at(w).unwrap()).collect();
    eprintln!("step kernel's workgroup memory at {WORKGROUP_SIZES:?}: {sizes:?} bytes");
    // red_a (16 B), arc_chunks (16 B) per invocation; the rest fixed.
    assert_eq!(sizes[1] - sizes[0], 64 * 32, "{sizes:?}");
    assert_eq!(sizes[2] - sizes[1], 128 * 32, "{sizes:?}");
    assert!(sizes[2] <= 24 * 1024, "{sizes:?}");
    let (fit_name, fit_src) = KERNELS[1];
    let bytes = check_workgroup_memory(fit_name, fit_src, &[], 32768).unwrap();
    assert!(bytes <= WORKGROUP_MEMORY_BUDGET);
    let kernel = |n: u32| {
        format!(
            "var<workgroup> a: array<f64, {n}>;\nvar<workgroup> b: array<vec2<f64>, 2>;\n\
             @compute @workgroup_size(1) fn main() {{ a[0] = b[1].x; }}\n"
        )
    };
    // 8 n + 32 bytes.
    assert_eq!(workgroup_bytes(&kernel(10), &[]).unwrap(), 112);
    assert!(check_workgroup_memory("fits", &kernel(4092), &[], 32768).is_ok());
    let e = check_workgroup_memory("too big", &kernel(4093), &[], 32768).unwrap_err();
    assert!(
        e.to_string()
            .contains("32776 bytes of workgroup memory, allowed 32768"),
        "{e}"
    );
    assert!(check_workgroup_memory("small adapter", &kernel(2100), &[], 16384).is_err());
    // An override-sized array is counted at the size given.
    let sized = "override N: u32 = 4u;\nvar<workgroup> a: array<f64, N>;\n\
                 @compute @workgroup_size(1) fn main() { a[0] = 1.0lf; }\n";
    assert_eq!(workgroup_bytes(sized, &[]).unwrap(), 32);
    assert_eq!(workgroup_bytes(sized, &[("N", 100.0)]).unwrap(), 800);
}

/// Offsets of a WGSL struct's members by name, from naga's layout, and its size.
fn wgsl_layout(src: &str, name: &str) -> (Vec<(String, u32)>, u32) {
    let m = module(src);
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(m.to_ctx()).unwrap();
    let (handle, ty) = m
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("struct {name} in the kernel"));
    let naga::TypeInner::Struct { members, .. } = &ty.inner else {
        panic!("{name} is a struct");
    };
    (
        members
            .iter()
            .map(|x| (x.name.clone().unwrap(), x.offset))
            .collect(),
        layouter[handle].size,
    )
}

macro_rules! offsets {
    ($t:ty; $($f:ident),*) => {
        vec![$((stringify!($f).to_string(), std::mem::offset_of!($t, $f) as u32)),*]
    };
}

#[test]
fn step_structs_match_the_wgsl_structs() {
    let src = KERNELS[0].1;
    // Same names, same offsets, same size.
    let cases = [
        (
            "StepParams",
            offsets!(StepParams; x_end0, ds, radius, gravity, cfl, t_end, tension_bound, dtheta,
                e0, offset, n_nodes, n_chunks, chunk_rows, n_free, tip_nodes, arc_skip,
                with_gravity, sample_offset, steps_per_dispatch, trip_budget, worst_trips,
                hist_offset, hist_cap, trace, events, interval, shape_interval, series,
                series_offset, series_cap, series_step_words, dt_fixed, scheme, _pad_scheme,
                mass_ratio, lo_clock, bending, friction, energy_floor, _pad_friction),
            std::mem::size_of::<StepParams>(),
        ),
        (
            "RunState",
            offsets!(RunState; t, h_prev, tension_max_vel, fail_residual, status,
                have_force_vel, steps, lo_state, samples_written, hist_len, drained, series_len),
            std::mem::size_of::<RunState>(),
        ),
        (
            "Book",
            offsets!(Book; dt_min, dt_max, max_res, t_min, t_max, work_in, p_last_t, p_last,
                balance, event_time, event_value, lo_tx, lo_t, lo_s_c, lo_window0, lo_window1,
                lo_dp_dt, newton_total, newton_max, have_power, have_balance, lo_found, _pad,
                next_sample, next_shape, next_collapse, _pad2, sw_t_first, sw_t_end,
                sw_sum6_end, sw_tip_sign, sw_not_before, sw_n, sw_i_end, sw_flags, _pad3, cmp_t,
                cmp_min, w_dur, fc_max, fc_max_t, fc_over, drive_t, drive_v, traffic, fric_work,
                fric_last),
            std::mem::size_of::<Book>(),
        ),
        (
            "HistRecord",
            offsets!(HistRecord; t, v0, v1, v2, v3, v4, v5, i_peak, kind),
            std::mem::size_of::<HistRecord>(),
        ),
        (
            "StepSample",
            offsets!(StepSample; t, h, p_c, s_c, t_min, t_max, energy, power, fric_power, length_residual,
                sum6, sum8, sum_s, theta_max, l_straight, tip_turn, fail_residual, newton_iters,
                i_peak, flags, error),
            std::mem::size_of::<StepSample>(),
        ),
    ];
    for (name, rust, size) in cases {
        let (wgsl, wsize) = wgsl_layout(src, name);
        assert_eq!(wgsl, rust, "{name}: members or offsets differ");
        assert_eq!(wsize as usize, size, "{name}: size differs");
    }
    // The planes: the kernel's field numbers are the host's (`field`, `plane`), every field
    // of `GpuNode` has its planes, and the row planes hold five blocks and two vectors.
    for (name, k) in [
        ("N_X", field::X),
        ("N_V", field::V),
        ("N_E_OLD", field::E_OLD),
        ("N_F_WORK", field::F_WORK),
        ("N_ROT", field::ROT),
        ("N_F_OBS", field::F_OBS),
        ("N_F_NEXT", 16),
        ("S_THETA_ABS", plane::THETA_ABS),
        ("S_W_ACC", plane::W_ACC),
        ("NODE_PLANES", plane::NODE_PLANES),
        ("FLAG_PLANES", plane::FLAG_PLANES),
        ("F_SLIP", 3),
        ("SLIP_MOTION", Slip::Motion as usize),
        ("SLIP_FORWARD", Slip::Forward as usize),
        ("SLIP_BACKWARD", Slip::Backward as usize),
        ("SLIP_STUCK", Slip::Stuck as usize),
        ("ROW_PLANES", plane::ROW_PLANES),
        ("R_SD", plane::ROW_PLANES / 2 - 1),
        ("SCHEME_SHAKE", atwood::gpu::step::scheme::SHAKE as usize),
        (
            "SCHEME_FAST_PROJECTION",
            atwood::gpu::step::scheme::FAST_PROJECTION as usize,
        ),
    ] {
        assert_eq!(wgsl_const(src, name), k as f64, "{name}");
    }
    let nd: GpuNode = bytemuck::Zeroable::zeroed();
    assert_eq!(2 * nd.vec.len() + nd.scal.len(), plane::NODE_PLANES);
    assert_eq!(plane::THETA_ABS, 2 * nd.vec.len());
    assert!(plane::FLAG_PLANES <= nd.flags.len());
    assert_eq!(
        wgsl_const(src, "N_PHASES") as usize,
        atwood::gpu::step::traffic::PHASES.len()
    );
    for (k, (name, _)) in atwood::gpu::step::traffic::PHASES.iter().enumerate() {
        assert_eq!(
            wgsl_const(src, &format!("PH_{name}")),
            k as f64,
            "PH_{name}"
        );
    }
    // The host's trip bound takes the workgroup size the pipeline sets (the kernel's default
    // is the host's).
    for wg in atwood::gpu::step::WORKGROUP_SIZES {
        let m = atwood::gpu::with_overrides(src, &[("WG", wg as f64)]).unwrap();
        let ep = m.entry_points.iter().find(|e| e.name == "step").unwrap();
        assert_eq!(ep.workgroup_size, [wg, 1, 1]);
    }
    let m = atwood::gpu::with_overrides(src, &[]).unwrap();
    let ep = m.entry_points.iter().find(|e| e.name == "step").unwrap();
    assert_eq!(ep.workgroup_size, [atwood::gpu::step::WORKGROUP_SIZE, 1, 1]);
}

/// The named constants the kernel repeats from the CPU path have the CPU path's values.
/// The value of a WGSL `const` (f64 or u32 literal).
fn wgsl_const(src: &str, name: &str) -> f64 {
    let m = module(src);
    let (_, c) = m
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("const {name} in the kernel"));
    match m.global_expressions[c.init] {
        naga::Expression::Literal(naga::Literal::F64(v)) => v,
        naga::Expression::Literal(naga::Literal::U32(v)) => v as f64,
        ref e => panic!("{name}: {e:?}"),
    }
}

/// The snapping fit's kernel: constants, flags and structs as the CPU path and the host have.
#[test]
fn snap_fit_kernel_matches_the_host() {
    use atwood::events::snap::{
        DERIVATIVE_SPAN, DERIVATIVE_SPAN_TO_TSTAR, THETA_RESOLVED, WINDOW_K_RATIO,
    };
    use atwood::gpu::snap_fit::*;
    use atwood::gpu::step::HIST_SNAP;
    let src = KERNELS[1].1;
    for (name, host) in [
        ("THETA_RESOLVED", THETA_RESOLVED),
        ("WINDOW_K_RATIO", WINDOW_K_RATIO),
        ("DERIVATIVE_SPAN", DERIVATIVE_SPAN),
        ("DERIVATIVE_SPAN_TO_TSTAR", DERIVATIVE_SPAN_TO_TSTAR),
        ("MAX_ALPHA_LOCAL", MAX_ALPHA_LOCAL as f64),
        ("FIT_WINDOW", FIT_WINDOW as f64),
        ("FIT_P6", FIT_P6 as f64),
        ("FIT_P8", FIT_P8 as f64),
        ("FIT_KPEAK", FIT_KPEAK as f64),
        ("FIT_REVERSAL", FIT_REVERSAL as f64),
        ("FIT_BETA", FIT_BETA as f64),
        ("FIT_DONE", FIT_DONE as f64),
        ("FIT_LEFT_TO_HOST", FIT_LEFT_TO_HOST as f64),
        ("HIST_SNAP", HIST_SNAP as f64),
        ("LN2", std::f64::consts::LN_2),
        ("SQRT2", std::f64::consts::SQRT_2),
        ("TWO128", 2f64.powi(128)),
        ("TWO_M128", 2f64.powi(-128)),
    ] {
        assert_eq!(wgsl_const(src, name), host, "{name}");
    }
    assert_eq!(
        wgsl_const(src, "LN2_HI") + wgsl_const(src, "LN2_LO"),
        std::f64::consts::LN_2
    );
    // k LN2_HI is exact for the |k| <= 1075 of exp_f64: 20 trailing zero bits.
    assert_eq!(wgsl_const(src, "LN2_HI").to_bits() & ((1 << 20) - 1), 0);
    let cases = [
        (
            "FitParams",
            offsets!(FitParams; hist_offset, n, tip_nodes, scratch_offset, trip_budget, _pad0,
                _pad1, _pad2),
            std::mem::size_of::<FitParams>(),
        ),
        (
            "FitScratch",
            offsets!(FitScratch; lnk6, lnk8, y, y_ok, lnk_ok),
            std::mem::size_of::<FitScratch>(),
        ),
        (
            "SnapFit",
            offsets!(SnapFit; t_star6, alpha6, t_star8, alpha8, window0, window1, kbar0, kbar1,
                t_kpeak, kbar_peak, t_reversal, beta, last_theta, flags, n_local, local_ok_lo,
                local_ok_hi, status, _pad, t_first6, t_first8, local),
            std::mem::size_of::<SnapFit>(),
        ),
        (
            "HistRecord",
            offsets!(HistRecord; t, v0, v1, v2, v3, v4, v5, i_peak, kind),
            std::mem::size_of::<HistRecord>(),
        ),
    ];
    for (name, rust, size) in cases {
        let (wgsl, wsize) = wgsl_layout(src, name);
        assert_eq!(wgsl, rust, "{name}: members or offsets differ");
        assert_eq!(wsize as usize, size, "{name}: size differs");
    }
}

#[test]
fn step_constants_match_the_cpu_path() {
    use atwood::cpu::run::{MAX_DT_GROWTH, MAX_ROTATION_PER_STEP};
    use atwood::cpu::step::{
        FREEZE_ACTIVE_SET_AFTER, MAX_NEWTON_ITERS, MAX_VELOCITY_PASSES, NEWTON_EPS_FACTOR,
        TENSION_WINDOW,
    };
    use atwood::events::snap::STRAIGHT_FRACTION;
    use atwood::gpu::step::{
        HIST_LO, HIST_LO_NONE, HIST_SNAP, SAMPLE_CURVATURE, SAMPLE_PC_VALID, SAMPLE_WINDOW,
    };
    use atwood::summary::record::{COMPRESSION_RTOL, ENERGY_CHECK_INTERVAL, ENERGY_GAIN_RTOL};
    let value = |name: &str| wgsl_const(KERNELS[0].1, name);
    for (name, cpu) in [
        ("NEWTON_EPS_FACTOR", NEWTON_EPS_FACTOR),
        ("EPS", f64::EPSILON),
        ("MAX_NEWTON_ITERS", MAX_NEWTON_ITERS as f64),
        ("FREEZE_ACTIVE_SET_AFTER", FREEZE_ACTIVE_SET_AFTER as f64),
        ("MAX_VELOCITY_PASSES", MAX_VELOCITY_PASSES as f64),
        ("MAX_ROTATION_PER_STEP", MAX_ROTATION_PER_STEP),
        ("MAX_DT_GROWTH", MAX_DT_GROWTH),
        ("CFL_STABLE_MAX", atwood::scene::CFL_STABLE_MAX),
        ("COMPRESSION_RTOL", COMPRESSION_RTOL),
        ("TENSION_WINDOW", TENSION_WINDOW),
        ("SAMPLE_PC_VALID", SAMPLE_PC_VALID as f64),
        ("SAMPLE_CURVATURE", SAMPLE_CURVATURE as f64),
        ("SAMPLE_WINDOW", SAMPLE_WINDOW as f64),
        ("ENERGY_GAIN_RTOL", ENERGY_GAIN_RTOL),
        ("ENERGY_CHECK_INTERVAL", ENERGY_CHECK_INTERVAL as f64),
        (
            "LAVAPIPE_LOOP_LIMIT",
            atwood::gpu::step::LAVAPIPE_LOOP_LIMIT as f64,
        ),
        ("LO_WINDOW", atwood::events::liftoff::LO_WINDOW),
        (
            "MIN_LO_FIT_SAMPLES",
            atwood::events::liftoff::MIN_FIT_SAMPLES as f64,
        ),
        (
            "SINHC_SERIES_BELOW",
            atwood::events::liftoff::SINHC_SERIES_BELOW,
        ),
        (
            "CLOCK_NEWTON_ITERS",
            atwood::events::liftoff::CLOCK_NEWTON_ITERS as f64,
        ),
        ("STRAIGHT_FRACTION", STRAIGHT_FRACTION),
        ("PI", std::f64::consts::PI),
        // Codes the host decodes.
        ("RUNNING", code::RUNNING as f64),
        ("REACHED_T_END", code::REACHED_T_END as f64),
        ("ERR_NEWTON_STALLED", code::NEWTON_STALLED as f64),
        ("ERR_SINGULAR", code::SINGULAR as f64),
        ("ERR_NON_FINITE", code::NON_FINITE as f64),
        ("ERR_LOOP_LIMIT", code::LOOP_LIMIT as f64),
        ("STOPPED_COMPRESSED", code::STOPPED_COMPRESSED as f64),
        ("STOPPED_ENERGY_GAIN", code::STOPPED_ENERGY_GAIN as f64),
        ("STOPPED_AT_EVENTS", code::STOPPED_AT_EVENTS as f64),
        ("EV_LIFT_OFF", atwood::gpu::step::events::LIFT_OFF as f64),
        ("EV_SNAP", atwood::gpu::step::events::SNAP as f64),
        ("EV_STOP", atwood::gpu::step::events::STOP as f64),
        ("SW_END", atwood::gpu::step::watch::END as f64),
        (
            "SW_EXCURSION_OVER",
            atwood::gpu::step::watch::EXCURSION_OVER as f64,
        ),
        ("SW_TIP", atwood::gpu::step::watch::TIP as f64),
        ("SW_REVERSED", atwood::gpu::step::watch::REVERSED as f64),
        ("SW_DECLINED", atwood::gpu::step::watch::DECLINED as f64),
        ("DERIVATIVE_SPAN", atwood::events::snap::DERIVATIVE_SPAN),
        ("HIST_LO", HIST_LO as f64),
        ("HIST_LO_NONE", HIST_LO_NONE as f64),
        ("HIST_SNAP", HIST_SNAP as f64),
        ("STEP_TAIL_TRIPS", atwood::gpu::step::STEP_TAIL_TRIPS as f64),
        ("TAIL_FOLD_TRIPS", atwood::gpu::step::TAIL_FOLD_TRIPS as f64),
        ("CLOCK_TRIPS", atwood::gpu::step::CLOCK_TRIPS as f64),
        ("CLOCK_FIT_TRIPS", atwood::gpu::step::CLOCK_FIT_TRIPS as f64),
        ("MAX_CHUNKS", atwood::gpu::step::MAX_CHUNKS as f64),
    ] {
        assert_eq!(value(name), cpu, "{name}");
    }
    // The series bits (`Output::mask`), the scalar ones together, and the scalar record.
    use atwood::scene::{Output, Series};
    let mut scalars = Output::default();
    for (k, s) in Series::ALL.into_iter().enumerate() {
        let name = format!("SERIES_{}", s.name().to_uppercase());
        assert_eq!(value(&name), (1u32 << k) as f64, "{name}");
    }
    for s in atwood::events::series::scalar_series() {
        scalars.request(s);
    }
    assert_eq!(value("SERIES_SCALARS"), scalars.mask() as f64);
    assert_eq!(
        value("SER_SCALAR_WORDS"),
        atwood::gpu::step::SER_SCALAR_WORDS as f64
    );
}

/// The workgroup-size rule (docs/gpu.md, "Choosing the workgroup size"): the largest size
/// whose batch stays within the resident invocations and leaves each invocation enough rows,
/// and 64 otherwise; the sweep of 4096 runs at 1000 per L takes 64.
#[test]
fn the_workgroup_size_rule_takes_the_largest_size_that_fits() {
    use atwood::gpu::step::{
        MIN_ROWS_PER_INVOCATION, RESIDENT_INVOCATIONS, WORKGROUP_SIZES, workgroup_size_rule,
    };
    assert_eq!(workgroup_size_rule(4096, 2500), 64);
    assert_eq!(workgroup_size_rule(64, 2500), 256);
    assert_eq!(workgroup_size_rule(512, 2500), 128);
    assert_eq!(workgroup_size_rule(64, 1500), 128);
    assert_eq!(workgroup_size_rule(64, 500), 64);
    assert_eq!(workgroup_size_rule(1, 100), 64);
    let fits = |runs: usize, rows: usize, w: u32| {
        runs * w as usize <= RESIDENT_INVOCATIONS && rows >= MIN_ROWS_PER_INVOCATION * w as usize
    };
    for runs in [
        1, 7, 64, 263, 264, 527, 528, 1000, 1056, 1057, 4096, 100_000,
    ] {
        for rows in [1, 100, 511, 512, 1023, 1024, 2047, 2048, 2500, 10_000] {
            let w = workgroup_size_rule(runs, rows);
            assert!(
                w == 64 || fits(runs, rows, w),
                "{runs} runs, {rows} rows: {w}"
            );
            assert!(
                WORKGROUP_SIZES
                    .iter()
                    .all(|&v| v <= w || !fits(runs, rows, v)),
                "{runs} runs, {rows} rows: {w} is not the largest that fits"
            );
        }
    }
}

#[test]
fn partition_leaves_every_chunk_interior_rows() {
    use atwood::gpu::step::partition_into;
    let interior = |n: usize, (nc, b): (u32, u32), what: &str| {
        let (nc, b) = (nc as usize, b as usize);
        assert!((1..=64).contains(&nc), "n = {n}, {what}: {nc} chunks");
        for c in 0..nc {
            let end = if c + 1 == nc { n } else { (c + 1) * b - 1 };
            assert!(
                end > c * b,
                "n = {n}, {what}: chunk {c} of {nc} (rows {b}) is empty"
            );
        }
    };
    for n in 2..=6000usize {
        interior(n, partition(n), "the rule");
    }
    // The override of `bench --gpu --chunks`: at most the count asked for, never an empty chunk.
    for n in (2..=3000usize).step_by(7) {
        for k in [0, 1, 2, 5, 16, 64, 65, 1000] {
            let p = partition_into(n, k);
            assert!(p.0 as usize <= k.clamp(1, 64), "n = {n}, k = {k}: {p:?}");
            interior(n, p, &format!("at most {k}"));
        }
    }
    // About sqrt(n) chunks, all 64 for the meshes of the sweeps.
    assert_eq!(partition(5000).0, 64);
}

/// The chunk count of the partitioned solve (`GpuContext::set_chunks`, swept by `atwood bench
/// --gpu --chunks`) moves a run by round-off only: the runs with 3 chunks and with the rule's
/// agree within the device check's tolerances, and the override is applied.
#[test]
fn the_chunk_count_changes_runs_by_round_off_only() {
    let Some(ctx) = context() else { return };
    let scenes: Vec<Scene> = scenes(40, 1.6).into_iter().take(2).collect();
    let rule = summaries_on(&ctx, &scenes);
    ctx.set_chunks(Some(3));
    assert_eq!(ctx.chunks(), Some(3));
    let three = summaries_on(&ctx, &scenes);
    ctx.set_chunks(None);
    for ((a, _), (b, _)) in rule.iter().zip(&three) {
        let d = atwood::report::gpu_check::run_differences(a, b);
        assert!(d.is_empty(), "{d:#?}");
    }
    // The rule's partition has more than 3 chunks here, and the solve rounds differently with
    // 3: the runs are not the same bit for bit (so the override was applied).
    let n = atwood::gpu::step::node_count(&scenes[0]) - 1;
    assert!(partition(n).0 > 3, "{n} rows");
    let bits = |s: &RunSummary| {
        (
            s.dt_min.to_bits(),
            s.max_tension.to_bits(),
            s.t_lo.map(f64::to_bits),
        )
    };
    assert!(
        rule.iter()
            .zip(&three)
            .any(|((a, _), (b, _))| bits(a) != bits(b)),
        "3 chunks computed the rule's runs bit for bit"
    );
}

/// The workgroup size (`GpuContext::set_workgroup_size`, swept by `atwood bench --gpu
/// --workgroup-sizes`) moves a run by round-off only, in its sums. Where a run has fewer rows
/// than 64 invocations handle twice (40 per L: about 100 rows), each sum adds its terms in the
/// same order at 64, 128 and 256 invocations (the first block's rows, then each further
/// block's, then the tree over 64 rows), and the runs are the same bit for bit. At 110 per L
/// (about 280 rows) an invocation of 64 sums several rows before the tree does: the runs at
/// 256 agree with those at 64 within the device check's tolerances, but not bit for bit (so
/// the size was applied). The positions do not depend on it (`long_runs_stay_within_the_
/// software_loop_limit`). A size the kernel is not compiled for is refused.
#[test]
fn the_workgroup_size_changes_runs_by_round_off_only() {
    let Some(ctx) = context() else { return };
    let at = |wg: u32, scenes: &[Scene]| {
        ctx.set_workgroup_size(Some(wg)).unwrap();
        assert_eq!(ctx.batch_workgroup_size(scenes), wg);
        let got = summaries_on(&ctx, scenes);
        ctx.set_workgroup_size(None).unwrap();
        got
    };
    let small: Vec<Scene> = scenes(40, 1.6).into_iter().take(2).collect();
    assert_eq!(
        ctx.batch_workgroup_size(&small),
        64,
        "the software adapter's size"
    );
    let base = summaries_on(&ctx, &small);
    assert_same_runs(base.clone(), at(128, &small));
    assert_same_runs(base, at(256, &small));

    let mut larger = Scene::with_defaults(0.5 / PI, 0.0, 110);
    larger.t_end = 0.9;
    let larger = [larger];
    let n = atwood::gpu::step::node_count(&larger[0]) - 1;
    assert!(n > 256, "{n} rows");
    let (a, b) = (&at(64, &larger)[0].0, &at(256, &larger)[0].0);
    let d = atwood::report::gpu_check::run_differences(a, b);
    assert!(d.is_empty(), "{d:#?}");
    assert_eq!((a.status, a.steps), (b.status, b.steps));
    assert!(a.t_lo.is_some(), "the run lifts off: {a:?}");
    let bits = |s: &RunSummary| (s.t_lo.map(f64::to_bits), s.energy_balance.map(f64::to_bits));
    assert_ne!(
        bits(a),
        bits(b),
        "256 invocations computed the run at 64 bit for bit"
    );

    let e = ctx.set_workgroup_size(Some(96)).unwrap_err().to_string();
    assert!(e.contains("96") && e.contains("[64, 128, 256]"), "{e}");
}

/// The four scenes of the verification: pi2 in {1/(2 pi), 0.5}, pi3 in {0, 1}.
fn scenes(segments_per_length: u32, t_end: f64) -> Vec<Scene> {
    let mut out = Vec::new();
    for pi2 in [1.0 / (2.0 * PI), 0.5] {
        for pi3 in [0.0, 1.0] {
            let mut s = Scene::with_defaults(pi2, pi3, segments_per_length);
            s.t_end = t_end;
            out.push(s);
        }
    }
    out
}

/// Node-by-node agreement after [`NODE_STEPS`] steps. Both paths take the same steps with the
/// same formulas; they differ in round-off only: the partitioned solve eliminates in another
/// order than the CPU's two fronts, and the kernel's Newton refactorises where the CPU takes
/// chord steps (both stop at the 64 eps round-off tolerance). The arrivals' impacts amplify
/// such differences from step to step: measured after 200 steps at 40 segments per L (the
/// CPU taking the kernel's step sizes), at most 1.1e-12 (positions, units of L) and 1.4e-10
/// (velocities, units of sqrt(a L)). The tolerances leave a factor of about 100.
const NODE_POSITION_ATOL: f64 = 1e-10;
const NODE_VELOCITY_ATOL: f64 = 1e-8;
/// Forces (units of rho a L) relative to the largest tension. The multipliers are fixed by
/// the Newton stop on the lengths (round-off floor 64 eps |x| / ds) times the inverse of the
/// constraint Jacobian, whose norm grows like n^2: Newton and chord iterates stopping at the
/// same length residual leave the forces further apart than the positions. Measured 3e-10 to
/// 9e-10 (pi3 = 0) and 4e-9 to 1.1e-8 (pi3 = 1) after 200 steps at 40 per L.
pub(crate) const NODE_FORCE_RTOL: f64 = 1e-6;
/// Steps: past lift-off for every scene (about 0.8 at 40 per L), across several dispatches.
const NODE_STEPS: u32 = 200;

/// Worse of two differences: the larger, or NaN if either is (`f64::max` drops a NaN, which
/// would let a comparison pass on a NaN state).
fn worse(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// Largest differences between the device's nodes and the CPU stepper's: positions,
/// velocities, and forces over the largest tension (the state's constraint forces and those
/// the last step applied; NaN if any value is NaN on either side); the contact flags must
/// agree.
fn node_differences(nodes: &[GpuNode], cpu: &Stepper) -> [f64; 3] {
    let t_max = cpu.tension_range_obs.1;
    let mut d = [0.0f64; 3];
    for (i, nd) in nodes.iter().enumerate() {
        let g = |f: usize| Vec2::new(nd.vec[f][0], nd.vec[f][1]);
        d[0] = worse(d[0], (g(field::X) - cpu.x[i]).norm());
        d[1] = worse(d[1], (g(field::V) - cpu.v[i]).norm());
        if i + 1 < nodes.len() {
            d[2] = worse(d[2], (g(field::F_OBS) - cpu.forces_now()[i]).norm() / t_max);
            d[2] = worse(d[2], (g(field::F_WORK) - cpu.force_work[i]).norm() / t_max);
            assert_eq!(nd.flags[0] != 0, cpu.contact[i], "contact of node {i}");
            assert_eq!(nd.flags[3], cpu.slip(i) as u32, "slip of node {i}");
        }
    }
    d
}

/// The node comparison fails on a NaN anywhere, not only on a large difference.
#[test]
fn the_node_comparison_fails_on_a_nan() {
    let scene = Scene::with_defaults(0.5, 0.0, 20);
    let chain = initial_chain(scene.pi2, scene.pulled_length, scene.segments_per_length).unwrap();
    let mut cpu = Stepper::new(chain.x.clone(), chain.ds, scene.pi2, scene.pi3);
    // One step, so that the forces (compared over the largest tension) are not zero.
    cpu.step(1e-3).unwrap();
    let mut nodes: Vec<GpuNode> = (0..cpu.n_nodes())
        .map(|i| {
            let mut nd: GpuNode = bytemuck::Zeroable::zeroed();
            nd.vec[field::X] = [cpu.x[i].x, cpu.x[i].y];
            nd.vec[field::V] = [cpu.v[i].x, cpu.v[i].y];
            if i + 1 < cpu.n_nodes() {
                let (f, w) = (cpu.forces_now()[i], cpu.force_work[i]);
                nd.vec[field::F_OBS] = [f.x, f.y];
                nd.vec[field::F_WORK] = [w.x, w.y];
                nd.flags[0] = cpu.contact[i] as u32;
            }
            nd
        })
        .collect();
    assert_eq!(node_differences(&nodes, &cpu), [0.0; 3]);
    nodes[7].vec[field::V][1] = f64::NAN;
    let [dx, dv, df] = node_differences(&nodes, &cpu);
    assert_eq!((dx, df), (0.0, 0.0));
    assert!(dv.is_nan() && dv.partial_cmp(&NODE_VELOCITY_ATOL).is_none());
    assert!(worse(f64::NAN, 0.0).is_nan() && worse(0.0, f64::NAN).is_nan());
}

#[test]
fn step_kernel_matches_the_cpu_stepper_node_by_node() {
    let Some(ctx) = context() else { return };
    for scene in scenes(40, 2.0) {
        compare_node_by_node(&ctx, &scene);
    }
}

/// [`NODE_STEPS`] steps of `scene` on the device and on the CPU stepper (taking the device's
/// steps), then every node compared.
fn compare_node_by_node(ctx: &atwood::gpu::GpuContext, scene: &Scene) {
    let run = ctx.step_run(scene, NODE_STEPS).unwrap();
    let (nodes, st, samples) = (run.nodes, run.state, run.samples);
    assert_eq!(st.steps, NODE_STEPS, "{scene:?}: {st:?}");
    assert_eq!(samples.len(), NODE_STEPS as usize);
    let chain = initial_chain(scene.pi2, scene.pulled_length, scene.segments_per_length).unwrap();
    let mut cpu = Stepper::for_scene(scene, &chain);
    let bound = (1.0 + scene.pi3) * (chain.x.len() - 1) as f64 * chain.ds;
    let mut prev = None;
    for (k, s) in samples.iter().enumerate() {
        // The step-size rule reads the forces, which agree to NODE_FORCE_RTOL; the CPU then
        // takes the kernel's step, so that the states compare the steps themselves.
        let h = next_dt(&cpu, scene, bound, prev);
        assert!(
            (s.h - h).abs() <= NODE_FORCE_RTOL * h,
            "step {k}: h {} vs {h}",
            s.h
        );
        cpu.step(s.h).unwrap();
        prev = Some(s.h);
    }
    let [dx, dv, df] = node_differences(&nodes, &cpu);
    eprintln!(
        "pi2 {:.4} pi3 {} pi1 {}: t = {:.4}, max |dx| {dx:.1e}, |dv| {dv:.1e}, |dF|/T_max {df:.1e}",
        scene.pi2, scene.pi3, scene.mass_ratio, cpu.t
    );
    assert_eq!(st.t, cpu.t, "the same steps give the same time");
    assert!(dx <= NODE_POSITION_ATOL, "positions differ by {dx:e}");
    assert!(dv <= NODE_VELOCITY_ATOL, "velocities differ by {dv:e}");
    assert!(df <= NODE_FORCE_RTOL, "forces differ by {df:e} of T_max");
}

/// A falling mass at the pulled end (`drive.mass_ratio`) on the device: node by node after
/// [`NODE_STEPS`] steps, the pulled end included, at the node tolerances; and whole runs of both
/// schemes, to the snap where they snap, at the device check's tolerances, their lift-off
/// fitted in the mass's clock on both sides.
#[test]
fn a_falling_mass_on_the_gpu_matches_the_cpu() {
    use atwood::scene::Scheme;
    let Some(ctx) = context() else { return };
    for (i, pi1) in [0.05, 0.3].into_iter().enumerate() {
        let scene = Scene {
            mass_ratio: pi1,
            ..scenes(40, 2.0)[i + 1]
        };
        compare_node_by_node(&ctx, &scene);
    }
    let mut runs = Vec::new();
    for scheme in [Scheme::Shake, Scheme::FastProjection] {
        for (pi3, pi1) in [(0.0, 0.05), (1.0, 0.3)] {
            runs.push(Scene {
                scheme,
                mass_ratio: pi1,
                ..Scene::with_defaults(1.0 / (2.0 * PI), pi3, 60)
            });
        }
    }
    let gpu = summaries_on(&ctx, &runs);
    let mut snapped = 0;
    for (scene, (g, _)) in runs.iter().zip(gpu) {
        let c = run_scene(scene);
        eprintln!(
            "{:?} pi3 {} pi1 {}: {} / {}, t_lo {:?} / {:?} (exact {})",
            scene.scheme,
            scene.pi3,
            scene.mass_ratio,
            c.status_reason,
            g.status_reason,
            c.t_lo,
            g.t_lo,
            c.t_lo_theory
        );
        let d = atwood::report::gpu_check::run_differences(&c, &g);
        assert!(d.is_empty(), "{scene:?}: {d:#?}");
        assert_eq!(g.mass_ratio, scene.mass_ratio);
        assert!(c.t_lo_rel_err.expect("the runs lift off").abs() < 1e-2);
        snapped += c.t_star.is_some() as usize;
    }
    assert!(snapped >= 1, "no run snapped");
}

/// The lift-off of the stiffest rod of [`a_rod_with_bending_on_the_gpu_matches_the_cpu`],
/// whose fit is ill-conditioned (see there): 40 times the measured 2.7e-8.
const STIFF_ROD_LO_RTOL: f64 = 1e-6;

/// Bending stiffness (`chain.bending`) on the device: node by node after [`NODE_STEPS`]
/// steps at the node tolerances (with a falling mass too, whose end feels the bending force);
/// and whole runs of both schemes, with and without gravity, at the device check's
/// tolerances: the step rule's bending wave, the energy ledger's bending terms, a rod's
/// compression and, for the stiffest (`1e-2`), its resolved peak (no fit window: the
/// regularised peak, found on the host from the device's history).
#[test]
fn a_rod_with_bending_on_the_gpu_matches_the_cpu() {
    use atwood::scene::Scheme;
    let Some(ctx) = context() else { return };
    for (i, (b, pi1)) in [(1e-4, 0.0), (1e-3, 0.1)].into_iter().enumerate() {
        let scene = Scene {
            bending: b,
            mass_ratio: pi1,
            ..scenes(40, 2.0)[i + 1]
        };
        compare_node_by_node(&ctx, &scene);
    }
    let mut runs = Vec::new();
    for scheme in [Scheme::Shake, Scheme::FastProjection] {
        for (pi3, b) in [(0.0, 1e-4), (1.0, 1e-3)] {
            runs.push(Scene {
                scheme,
                bending: b,
                t_end: 1.6,
                ..Scene::with_defaults(1.0 / (2.0 * PI), pi3, 60)
            });
        }
    }
    runs.push(Scene {
        bending: 1e-2,
        t_end: 1.6,
        ..Scene::with_defaults(1.0 / (2.0 * PI), 0.0, 60)
    });
    let gpu = summaries_on(&ctx, &runs);
    let mut resolved = 0;
    for (scene, (g, _)) in runs.iter().zip(gpu) {
        let c = run_scene(scene);
        eprintln!(
            "{:?} pi3 {} B {}: {} / {}, t_kpeak {:?} / {:?}, E {:?} / {:?}",
            scene.scheme,
            scene.pi3,
            scene.bending,
            c.status_reason,
            g.status_reason,
            c.t_kpeak,
            g.t_kpeak,
            c.energy_balance,
            g.energy_balance
        );
        let mut d = atwood::report::gpu_check::run_differences(&c, &g);
        if scene.bending >= 1e-2 {
            // The stiff rod's pressure at C is far from the string's quadratic in t (its
            // lift-off, 0.949, is not the string's 0.816): the rule's fit is ill-conditioned
            // there and turns the node-level differences (1e-9 of the forces) into 2.7e-8 of
            // t_lo, 5.9e-9 of s_c_lo. Those two are compared at STIFF_ROD_LO_RTOL instead.
            d.retain(|l| !(l.starts_with("t_lo:") || l.starts_with("s_c_lo:")));
            for (a, b) in [(c.t_lo, g.t_lo), (c.s_c_lo, g.s_c_lo)] {
                let (a, b) = (a.expect("measured"), b.expect("measured"));
                assert!(
                    (a - b).abs() <= STIFF_ROD_LO_RTOL * a.abs(),
                    "{a} against {b}"
                );
            }
        }
        assert!(d.is_empty(), "{scene:?}: {d:#?}");
        assert_eq!(g.bending, scene.bending);
        assert_eq!(g.t_compress.is_some(), c.t_compress.is_some());
        if c.alpha_window.is_none() && c.t_kpeak.is_some() {
            assert!(g.alpha_window.is_none() && g.t_kpeak.is_some(), "{g:?}");
            resolved += 1;
        }
    }
    assert!(resolved >= 1, "no run found a resolved peak");
}

/// Coulomb friction on the pulley (`contact.friction`) on the device: node by node after
/// [`NODE_STEPS`] steps at the node tolerances, each node's slip the CPU's (a prescribed pull,
/// and a falling mass that the friction holds at rest: its arc stuck from the first step, with
/// bending too); and whole runs at the device check's tolerances (the friction's share of the
/// work with the energy balance): sliding to the snap, a falling mass that slides, and one held.
#[test]
fn a_pulley_with_friction_on_the_gpu_matches_the_cpu() {
    let Some(ctx) = context() else { return };
    let held = |bending: f64| Scene {
        mass_ratio: 0.3,
        friction: 0.5,
        bending,
        t_end: 2.0,
        ..Scene::with_defaults(0.1, 1.0, 80)
    };
    for scene in [
        Scene {
            friction: 0.1,
            ..scenes(40, 2.0)[3]
        },
        held(0.0),
        held(1e-4),
    ] {
        compare_node_by_node(&ctx, &scene);
    }
    let runs = [(0.0, 0.1, 1.6), (0.1, 0.15, 1.6), (0.3, 0.5, 0.6)].map(|(pi1, mu, t_end)| Scene {
        mass_ratio: pi1,
        friction: mu,
        t_end,
        ..Scene::with_defaults(if pi1 > 0.2 { 0.1 } else { 1.0 / (2.0 * PI) }, 1.0, 60)
    });
    let gpu = summaries_on(&ctx, &runs);
    let mut stuck = 0;
    for (scene, (g, _)) in runs.iter().zip(gpu) {
        let c = run_scene(scene);
        eprintln!(
            "pi1 {} mu {}: {} / {}, t_lo {:?} / {:?}, loss {:?} / {:?}",
            scene.mass_ratio,
            scene.friction,
            c.status_reason,
            g.status_reason,
            c.t_lo,
            g.t_lo,
            c.friction_loss,
            g.friction_loss
        );
        let d = atwood::report::gpu_check::run_differences(&c, &g);
        assert!(d.is_empty(), "{scene:?}: {d:#?}");
        assert_eq!(g.friction, scene.friction);
        if c.t_lo_theory.is_nan() {
            stuck += 1;
        } else {
            assert!(g.friction_loss.is_some_and(|l| l > 0.0), "{g:?}");
        }
    }
    assert_eq!(stuck, 1, "the held chain");
}

/// The device's bookkeeping (`book_step`) is the twin of `RunRecord`'s per-step calls: fed
/// the same per-step values (the trace), the host's ledger gives the same totals. Same
/// numbers added in the same order, so equal up to fused multiply-adds on the device.
const BOOK_RTOL: f64 = 1e-13;
/// The lift-off fit's sums are taken in another order on the device (strided, then a tree):
/// the normal equations differ in the last bits, the root by their condition number
/// (measured up to 2.2e-15 on t_lo, 2e-15 on dP_C/dt at 40 per L).
const LO_FIT_TWIN_RTOL: f64 = 1e-13;

fn rel_lo(a: f64, b: f64) -> bool {
    (a - b).abs() <= LO_FIT_TWIN_RTOL * a.abs()
}

#[test]
fn the_device_books_each_step_as_the_cpu_record_does() {
    use atwood::events::liftoff::LiftOffDetector;
    use atwood::gpu::step::SAMPLE_PC_VALID;
    use atwood::summary::record::{ENERGY_CHECK_INTERVAL, EnergyLedger, rest_energy};
    let Some(ctx) = context() else { return };
    let scene = &scenes(40, 2.0)[3];
    let chain = initial_chain(scene.pi2, scene.pulled_length, scene.segments_per_length).unwrap();
    let e0 = rest_energy(&chain, scene.pi3, scene.bending);
    // The energy at rest lowered by `shift`: a shift of 1 makes the first check a large gain.
    for shift in [0.0, 1.0] {
        let run = ctx
            .step_run_with(scene, NODE_STEPS, &|p| p.e0 = e0 - shift)
            .unwrap();
        let (b, st) = (run.book, run.state);
        let mut ledger = EnergyLedger::new(e0 - shift);
        let (mut t_min, mut t_max) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut dt_min, mut dt_max, mut iters) = (f64::INFINITY, 0.0f64, 0u32);
        let mut gain_at = None;
        let mut lo = LiftOffDetector::new(scene.pi2, chain.ds, scene.pi3 > 0.0, chain.i_contact);
        for (k, s) in run.samples.iter().enumerate() {
            let p_c = (s.flags & SAMPLE_PC_VALID != 0).then_some(s.p_c);
            lo.observe_sample(s.t, p_c, s.s_c);
            (dt_min, dt_max) = (dt_min.min(s.h), dt_max.max(s.h));
            iters += s.newton_iters;
            t_min = t_min.min(s.t_min);
            t_max = t_max.max(s.t_max);
            ledger.book_power(s.t, s.power);
            let steps = k as u64 + 1;
            if ledger.work_in() > 0.0
                && steps.is_multiple_of(ENERGY_CHECK_INTERVAL)
                && let Some(g) = ledger.check(s.energy)
            {
                gain_at = Some((steps, s.t, g));
                break;
            }
        }
        let rel = |a: f64, b: f64| (a - b).abs() <= BOOK_RTOL * a.abs();
        assert!(
            rel(b.work_in, ledger.work_in()),
            "{} {}",
            b.work_in,
            ledger.work_in()
        );
        assert!(rel(b.balance, ledger.balance().unwrap()));
        assert_eq!(
            (b.dt_min, b.dt_max, b.newton_total),
            (dt_min, dt_max, iters)
        );
        assert_eq!((b.t_min, b.t_max), (t_min, t_max));
        // The lift-off fit on the device, against the CPU's on the same samples (sums in
        // another order: LO_FIT_TWIN_RTOL).
        lo.finish();
        match (b.lift_off(), lo.first_negative()) {
            (None, None) => assert_eq!(shift, 1.0, "lifted within {NODE_STEPS} steps"),
            (Some((tx, dev)), Some(host_tx)) => {
                assert_eq!(tx, host_tx);
                let (d, h) = (dev.unwrap(), lo.result().unwrap());
                eprintln!(
                    "lift-off device/host: t_lo {:.1e}, s_c {:.1e}, dp/dt {:.1e}",
                    d.t_lo / h.t_lo - 1.0,
                    d.s_c_lo / h.s_c_lo - 1.0,
                    d.dp_dt / h.dp_dt - 1.0
                );
                assert!(
                    rel_lo(d.t_lo, h.t_lo) && rel_lo(d.s_c_lo, h.s_c_lo),
                    "{d:?} {h:?}"
                );
                assert!(rel_lo(d.dp_dt, h.dp_dt), "{d:?} {h:?}");
                assert_eq!(d.window, h.window);
            }
            (d, h) => panic!("device {d:?}, host {h:?}"),
        }
        match gain_at {
            None => {
                assert_eq!(shift, 0.0);
                assert_eq!(st.steps, NODE_STEPS);
                assert_eq!(st.status, code::RUNNING);
            }
            Some((steps, t, g)) => {
                // The device stops at the step of the check, as the CPU loop does.
                assert_eq!(shift, 1.0);
                assert_eq!(st.status, code::STOPPED_ENERGY_GAIN);
                assert_eq!(st.steps as u64, steps);
                assert_eq!(b.event_time, t);
                assert!(rel(b.event_value, g), "{} {g}", b.event_value);
            }
        }
    }
}

/// The blow-up fits on the device (`snap_fit`) against the CPU path's (`SnapDetector::finish`)
/// on the same history: ln and exp from arithmetic, the cubic's normal equations summed in the
/// CPU's order and solved by Gaussian elimination with partial pivoting as on the CPU
/// (`lsq_solve`, kernels/common.wgsl), the line fits' sums in another order. Measured at 40
/// per L on the four scenes to t = 1.6: up to 2.2e-16 on the Kbar values, t_kpeak and
/// t_reversal equal, 4.4e-14 on t*, 3.7e-13 on alpha (8e-14 on beta and the local exponents).
/// The tolerance leaves a factor of about 25 over alpha's.
const SNAP_FIT_TWIN_RTOL: f64 = 1e-11;

/// Every number of two summaries, key by key (`alpha_local` entry by entry), as
/// `(key, a, b)`.
fn numbers(a: &RunSummary, b: &RunSummary) -> Vec<(String, f64, f64)> {
    fn walk(
        key: &str,
        a: &serde_json::Value,
        b: &serde_json::Value,
        out: &mut Vec<(String, f64, f64)>,
    ) {
        use serde_json::Value::*;
        match (a, b) {
            (Number(x), Number(y)) => {
                out.push((key.to_string(), x.as_f64().unwrap(), y.as_f64().unwrap()))
            }
            (Array(x), Array(y)) => {
                assert_eq!(x.len(), y.len(), "{key}: lengths");
                for (u, v) in x.iter().zip(y) {
                    walk(key, u, v, out);
                }
            }
            (Object(x), Object(y)) => {
                for (k, u) in x {
                    walk(k, u, &y[k], out);
                }
            }
            _ => assert_eq!(a, b, "{key}"),
        }
    }
    let mut out = Vec::new();
    walk(
        "",
        &serde_json::to_value(a).unwrap(),
        &serde_json::to_value(b).unwrap(),
        &mut out,
    );
    out
}

/// A history buffer too small for a dispatch: the device waits for the host to empty it and
/// the host then makes the fits (lift-off and blow-up) from the history it read; with the
/// default buffer the device makes them. Everything else is the same computation: equal.
#[test]
fn the_fits_on_the_device_match_the_fits_on_the_host() {
    let Some(ctx) = context() else { return };
    let scenes = scenes(40, 1.6);
    let mut runs: Vec<Vec<Option<RunSummary>>> = Vec::new();
    for (cap, on_device) in [
        (atwood::gpu::step::default_hist_cap(&scenes), true),
        (5, false),
    ] {
        let mut out = vec![None; scenes.len()];
        let counts = ctx
            .run_scenes_with(
                &scenes,
                16,
                cap,
                StepVariant::default(),
                &mut |i, s, _| out[i] = Some(s),
                &|| false,
            )
            .unwrap();
        // Every run lifts off: each is fitted on one side.
        let (device, host) = if on_device { (4, 0) } else { (0, 4) };
        assert_eq!((counts.device, counts.host), (device, host), "cap {cap}");
        runs.push(out);
    }
    let lift_off = ["t_lo", "t_lo_rel_err", "s_c_lo", "s_c_lo_rel_err"];
    let snap = [
        "t_star",
        "alpha",
        "alpha_window_kbar",
        "t_star_p8",
        "alpha_p8",
        "t_kpeak",
        "kbar_peak",
        "alpha_local",
        "beta",
    ];
    let mut worst = std::collections::BTreeMap::<String, f64>::new();
    for (dev, host) in runs[0].iter().zip(&runs[1]) {
        let (dev, host) = (dev.as_ref().unwrap(), host.as_ref().unwrap());
        for (key, d, h) in numbers(dev, host) {
            let diff = (d - h).abs() / h.abs().max(f64::MIN_POSITIVE);
            let tol = if key == "wall_s" {
                continue;
            } else if lift_off.contains(&key.as_str()) {
                // The error fields are differences of order 1e-3: relative to t_lo.
                LO_FIT_TWIN_RTOL * if key.ends_with("rel_err") { 1e3 } else { 1.0 }
            } else if snap.contains(&key.as_str()) {
                SNAP_FIT_TWIN_RTOL
            } else {
                0.0
            };
            assert!(
                diff <= tol || d == h,
                "{key}: device {d} host {h} ({diff:.1e})"
            );
            let w = worst.entry(key).or_insert(0.0);
            *w = w.max(diff);
        }
    }
    eprintln!("device fits / host fits, largest relative differences: {worst:?}");
    // The comparison covers every part of the fits.
    let all = || runs[0].iter().map(|s| s.as_ref().unwrap());
    assert!(all().any(|s| s.t_star.is_some() && s.t_star_p8.is_some() && s.beta.is_some()));
    assert!(all().any(|s| !s.alpha_local.is_empty()));
    assert!(all().any(|s| s.t_kpeak.is_some()));
    assert!(all().any(|s| s.t_reversal.is_some()));
}

/// A mesh whose steps take many loop trips: on lavapipe (65535 trips per invocation per
/// dispatch, see `SOFTWARE_TRIP_BUDGET`) 300 steps need several dispatches, each ended before
/// the limit. Before dispatches were cut by trips this run went wrong at the 55th step.
#[test]
fn long_runs_stay_within_the_software_loop_limit() {
    use atwood::gpu::step::{SOFTWARE_TRIP_BUDGET, worst_step_trips};
    let Some(ctx) = context() else { return };
    let scene = Scene::with_defaults(1.0, 1.0 / 7.0, 200);
    let chain = initial_chain(scene.pi2, scene.pulled_length, scene.segments_per_length).unwrap();
    let n = chain.x.len() - 1;
    let steps = 300;
    // At every workgroup size a worst-case step fits one dispatch of the software adapter at
    // this mesh (the trip bound's fixed loops grow with the size, its node loops shrink).
    for wg in atwood::gpu::step::WORKGROUP_SIZES {
        assert!(
            worst_step_trips(n, 602, wg) < SOFTWARE_TRIP_BUDGET,
            "{wg}: {}",
            worst_step_trips(n, 602, wg)
        );
        ctx.set_workgroup_size(Some(wg)).unwrap();
        let run = ctx.step_run(&scene, steps);
        ctx.set_workgroup_size(None).unwrap();
        let run = run.unwrap();
        let (nodes, st, samples) = (run.nodes, run.state, run.samples);
        assert_eq!(st.steps, steps, "{wg}: {st:?}");
        let mut cpu = Stepper::new(chain.x.clone(), chain.ds, scene.pi2, scene.pi3);
        for s in &samples {
            cpu.step(s.h).unwrap();
        }
        let dx = nodes
            .iter()
            .zip(&cpu.x)
            .map(|(nd, c)| (Vec2::new(nd.vec[field::X][0], nd.vec[field::X][1]) - c).norm())
            .fold(0.0f64, worse);
        eprintln!(
            "{wg} invocations, {} nodes, {steps} steps: max |dx| {dx:.1e}",
            nodes.len()
        );
        assert!(dx <= NODE_POSITION_ATOL, "{wg}: positions differ by {dx:e}");
    }
}

/// One workgroup handles any mesh whose nodes fit one storage binding (workgroup memory does
/// not grow with the mesh); a larger run is refused before anything runs, with both numbers.
#[test]
fn a_run_beyond_the_binding_limit_is_refused() {
    use atwood::gpu::step::node_count;
    let Some(ctx) = context() else { return };
    let limit = ctx.adapter.max_storage_binding;
    // The largest of a run's buffers: its node planes.
    let node_bytes = plane::NODE_PLANE_BYTES as u64;
    // About 540 000 nodes (250 000 segments per L): above lavapipe's 128 MiB, within the
    // scene's 2 000 000-node limit. Adapters with larger bindings would run it: skip there.
    let scene = Scene::with_defaults(0.05, 0.0, 250_000);
    let nodes = node_count(&scene) as u64;
    if nodes * node_bytes <= limit {
        eprintln!("skipping: {nodes} nodes fit this adapter's {limit}-byte binding");
        return;
    }
    let started = std::time::Instant::now();
    let e = ctx
        .run_scenes(
            &[scene],
            64,
            &mut |_, _, _| panic!("no run may finish"),
            &|| false,
        )
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("binding limit") && e.contains(&nodes.to_string()),
        "{e}"
    );
    assert!(started.elapsed().as_secs() < 30, "refused before running");
}

// Whole runs, GPU against CPU: the tolerances of the device check, with how they were chosen,
// are in src/report/gpu_check.rs.
use atwood::report::gpu_check::{RUN_T_LO_RTOL, RUN_T_STAR_RTOL};

fn close(a: Option<f64>, b: Option<f64>, rtol: f64, what: &str) {
    match (a, b) {
        (Some(a), Some(b)) => assert!(
            (a - b).abs() <= rtol * a.abs(),
            "{what}: cpu {a} gpu {b} ({:.1e})",
            (a - b).abs() / a.abs()
        ),
        (None, None) => {}
        _ => panic!("{what}: cpu {a:?} gpu {b:?}"),
    }
}

#[test]
fn gpu_runs_match_cpu_runs() {
    let Some(ctx) = context() else { return };
    // Each scene twice: ending at its events (after the snap: the host asks the fit, as the
    // CPU loop does), and to t = 2, past the snap; and one that compresses before lift-off
    // (the device stops then).
    let slack = Scene {
        t_end: 2.0,
        ..Scene::with_defaults(0.0928, 2.5, 60)
    };
    let scenes: Vec<Scene> = scenes(60, 2.0)
        .into_iter()
        .chain([slack])
        .flat_map(|s| {
            [
                s,
                Scene {
                    stop: Stop::TEnd,
                    ..s
                },
            ]
        })
        .collect();
    let mut gpu: Vec<Option<RunSummary>> = vec![None; scenes.len()];
    ctx.run_scenes(&scenes, 64, &mut |i, s, _| gpu[i] = Some(s), &|| false)
        .unwrap();
    let (mut snapped, mut compressed, mut at_events) = (0, 0, 0);
    for (scene, g) in scenes.iter().zip(gpu) {
        let g = g.expect("every run reported");
        let c = run_scene(scene);
        eprintln!(
            "pi2 {:.4} pi3 {}: {} / {}, t_lo {:?} / {:?}, t* {:?} / {:?}",
            scene.pi2,
            scene.pi3,
            c.status.as_str(),
            g.status.as_str(),
            c.t_lo,
            g.t_lo,
            c.t_star,
            g.t_star
        );
        // The comparison of the device check (`atwood bench --gpu --check`), with its named
        // tolerances (src/report/gpu_check.rs).
        let d = atwood::report::gpu_check::run_differences(&c, &g);
        assert!(d.is_empty(), "pi2 {} pi3 {}: {d:#?}", scene.pi2, scene.pi3);
        compressed += c.status_reason.contains("slack") as usize;
        at_events += (scene.stop == Stop::Events && c.t_final < scene.t_end) as usize;
        assert!(c.t_lo.is_some() || c.regime == Regime::CompressedBeforeLiftOff);
        snapped += c.t_star.is_some() as usize;
    }
    // The comparison covers the snapping diagnostics and a compression stop, not only lift-off.
    assert!(snapped >= 1, "no run snapped");
    assert!(compressed >= 1, "no run went slack");
    assert!(at_events >= 1, "no run ended at its events");
}

#[test]
fn backend_choice_follows_the_flag() {
    use atwood::engine::{Backend, BackendChoice, Engine};
    let choose = |c| {
        let (e, notice) = Engine::choose(c, Some(1)).unwrap();
        (e.backend().clone(), notice)
    };
    let (b, notice) = choose(BackendChoice::Cpu);
    assert!(matches!(b, Backend::Cpu) && notice.is_none());
    // gpu takes any adapter with f64 (software ones too); auto never takes a software adapter.
    if context().is_some() {
        let (b, notice) = choose(BackendChoice::Gpu);
        assert!(matches!(b, Backend::Gpu(_)) && notice.is_none());
    }
    match choose(BackendChoice::Auto) {
        (Backend::Gpu(ctx), None) => assert_ne!(ctx.adapter.device_type, "Cpu"),
        (Backend::Cpu, Some(notice)) => assert!(notice.starts_with("CPU path: "), "{notice}"),
        (b, n) => panic!("{b:?} {n:?}"),
    }
}

/// Largest difference of two series, relative to the largest magnitude of the first
/// (`NaN` where one has a value and the other none).
fn series_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = a
        .iter()
        .filter(|x| x.is_finite())
        .fold(0.0f64, |m, x| m.max(x.abs()))
        .max(f64::MIN_POSITIVE);
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| match (x.is_finite(), y.is_finite()) {
            (true, true) => worse(m, (x - y).abs() / scale),
            (false, false) => m,
            _ => f64::NAN,
        })
}

/// Series recorded on the GPU path against the CPU path's, every series at once. The same
/// steps give the same sample times; the values carry the node-level differences
/// (NODE_POSITION_ATOL, NODE_VELOCITY_ATOL after 200 steps) grown over the whole run and, for
/// the curvature near t*, amplified by the blow-up. Measured at 40 per L to t = 1.6 on the four
/// scenes, relative to each series' largest value: tension_max 1.8e-8 (the forces'
/// NODE_FORCE_RTOL argument), kbar 5e-10, collapse profiles 2.4e-10, shapes 7e-12, sample times
/// 1.6e-11. SERIES_RTOL leaves a factor of 50 over the largest.
const SERIES_RTOL: f64 = 1e-6;

#[test]
fn gpu_series_match_cpu_series() {
    use atwood::cpu::run::run_scene_recorded;
    use atwood::events::series::scalar_series;
    use atwood::scene::Series;
    let Some(ctx) = context() else { return };
    let mut scenes = scenes(40, 1.6);
    // And a falling mass, whose drive_accel is its own.
    scenes.push(Scene {
        mass_ratio: 0.3,
        ..scenes[1]
    });
    for s in &mut scenes {
        for x in Series::ALL {
            s.output.request(x);
        }
        s.output.interval = 0.01;
        s.output.shape_interval = 0.2;
    }
    let mut gpu = vec![None; scenes.len()];
    ctx.run_scenes(
        &scenes,
        16,
        &mut |i, s, rec| gpu[i] = Some((s, rec)),
        &|| false,
    )
    .unwrap();
    let mut worst = std::collections::BTreeMap::<&str, f64>::new();
    let mut note = |k: &'static str, d: f64| {
        assert!(d <= SERIES_RTOL, "{k}: {d:e}");
        let w = worst.entry(k).or_insert(0.0);
        *w = w.max(d);
    };
    let mut profiles = 0;
    for (scene, g) in scenes.iter().zip(gpu) {
        let (gs, grec) = g.expect("every run reported");
        let grec = grec.expect("the GPU path recorded the series");
        let (cs, crec) = run_scene_recorded(scene);
        let crec = crec.unwrap();
        assert_eq!(cs.steps, gs.steps);
        note("t", series_diff(&crec.t, &grec.t));
        for s in scalar_series() {
            let find = |r: &atwood::events::series::Recorded| {
                r.scalars.iter().find(|x| x.0 == s).unwrap().1.clone()
            };
            note(s.name(), series_diff(&find(&crec), &find(&grec)));
        }
        assert_eq!(crec.shape_t.len(), grec.shape_t.len());
        note("shape_t", series_diff(&crec.shape_t, &grec.shape_t));
        for (a, b) in crec.shape_x.iter().zip(&grec.shape_x) {
            note("shape", series_diff(a, b));
        }
        assert_eq!(crec.collapse.len(), grec.collapse.len());
        for (a, b) in crec.collapse.iter().zip(&grec.collapse) {
            note("collapse t", series_diff(&[a.t], &[b.t]));
            note(
                "collapse kbar",
                series_diff(&[a.kbar, a.s_mean], &[b.kbar, b.s_mean]),
            );
            note("collapse stilde", series_diff(&a.stilde, &b.stilde));
            note(
                "collapse kappa",
                series_diff(&a.kappa_over_kbar, &b.kappa_over_kbar),
            );
            profiles += 1;
        }
    }
    eprintln!(
        "GPU / CPU series, largest differences relative to each series' largest value: {worst:?}"
    );
    assert!(profiles > 0, "no collapse profile to compare");
}

/// Runs that end at their events stop at the CPU path's step on the device: after the fit
/// lets them end (pi2 0.25, pi3 0.5), after it sent them on to its t* (pi2 0.25, pi3 0), or
/// at t_end where there was no fit (pi2 0.1 and 0.25 with gravity); a scene asking only for
/// the lift-off ends there. With the history on the device and, forced by a 5-entry buffer,
/// read by the host (whose fits then decide).
#[test]
fn gpu_runs_end_at_their_events_as_cpu_runs_do() {
    use atwood::scene::Events;
    let Some(ctx) = context() else { return };
    let mut scenes: Vec<Scene> = [(0.1, 0.5), (0.25, 0.0), (0.25, 0.5), (0.25, 1.0)]
        .into_iter()
        .map(|(pi2, pi3)| Scene {
            t_end: 2.0,
            ..Scene::with_defaults(pi2, pi3, 60)
        })
        .collect();
    // pi2 0.25, pi3 0 again, to t_end = 1.4694: its first candidate is the step from
    // t = 1.46937, now its last, where the fit sends it on to t* = 1.509: it ends at t_end.
    scenes.push(Scene {
        t_end: 1.4694,
        ..scenes[1]
    });
    scenes.push(Scene {
        events: Events {
            lift_off: true,
            snap: false,
        },
        ..Scene::with_defaults(0.5 / PI, 0.0, 60)
    });
    let cpu: Vec<RunSummary> = scenes.iter().map(run_scene).collect();
    // The runs without a fit: pi2 0.25, pi3 1 snapped (a peak and the tip's reversal), pi2 0.1
    // compressed after lift-off with no snap after it; both go on to t_end.
    let count = |st: Status| cpu.iter().filter(|c| c.status == st).count();
    assert_eq!(
        [
            count(Status::Snapped),
            count(Status::Compressed),
            count(Status::Completed)
        ],
        [4, 1, 1],
        "{cpu:?}"
    );
    for hist_cap in [atwood::gpu::step::default_hist_cap(&scenes), 5] {
        let mut gpu: Vec<Option<RunSummary>> = vec![None; scenes.len()];
        ctx.run_scenes_with(
            &scenes,
            64,
            hist_cap,
            StepVariant::default(),
            &mut |i, s, _| gpu[i] = Some(s),
            &|| false,
        )
        .unwrap();
        for (c, g) in cpu.iter().zip(gpu) {
            let g = g.expect("every run reported");
            let what = format!("pi2 {} pi3 {} hist_cap {hist_cap}", c.pi2, c.pi3);
            assert_eq!(c.status, g.status, "{what}");
            assert_eq!(c.status_reason, g.status_reason, "{what}");
            assert_eq!(c.steps, g.steps, "{what}");
            close(Some(c.t_final), Some(g.t_final), RUN_T_STAR_RTOL, "t_final");
            close(c.t_lo, g.t_lo, RUN_T_LO_RTOL, "t_lo");
            close(c.t_star, g.t_star, RUN_T_STAR_RTOL, "t_star");
            close(c.t_reversal, g.t_reversal, RUN_T_STAR_RTOL, "t_reversal");
        }
    }
}

/// The specialised pipelines (compiled without gravity, series or the snap's history where a
/// batch needs none) compute what the general pipeline computes for the same runs, bit for
/// bit: a run asking only for the lift-off, one watching the snap, one with gravity and
/// series, run once batched by what they need and once all on the pipeline with everything.
#[test]
fn specialised_pipelines_compute_what_the_general_one_does() {
    use atwood::scene::{Events, Series};
    let Some(ctx) = context() else { return };
    let mut with_series = Scene::with_defaults(0.5, 1.0, 40);
    with_series.output.request(Series::Kbar);
    with_series.output.request(Series::Shape);
    let scenes = [
        Scene {
            events: Events {
                lift_off: true,
                snap: false,
            },
            ..Scene::with_defaults(0.5 / PI, 0.0, 40)
        },
        Scene::with_defaults(0.5, 0.0, 40),
        with_series,
    ];
    let run = |at_least: StepVariant| {
        let mut out = vec![None; scenes.len()];
        ctx.run_scenes_with(
            &scenes,
            64,
            atwood::gpu::step::default_hist_cap(&scenes),
            at_least,
            &mut |i, mut s, rec| {
                s.wall_s = 0.0;
                out[i] = Some((s, rec));
            },
            &|| false,
        )
        .unwrap();
        out
    };
    let (special, general) = (run(StepVariant::default()), run(StepVariant::ALL));
    for (a, b) in special.into_iter().zip(general) {
        let (a, b) = (a.unwrap(), b.unwrap());
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }
    // The three need three different pipelines.
    let v: std::collections::BTreeSet<_> = scenes
        .iter()
        .map(|sc| {
            StepVariant::of(&atwood::gpu::step::setup(sc, Default::default(), 64, u32::MAX).params)
        })
        .collect();
    assert_eq!(v.len(), 3, "{v:?}");
}

/// Every run's summary (without its wall time) and series, run on `ctx` at 16 steps per
/// dispatch.
fn summaries_on(
    ctx: &atwood::gpu::GpuContext,
    scenes: &[Scene],
) -> Vec<(RunSummary, Option<atwood::events::series::Recorded>)> {
    let mut out = vec![None; scenes.len()];
    ctx.run_scenes_with(
        scenes,
        16,
        atwood::gpu::step::default_hist_cap(scenes),
        StepVariant::default(),
        &mut |i, mut s, rec| {
            s.wall_s = 0.0;
            out[i] = Some((s, rec));
        },
        &|| false,
    )
    .unwrap();
    out.into_iter().map(Option::unwrap).collect()
}

/// Two computations of the same runs gave the same summaries and series, bit for bit, and
/// none of the runs went wrong.
fn assert_same_runs(
    a: Vec<(RunSummary, Option<atwood::events::series::Recorded>)>,
    b: Vec<(RunSummary, Option<atwood::events::series::Recorded>)>,
) {
    assert_eq!(a.len(), b.len());
    for (i, (a, b)) in a.into_iter().zip(b).enumerate() {
        assert!(
            a.0.status != Status::Unstable,
            "run {i} went wrong: {:?}",
            a.0
        );
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "run {i}");
    }
}

/// Three small runs (40 segments per L: a few thousand loop trips per 16-step dispatch, below
/// the software adapter's limit), one with a series; to `t_end` (or, with `None`, to their
/// events: the snap).
fn three_small_runs(t_end: Option<f64>) -> Vec<Scene> {
    let mut with_series = Scene::with_defaults(0.5, 1.0, 40);
    with_series.output.request(atwood::scene::Series::Kbar);
    [
        Scene::with_defaults(0.5 / PI, 0.0, 40),
        Scene::with_defaults(0.3, 0.5, 40),
        with_series,
    ]
    .map(|sc| Scene {
        t_end: t_end.unwrap_or(sc.t_end),
        ..sc
    })
    .to_vec()
}

/// The kernels compiled without their loop-trip counting (as for a hardware adapter) compute
/// what the counting build computes: the count and its checks only decide where a dispatch
/// ends, and these runs' dispatches stay below the software adapter's loop limit.
#[test]
fn kernels_without_trip_counting_compute_the_same_runs() {
    use atwood::gpu::GpuContext;
    let Some(counting) = context() else { return };
    let plain = GpuContext::with_trip_counting(false).expect("the same adapter opens again");
    assert_eq!(plain.trip_budget(), u32::MAX, "no budget without the count");
    assert_eq!(
        counting.counts_trips(),
        counting.adapter.device_type == "Cpu"
    );
    // To t = 1: past the lift-off (about 0.82), so the watch after it runs too.
    let scenes = three_small_runs(Some(1.0));
    let (a, b) = (
        summaries_on(&counting, &scenes),
        summaries_on(&plain, &scenes),
    );
    assert_same_runs(a, b);
}

/// Dispatches queued between readbacks (as on a hardware adapter), and the next group queued
/// before the last one is read (double-buffered), change when the host sees a run, not what it
/// computes: runs that end at their events (the host decides whether they go on), one of them
/// recording a series, give the same summaries and series (their histories stay on the
/// device). The host reads the bookkeeping of the runs found ended alone, not every run's
/// after every group.
#[test]
fn queued_dispatches_compute_the_same_runs() {
    let Some(mut ctx) = context() else { return };
    let scenes = three_small_runs(None);
    ctx.set_dispatches_per_read(1);
    ctx.set_pipelined(false);
    let one = summaries_on(&ctx, &scenes);
    ctx.set_pipelined(true);
    let before = ctx.readbacks();
    let piped = summaries_on(&ctx, &scenes);
    let after = ctx.readbacks();
    ctx.set_dispatches_per_read(3);
    let three = summaries_on(&ctx, &scenes);
    assert!(
        one.iter().any(|(s, _)| s.status == Status::Snapped),
        "a run ends at its events: {one:?}"
    );
    assert!(
        one.iter().any(|(_, rec)| rec.is_some()),
        "a run records a series"
    );
    // Each run's bookkeeping is read where it ends, and where it stops at its events and
    // goes on (a handful of times): far fewer than one per run and state readback.
    let (states, books) = (after.states - before.states, after.books - before.books);
    let runs = scenes.len() as u64;
    assert!(
        books >= runs && 4 * books < runs * states,
        "{books} books read for {runs} runs over {states} state readbacks"
    );
    assert_same_runs(one.clone(), piped);
    assert_same_runs(one, three);
}

/// Fast projection on the GPU path (twin of `Stepper::fast_projection`): the CPU path's runs,
/// status, reason and steps the same, the rest within the device check's tolerances, on the four
/// scenes with the CFL rule and one with a fixed step.
#[test]
fn fast_projection_on_the_gpu_matches_the_cpu() {
    use atwood::scene::Scheme;
    let Some(ctx) = context() else { return };
    let mut scenes: Vec<Scene> = scenes(40, 2.0)
        .into_iter()
        .map(|s| Scene {
            scheme: Scheme::FastProjection,
            ..s
        })
        .collect();
    scenes.push(Scene {
        dt: Some(2e-3),
        ..scenes[0]
    });
    let gpu = summaries_on(&ctx, &scenes);
    for (scene, (g, _)) in scenes.iter().zip(gpu) {
        let c = run_scene(scene);
        eprintln!(
            "pi2 {} pi3 {} dt {:?}: {} / {}",
            scene.pi2, scene.pi3, scene.dt, c.status_reason, g.status_reason
        );
        let d = atwood::report::gpu_check::run_differences(&c, &g);
        assert!(d.is_empty(), "{scene:?}: {d:#?}");
        assert!(c.t_lo.is_some(), "the runs lift off");
    }
}

/// A fixed step (`numerics.dt`) on the GPU path: the CPU path's runs, status, reason and steps
/// the same, the rest within the device check's tolerances. Two steps stay within the CFL limit
/// to the snap; one passes it after the lift-off (at t = 1.32; the reason says when, on both
/// paths) and runs to t = 1.35 (`stop = "t_end"`). Beyond the limit the step is unstable, and the two paths'
/// round-off grows until their solves stall at different steps (measured: steps 229 and 231,
/// about t = 1.37), so that run ends before.
#[test]
fn fixed_steps_on_the_gpu_match_the_cpu() {
    let Some(ctx) = context() else { return };
    let scenes: Vec<Scene> = [
        (0.5 / PI, 0.0, 2e-3, None),
        (0.3, 0.5, 2e-3, None),
        (0.5 / PI, 0.0, 6e-3, Some(1.35)),
    ]
    .map(|(pi2, pi3, dt, t_end)| {
        let sc = Scene::with_defaults(pi2, pi3, 40);
        Scene {
            dt: Some(dt),
            t_end: t_end.unwrap_or(sc.t_end),
            stop: if t_end.is_some() { Stop::TEnd } else { sc.stop },
            ..sc
        }
    })
    .to_vec();
    let gpu = summaries_on(&ctx, &scenes);
    let mut passed = 0;
    for (scene, (g, _)) in scenes.iter().zip(gpu) {
        let c = run_scene(scene);
        eprintln!(
            "dt {:?}: {} / {}",
            scene.dt, c.status_reason, g.status_reason
        );
        let d = atwood::report::gpu_check::run_differences(&c, &g);
        assert!(d.is_empty(), "dt {:?}: {d:#?}", scene.dt);
        assert_eq!(
            Some(g.dt_max),
            scene.dt,
            "every step the fixed one, but a last sliver"
        );
        passed += c.status_reason.contains("c dt/ds passed") as usize;
    }
    assert_eq!(passed, 1, "one of the steps passes the CFL limit");
}

/// The traffic count (`COUNT_TRAFFIC`) counts what the kernel's accessors move, checked on two
/// phases whose loads are fixed by the mesh: the step size reads x and v of every segment's two
/// ends (4 x 16 bytes per segment), and the shift reads and writes x, v of every node and the
/// contact, e and f of every segment (32 bytes per node, 36 per segment). And the counting
/// pipeline computes the same run, bit for bit.
#[test]
fn the_traffic_count_counts_what_the_kernel_moves() {
    use atwood::gpu::step::traffic::PHASES;
    let Some(mut ctx) = context() else { return };
    let scene = Scene::with_defaults(0.5, 0.3, 20);
    let steps = 12;
    let plain = ctx.step_run(&scene, steps).unwrap();
    ctx.set_traffic_counting(true);
    let counted = ctx.step_run(&scene, steps).unwrap();
    assert_eq!(counted.state.steps, steps);
    assert_eq!(
        plain.nodes, counted.nodes,
        "the counting build moved the run"
    );
    assert_eq!(
        plain.book.traffic, [0.0; 24],
        "the plain build counts nothing"
    );
    let phase = |name: &str| PHASES.iter().position(|p| p.0 == name).unwrap();
    let (nodes, k) = (counted.nodes.len() as f64, steps as f64);
    let seg = nodes - 1.0;
    let t = &counted.book.traffic;
    let size = phase("STEP_SIZE");
    assert_eq!(t[2 * size], k * seg * 64.0);
    assert_eq!(t[2 * size + 1], 0.0);
    let shift = phase("SHIFT");
    assert_eq!(t[2 * shift], k * (32.0 * nodes + 36.0 * seg));
    assert_eq!(t[2 * shift + 1], k * (32.0 * nodes + 36.0 * seg));
    // Every phase of a step with gravity reads its planes.
    for (i, (name, _)) in PHASES.iter().enumerate() {
        assert!(t[2 * i] > 0.0, "{name} read nothing");
    }
}
