// Joined after kernels/common.wgsl (src/gpu/mod.rs, `KERNELS`): WG, BIG, THETA_RESOLVED,
// DERIVATIVE_SPAN, the history record and HIST_SNAP, `n_trips`, `is_finite`, `ln_f64` and
// `exp_f64` are declared there.
//
// The blow-up fits of one run's curvature history, one workgroup per run, once the run has
// ended. CPU twin: `SnapDetector::finish` (src/events/snap.rs), function by function
// (`dlnk_dt`, `cubic_slope_at_zero`, `fit_blow_up`, `line_fit`, `parabola_vertex`,
// `local_exponents`, `fit_power`; the window, the peak and the reversal of `finish` itself in
// `blow_up_window`, `kbar_peak` and `reversal`), reading the history that kernels/step.wgsl left on the
// device (its HIST_SNAP entries, in time order). The differences from the twin:
//
// - `ln K` is `ln(sum w kappa^p) / (p - 1)` from `ln_f64`, and `K` itself (window and peak
//   values) `exp_f64` of it: both built from arithmetic (kernels/common.wgsl: no f64
//   transcendentals in SPIR-V). A zero sum (a straight free side) has `ln K = -BIG`, which
//   compares as the CPU's `K = 0` does and is left out of the derivative fits (the CPU's
//   `ln 0` makes the fit's value non-finite there: left out too);
// - the window and the peak compare `ln K` where the CPU compares `K` (the same order);
// - the least-squares cubic of `dlnk_dt` is the CPU's: the same normal equations summed in the
//   same order, solved by `lsq_solve` (kernels/common.wgsl, twin of `math::lsq_solve`);
// - sums over the samples are strided over the invocations and then a tree;
// - local exponents: at most MAX_ALPHA_LOCAL of them (a run that would have more is left to
//   the host, as is one that hits the software adapter's loop limit: `SnapFit.status`).
//
// Units: times in sqrt(L/a), K in 1/L (curvature norms of docs/model.md).

const NONE: u32 = 0xffffffffu;

// Named constants of the CPU path (src/events/snap.rs).
const WINDOW_K_RATIO: f64 = 4.0lf;
const DERIVATIVE_SPAN_TO_TSTAR: f64 = 0.2lf;
const MAX_ALPHA_LOCAL: u32 = 64u;

// `SnapFit.flags`.
const FIT_WINDOW: u32 = 1u;
const FIT_P6: u32 = 2u;
const FIT_P8: u32 = 4u;
const FIT_KPEAK: u32 = 8u;
const FIT_REVERSAL: u32 = 16u;
const FIT_BETA: u32 = 32u;
// `SnapFit.status`.
const FIT_DONE: u32 = 1u;
const FIT_LEFT_TO_HOST: u32 = 2u;

// Mirrors `FitParams` in src/gpu/snap_fit.rs (32 bytes).
struct FitParams {
    hist_offset: u32,
    n: u32,
    tip_nodes: u32,
    scratch_offset: u32,
    trip_budget: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Per sample: ln Kbar_6, ln Kbar_8 (-BIG for a zero sum, `lnk_ok` bits 0 and 1 clear), and the
// fit's value y = (d ln K / dt)^-1 (valid with `y_ok`). Mirrors `FitScratch` (32 bytes).
struct FitScratch {
    lnk6: f64,
    lnk8: f64,
    y: f64,
    y_ok: u32,
    lnk_ok: u32,
}

// Mirrors `SnapFit` in src/gpu/snap_fit.rs (1168 bytes).
struct SnapFit {
    t_star6: f64,
    alpha6: f64,
    t_star8: f64,
    alpha8: f64,
    window0: f64,
    window1: f64,
    kbar0: f64,
    kbar1: f64,
    t_kpeak: f64,
    kbar_peak: f64,
    t_reversal: f64,
    beta: f64,
    last_theta: f64,
    flags: u32,
    n_local: u32,
    local_ok_lo: u32,
    local_ok_hi: u32,
    status: u32,
    _pad: u32,
    t_first6: f64,
    t_first8: f64,
    local: array<vec2<f64>, 64>,
}

@group(0) @binding(0) var<storage, read> fit_params: array<FitParams>;
@group(0) @binding(1) var<storage, read> hist: array<HistRecord>;
@group(0) @binding(2) var<storage, read_write> scratch: array<FitScratch>;
@group(0) @binding(3) var<storage, read_write> fits: array<SnapFit>;

var<workgroup> red: array<vec4<f64>, WG>;
var<workgroup> wg_b: vec4<f64>;
var<workgroup> wg_count: atomic<u32>;
var<workgroup> wg_ok_lo: atomic<u32>;
var<workgroup> wg_ok_hi: atomic<u32>;
var<workgroup> wg_trips: atomic<u32>;
var<workgroup> wg_not_snap: atomic<u32>;

// `v` of invocation 0, for every invocation, as a uniform value.
fn bcast(lid: u32, v: vec4<f64>) -> vec4<f64> {
    workgroupBarrier();
    if lid == 0u {
        wg_b = v;
    }
    return workgroupUniformLoad(&wg_b);
}

// The sum of `v` over the workgroup, for every invocation, as a uniform value.
fn reduce_sum4(lid: u32, v: vec4<f64>) -> vec4<f64> {
    workgroupBarrier();
    red[lid] = v;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s >>= 1u) {
        count_trip();
        if lid < s {
            red[lid] += red[lid + s];
        }
        workgroupBarrier();
    }
    return bcast(lid, red[0]);
}

// Twin of `dlnk_dt` and `cubic_slope_at_zero`: the slope at t_i of the least-squares cubic
// through ln K (`which`: 0 for Kbar_6, 1 for Kbar_8) over the samples within `half_width` of
// t_i (at least two on each side), as (slope, 1), or (0, 0) where the CPU's is not finite.
fn dlnk_dt(p: FitParams, i: u32, half_width: f64, which: u32) -> vec2<f64> {
    let base = p.hist_offset;
    let n = p.n;
    let t = hist[base + i].t;
    var lo = select(0u, i - 2u, i >= 2u);
    loop {
        count_trip();
        if lo == 0u || t - hist[base + lo - 1u].t > half_width {
            break;
        }
        lo -= 1u;
    }
    var hi = min(i + 2u, n - 1u);
    loop {
        count_trip();
        if hi + 1u >= n || hist[base + hi + 1u].t - t > half_width {
            break;
        }
        hi += 1u;
    }
    var out = vec2<f64>(0.0lf, 0.0lf);
    if hi - lo + 1u >= 4u {
        // Times increase: the largest |t_j - t_i| is at an end. Scaled for conditioning.
        let scale = max(t - hist[base + lo].t, hist[base + hi].t - t);
        // Normal equations of the basis row = (1, u, u u, u u u): entry (r, c) sums
        // row[r] row[c], the right-hand side row[r] y, in the CPU's order (j upwards).
        // (0, 2) and (1, 1) are the same sum of u u, (0, 3) and (1, 2) of u u u.
        var s00 = 0.0lf;
        var s01 = 0.0lf;
        var s02 = 0.0lf;
        var s03 = 0.0lf;
        var s13 = 0.0lf;
        var s22 = 0.0lf;
        var s23 = 0.0lf;
        var s33 = 0.0lf;
        var b0 = 0.0lf;
        var b1 = 0.0lf;
        var b2 = 0.0lf;
        var b3 = 0.0lf;
        var ok = true;
        for (var j = lo; j <= hi; j++) {
            count_trip();
            // Field by field: other invocations write `y` and `y_ok` of these entries.
            let k = p.scratch_offset + j;
            let y = select(scratch[k].lnk6, scratch[k].lnk8, which == 1u);
            ok = ok && ((scratch[k].lnk_ok >> which) & 1u) != 0u;
            let u = (hist[base + j].t - t) / scale;
            let u2 = u * u;
            let u3 = u2 * u;
            s00 += 1.0lf;
            s01 += u;
            s02 += u2;
            s03 += u3;
            s13 += u * u3;
            s22 += u2 * u2;
            s23 += u2 * u3;
            s33 += u3 * u3;
            b0 += y;
            b1 += u * y;
            b2 += u2 * y;
            b3 += u3 * y;
        }
        let ne = array<f64, 14>(s00, s01, s02, s03, s02, s03, s13, s22, s23, s33, b0, b1, b2, b3);
        let c = lsq_solve(ne, 4u);
        let slope = c.x[1] / scale;
        if ok && !c.singular && is_finite(slope) {
            out = vec2<f64>(slope, 1.0lf);
        }
    }
    return out;
}

// Twin of `line_fit` from its sums over the points: s1 = (n, sum x, sum y, _) and s2 = (sum of
// (x - xm)^2, sum of (x - xm)(y - ym), _, _) about the means. Returns (a, b, 1) of the line
// y = a + b x, or zeros where the CPU's gives none (fewer than 2 points, a degenerate x).
fn line_fit(s1: vec4<f64>, s2: vec4<f64>) -> vec3<f64> {
    var out = vec3<f64>(0.0lf, 0.0lf, 0.0lf);
    if s1.x >= 2.0lf && s2.x > 0.0lf && is_finite(s2.y) {
        let b = s2.y / s2.x;
        out = vec3<f64>(s1.z / s1.x - b * (s1.y / s1.x), b, 1.0lf);
    }
    return out;
}

// The points of the two line fits of the snap, as (x, y, 1) or zeros where a sample gives none:
// LINE_BLOW_UP, (t_i, (d ln K / dt)^-1) from the scratch a blow-up pass wrote (the invocation
// that reads an entry wrote it); LINE_POWER, (ln(t* - t_i), ln l_i) of the straight tip length
// before t* (twin of the points of `fit_power`).
const LINE_BLOW_UP: u32 = 0u;
const LINE_POWER: u32 = 1u;

fn line_point(p: FitParams, i: u32, kind: u32, t_star: f64) -> vec3<f64> {
    let e = hist[p.hist_offset + i];
    var out = vec3<f64>(0.0lf, 0.0lf, 0.0lf);
    if kind == LINE_BLOW_UP {
        let sc = scratch[p.scratch_offset + i];
        if sc.y_ok != 0u {
            out = vec3<f64>(e.t, sc.y, 1.0lf);
        }
    } else if e.t < t_star && e.v4 > 0.0lf {
        out = vec3<f64>(ln_f64(t_star - e.t), ln_f64(e.v4), 1.0lf);
    }
    return out;
}

// Twin of `line_fit` over the points `line_point` gives for samples i_start..=i_end: the sums
// (count, x, y), then the centred sums about the means, across the workgroup. Returns
// `line_fit`'s (a, b, 1), or zeros.
fn centred_line(lid: u32, p: FitParams, i_start: u32, i_end: u32, kind: u32, t_star: f64) -> vec3<f64> {
    var sums = vec4<f64>(0.0lf, 0.0lf, 0.0lf, 0.0lf);
    for (var i = i_start + lid; i <= i_end; i += WG) {
        count_trip();
        let q = line_point(p, i, kind, t_star);
        if q.z != 0.0lf {
            sums += vec4<f64>(1.0lf, q.x, q.y, 0.0lf);
        }
    }
    let s1 = reduce_sum4(lid, sums);
    let xm = s1.y / s1.x;
    let ym = s1.z / s1.x;
    var sxx = 0.0lf;
    var sxy = 0.0lf;
    for (var i = i_start + lid; i <= i_end; i += WG) {
        count_trip();
        let q = line_point(p, i, kind, t_star);
        if q.z != 0.0lf {
            let dx = q.x - xm;
            sxx += dx * dx;
            sxy += dx * (q.y - ym);
        }
    }
    return line_fit(s1, reduce_sum4(lid, vec4<f64>(sxx, sxy, 0.0lf, 0.0lf)));
}

// One pass of `fit_blow_up`: y = (d ln K / dt)^-1 over the window, smoothed over
// DERIVATIVE_SPAN of the window's `width` (mode 0) or DERIVATIVE_SPAN_TO_TSTAR of t_first - t
// (mode 1), and the line y = (t* - t) / alpha through them (twin of `line_fit`: centred
// sums). Returns (t*, alpha, 1, 0), or zeros without a fit (too few points, or b >= 0).
fn blow_up_pass(
    lid: u32,
    p: FitParams,
    i_start: u32,
    i_end: u32,
    which: u32,
    mode: u32,
    width: f64,
    t_first: f64,
) -> vec4<f64> {
    let base = p.hist_offset;
    let so = p.scratch_offset;
    for (var i = i_start + lid; i <= i_end; i += WG) {
        count_trip();
        let t = hist[base + i].t;
        let hw = select(DERIVATIVE_SPAN * width, DERIVATIVE_SPAN_TO_TSTAR * (t_first - t), mode == 1u);
        let d = dlnk_dt(p, i, hw, which);
        var y = 0.0lf;
        var ok = 0u;
        if d.y != 0.0lf && d.x != 0.0lf {
            y = 1.0lf / d.x;
            if is_finite(y) {
                ok = 1u;
            }
        }
        scratch[so + i].y = y;
        scratch[so + i].y_ok = ok;
    }
    let line = centred_line(lid, p, i_start, i_end, LINE_BLOW_UP, 0.0lf);
    var out = vec4<f64>(0.0lf, 0.0lf, 0.0lf, 0.0lf);
    if line.z != 0.0lf && line.y < 0.0lf {
        out = vec4<f64>(-line.x / line.y, -1.0lf / line.y, 1.0lf, 0.0lf);
    }
    return out;
}

// Twin of `fit_blow_up`: a first pass, and a second smoothed by the distance to the first's
// t*; a zero before the window's end is no fit. Returns (t*, alpha, 1, the first pass's t*),
// or zeros.
fn fit_blow_up(lid: u32, p: FitParams, i_start: u32, i_end: u32, which: u32) -> vec4<f64> {
    let t_end = hist[p.hist_offset + i_end].t;
    let width = t_end - hist[p.hist_offset + i_start].t;
    let first = blow_up_pass(lid, p, i_start, i_end, which, 0u, width, 0.0lf);
    var out = vec4<f64>(0.0lf, 0.0lf, 0.0lf, 0.0lf);
    if first.z != 0.0lf && first.x > t_end {
        let second = blow_up_pass(lid, p, i_start, i_end, which, 1u, width, first.x);
        if second.z != 0.0lf && second.x > t_end {
            out = vec4<f64>(second.x, second.y, 1.0lf, first.x);
        }
    }
    return out;
}

// Twin of `parabola_vertex`: the vertex of the parabola through three points, or the middle
// point where it opens upwards.
fn parabola_vertex(t0: f64, t1: f64, t2: f64, k0: f64, k1: f64, k2: f64) -> vec2<f64> {
    let d1 = t1 - t0;
    let d2 = t2 - t1;
    let s1 = (k1 - k0) / d1;
    let s2 = (k2 - k1) / d2;
    let c = (s2 - s1) / (t2 - t0);
    var out = vec2<f64>(t1, k1);
    if c < 0.0lf {
        let slope1 = s1 + c * d1;
        let dt = clamp(-slope1 / (2.0lf * c), -d1, d2);
        out = vec2<f64>(t1 + dt, k1 + slope1 * dt + c * dt * dt);
    }
    return out;
}

// Twin of `fit_power` for the straight tip: the exponent of l ~ (t* - t)^beta over the window
// (centred sums), as (beta, 1), or (0, 0).
fn fit_power(lid: u32, p: FitParams, i_start: u32, i_end: u32, t_star: f64) -> vec2<f64> {
    return centred_line(lid, p, i_start, i_end, LINE_POWER, t_star).yz;
}

// Twin of `local_exponents`: invocation k takes t* - t = tau_0 2^-k, tau_0 the power of two
// at or below t* - t_1, down to t* - t_end. Writes `fits[r].local` and counts them.
fn local_exponents(lid: u32, r: u32, p: FitParams, i_end: u32, t_star: f64) {
    let base = p.hist_offset;
    let n = p.n;
    if lid == 0u {
        atomicStore(&wg_count, 0u);
        atomicStore(&wg_ok_lo, 0u);
        atomicStore(&wg_ok_hi, 0u);
    }
    workgroupBarrier();
    if i_end >= 2u && hist[base + 1u].t < t_star {
        let tau_min = t_star - hist[base + i_end].t;
        let tau0 = t_star - hist[base + 1u].t;
        var tau = 1.0lf;
        for (var k = 0u; k < 1100u && tau > tau0; k++) {
            count_trip();
            tau *= 0.5lf;
        }
        for (var k = 0u; k < 1100u && 2.0lf * tau <= tau0; k++) {
            count_trip();
            tau *= 2.0lf;
        }
        for (var k = 0u; k < lid; k++) {
            count_trip();
            tau *= 0.5lf;
        }
        if tau >= tau_min && tau > 0.0lf {
            // partition_point(t_j < t), clamped as on the CPU.
            let t = t_star - tau;
            var a = 0u;
            var b = n;
            for (var k = 0u; k < 32u && a < b; k++) {
                count_trip();
                let mid = (a + b) / 2u;
                if hist[base + mid].t < t {
                    a = mid + 1u;
                } else {
                    b = mid;
                }
            }
            let i = clamp(a, 1u, min(i_end, n - 2u));
            let d = dlnk_dt(p, i, DERIVATIVE_SPAN_TO_TSTAR * tau, 0u);
            fits[r].local[lid] = vec2<f64>(tau, d.x * (t_star - hist[base + i].t));
            if d.y != 0.0lf {
                if lid < 32u {
                    atomicOr(&wg_ok_lo, 1u << lid);
                } else {
                    atomicOr(&wg_ok_hi, 1u << (lid - 32u));
                }
            }
            // One more than MAX_ALPHA_LOCAL marks the overflow.
            atomicMax(&wg_count, select(lid + 1u, lid + 2u, lid + 1u == MAX_ALPHA_LOCAL && 0.5lf * tau >= tau_min));
        }
    }
    workgroupBarrier();
}

// ln Kbar_6 and ln Kbar_8 of every sample into the scratch (the CPU's `ln` of the samples'
// `k6`, `k8` in `dlnk_dt`, and the order of `finish`'s comparisons of them); wg_not_snap marks
// an entry that is not a snapping one.
fn ln_kbar(lid: u32, p: FitParams) {
    let base = p.hist_offset;
    let so = p.scratch_offset;
    for (var i = lid; i < p.n; i += WG) {
        count_trip();
        let e = hist[base + i];
        if e.kind != HIST_SNAP {
            atomicOr(&wg_not_snap, 1u);
        }
        var sc: FitScratch;
        sc.lnk6 = -BIG;
        sc.lnk8 = -BIG;
        if e.v0 > 0.0lf {
            sc.lnk6 = 0.2lf * ln_f64(e.v0);
            sc.lnk_ok |= 1u;
        }
        if e.v1 > 0.0lf {
            sc.lnk8 = ln_f64(e.v1) / 7.0lf;
            sc.lnk_ok |= 2u;
        }
        scratch[so + i] = sc;
    }
    storageBarrier();
    workgroupBarrier();
}

// Twin of the start of `SnapDetector::finish`: the window ends at the first sample turning by
// THETA_RESOLVED and starts where Kbar_6 was WINDOW_K_RATIO smaller, walking back. Returns
// (i_start, i_end, 0, 0), or (-1, 0, 0, 0) without a window. Invocation 0.
fn blow_up_window(p: FitParams) -> vec4<f64> {
    let base = p.hist_offset;
    let so = p.scratch_offset;
    var win = vec4<f64>(-1.0lf, 0.0lf, 0.0lf, 0.0lf);
    var i_end = NONE;
    for (var i = 0u; i < p.n; i++) {
        count_trip();
        if hist[base + i].v3 >= THETA_RESOLVED {
            i_end = i;
            break;
        }
    }
    if i_end != NONE && i_end >= 3u {
        let thr = scratch[so + i_end].lnk6 - ln_f64(WINDOW_K_RATIO);
        var i_start = i_end;
        loop {
            count_trip();
            if i_start <= 1u || scratch[so + i_start - 1u].lnk6 < thr {
                break;
            }
            i_start -= 1u;
        }
        if i_end - i_start >= 4u {
            win = vec4<f64>(f64(i_start), f64(i_end), 0.0lf, 0.0lf);
        }
    }
    return win;
}

// Twin of the `t_kpeak` lines of `SnapDetector::finish`: the first maximum of the excursion of
// Kbar_6 above its window-end value, the vertex of the parabola through the largest sample and
// its neighbours, as (t_kpeak, Kbar_peak, 1), or zeros where the excursion has not ended.
// Invocation 0.
fn kbar_peak(p: FitParams, i_end: u32) -> vec3<f64> {
    let base = p.hist_offset;
    let so = p.scratch_offset;
    let n = p.n;
    let lnk_end = scratch[so + i_end].lnk6;
    var i_max = i_end;
    var i = i_end;
    loop {
        count_trip();
        if i >= n || scratch[so + i].lnk6 < lnk_end {
            break;
        }
        if scratch[so + i].lnk6 > scratch[so + i_max].lnk6 {
            i_max = i;
        }
        i += 1u;
    }
    var out = vec3<f64>(0.0lf, 0.0lf, 0.0lf);
    if i_max > 0u && i_max + 1u < n && i < n {
        let v = parabola_vertex(
            hist[base + i_max - 1u].t,
            hist[base + i_max].t,
            hist[base + i_max + 1u].t,
            exp_f64(scratch[so + i_max - 1u].lnk6),
            exp_f64(scratch[so + i_max].lnk6),
            exp_f64(scratch[so + i_max + 1u].lnk6),
        );
        out = vec3<f64>(v, 1.0lf);
    }
    return out;
}

// Twin of the reversal lines of `SnapDetector::finish`: the tip's turning changes sign once the
// peak is in the tip region (from the window's end on), as (t_reversal, 1), or (0, 0).
// Invocation 0.
fn reversal(p: FitParams, i_end: u32) -> vec2<f64> {
    let base = p.hist_offset;
    let n = p.n;
    var out = vec2<f64>(0.0lf, 0.0lf);
    var i_tip = NONE;
    for (var j = i_end; j < n; j++) {
        count_trip();
        if hist[base + j].i_peak <= p.tip_nodes {
            i_tip = j;
            break;
        }
    }
    if i_tip != NONE {
        let sign = select(-1.0lf, 1.0lf, hist[base + i_tip].v5 >= 0.0lf);
        for (var j = i_tip; j < n; j++) {
            count_trip();
            if hist[base + j].v5 * sign < 0.0lf {
                out = vec2<f64>(hist[base + j].t, 1.0lf);
                break;
            }
        }
    }
    return out;
}

// The window, the blow-up fits `f6`, `f8` (`fit_blow_up`), the peak and the reversal into
// `fits[r]` (the rest of `SnapDetector::finish`'s report); returns their FIT_* flags.
// Invocation 0.
fn record_fits(r: u32, p: FitParams, i_start: u32, i_end: u32, f6: vec4<f64>, f8: vec4<f64>) -> u32 {
    let base = p.hist_offset;
    let so = p.scratch_offset;
    var flags = FIT_WINDOW;
    fits[r].window0 = hist[base + i_start].t;
    fits[r].window1 = hist[base + i_end].t;
    fits[r].kbar0 = exp_f64(scratch[so + i_start].lnk6);
    fits[r].kbar1 = exp_f64(scratch[so + i_end].lnk6);
    if f6.z != 0.0lf {
        flags |= FIT_P6;
        fits[r].t_star6 = f6.x;
        fits[r].alpha6 = f6.y;
        fits[r].t_first6 = f6.w;
    }
    if f8.z != 0.0lf {
        flags |= FIT_P8;
        fits[r].t_star8 = f8.x;
        fits[r].alpha8 = f8.y;
        fits[r].t_first8 = f8.w;
    }
    let peak = kbar_peak(p, i_end);
    if peak.z != 0.0lf {
        flags |= FIT_KPEAK;
        fits[r].t_kpeak = peak.x;
        fits[r].kbar_peak = peak.y;
    }
    let rev = reversal(p, i_end);
    if rev.y != 0.0lf {
        flags |= FIT_REVERSAL;
        fits[r].t_reversal = rev.x;
    }
    return flags;
}

// The fit's `status` and its `flags`: a run near the software adapter's loop limit (a margin of
// 256 trips for any loop counted short), with more local exponents than there is room for, or
// whose history holds anything but snapping entries (the host's choice of runs rules it out),
// is left to the host (FIT_LEFT_TO_HOST). The busiest invocation's trips decide.
fn fit_status(lid: u32, r: u32, p: FitParams, flags: u32) {
    if COUNT_TRIPS {
        atomicMax(&wg_trips, n_trips);
    }
    workgroupBarrier();
    if lid == 0u {
        var status = FIT_DONE;
        let limit = p.trip_budget - min(p.trip_budget, 256u);
        if atomicLoad(&wg_trips) >= limit || fits[r].n_local > MAX_ALPHA_LOCAL || atomicLoad(&wg_not_snap) != 0u {
            status = FIT_LEFT_TO_HOST;
        }
        fits[r].flags = flags;
        fits[r].status = status;
    }
}

// Twin of `SnapDetector::finish` (src/events/snap.rs) for run `wid.x`: the window, the blow-up
// fits of Kbar_6 and Kbar_8, the local exponents and beta from the Kbar_6 fit, the peak and
// the reversal.
@compute @workgroup_size(WG)
fn snap_fit(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let r = wid.x;
    let p = fit_params[r];
    if lid == 0u {
        atomicStore(&wg_trips, 0u);
        atomicStore(&wg_not_snap, 0u);
    }
    workgroupBarrier();
    ln_kbar(lid, p);
    var win = vec4<f64>(-1.0lf, 0.0lf, 0.0lf, 0.0lf);
    if lid == 0u {
        win = blow_up_window(p);
        fits[r].flags = 0u;
        fits[r].n_local = 0u;
        fits[r].last_theta = select(0.0lf, hist[p.hist_offset + p.n - 1u].v3, p.n > 0u);
    }
    win = bcast(lid, win);
    var flags = 0u;
    if win.x >= 0.0lf {
        let i_start = u32(win.x);
        let i_end = u32(win.y);
        let f6 = fit_blow_up(lid, p, i_start, i_end, 0u);
        let f8 = fit_blow_up(lid, p, i_start, i_end, 1u);
        if f6.z != 0.0lf {
            local_exponents(lid, r, p, i_end, f6.x);
            let beta = fit_power(lid, p, i_start, i_end, f6.x);
            if lid == 0u {
                fits[r].n_local = atomicLoad(&wg_count);
                fits[r].local_ok_lo = atomicLoad(&wg_ok_lo);
                fits[r].local_ok_hi = atomicLoad(&wg_ok_hi);
                if beta.y != 0.0lf {
                    flags |= FIT_BETA;
                    fits[r].beta = beta.x;
                }
            }
        }
        if lid == 0u {
            flags |= record_fits(r, p, i_start, i_end, f6, f8);
        }
    }
    fit_status(lid, r, p, flags);
}
