// Shared by the kernels: joined in front of kernels/step.wgsl and kernels/snap_fit.wgsl at
// build time (src/gpu/mod.rs, `KERNELS`: `concat!` of this file and the kernel), so that what
// both need is written once here: the history record, the constants both read, the loop-trip
// count, and the f64 functions below.
//
// f64 transcendentals: SPIR-V's GLSL.std.450 extended instructions (sin, cos, tan, atan,
// atan2, exp, log, pow, ...) are defined for 16- and 32-bit floats only, so no Vulkan device is
// required to support them on f64 (WGSL's `sin`, `atan2`, `exp`, `log`, ... lower to them).
// `sqrt`, `abs`, `min`, `max`, `clamp`, `length`, `dot` and arithmetic are defined on f64:
// the angles (`atan2_f64`) and logarithms (`ln_f64`, `exp_f64`) the kernels need are built
// from those alone.
//
// Units: lengths in L, times in sqrt(L/a), forces in rho a L. f64 throughout (SHADER_F64).

// Invocations per workgroup: 64, 128 or 256, set per pipeline (`WORKGROUP_SIZES` and
// `workgroup_size_rule` in src/gpu/step.rs; kernels/snap_fit.wgsl keeps 64). Workgroup arrays sized by it are counted against the
// budget at each size (`check_workgroup_memory`).
override WG: u32 = 64u;
const PI: f64 = 3.141592653589793lf;
// Above any finite value the kernels compute (`is_finite`), and the stand-in for infinity.
const BIG: f64 = 1.0e300lf;
const LN2: f64 = 0.6931471805599453lf;
// fdlibm's split of ln 2: LN2_HI has trailing zeros, so k LN2_HI is exact for |k| < 2^20.
const LN2_HI: f64 = 6.93147180369123816490e-01lf;
const LN2_LO: f64 = 1.90821492927058770002e-10lf;
const SQRT2: f64 = 1.4142135623730951lf;
const TWO128: f64 = 3.402823669209385e38lf;
const TWO_M128: f64 = 2.938735877055719e-39lf;

// Named constants of the CPU path (src/events/snap.rs).
const THETA_RESOLVED: f64 = 0.2lf;
const DERIVATIVE_SPAN: f64 = 0.0625lf;

// `HistRecord.kind`: the lift-off watch's sample, no arc to fit, the curvature sums.
const HIST_LO: u32 = 1u;
const HIST_LO_NONE: u32 = 2u;
const HIST_SNAP: u32 = 3u;

// Mirrors `HistRecord` in src/gpu/step.rs (64 bytes): one entry of a run's history, written by
// kernels/step.wgsl (`book_step`) and read by kernels/snap_fit.wgsl and the host. `HIST_LO`:
// the lift-off watch's sample (`v0` = P_C, `v1` = s_C); `HIST_LO_NONE`: no arc to fit (the
// watch ends); `HIST_SNAP`: the curvature sums (`v0..v5` = sum6, sum8, sum_s, theta_max,
// l_straight, tip_turn; `i_peak`).
struct HistRecord {
    t: f64,
    v0: f64,
    v1: f64,
    v2: f64,
    v3: f64,
    v4: f64,
    v5: f64,
    i_peak: u32,
    kind: u32,
}

// Loop trips this invocation has taken in this dispatch: every loop of both kernels adds one
// per trip (`count_trip`; see LAVAPIPE_LOOP_LIMIT in kernels/step.wgsl), the loops below
// included. Only a software adapter needs the count: the host compiles the pipelines of a
// hardware adapter with COUNT_TRIPS = false, and they carry neither the count nor its checks.
override COUNT_TRIPS: bool = true;
var<private> n_trips: u32;

fn count_trip() {
    if COUNT_TRIPS {
        n_trips += 1u;
    }
}

fn is_finite(v: f64) -> bool {
    return abs(v) <= BIG;
}

// atan(q) for |q| <= 1 from sqrt and arithmetic: three half-angle reductions
// (atan q = 2 atan(q / (1 + sqrt(1 + q^2)))) bring |q| below tan(pi/32) = 0.0985, where the
// series through q^19 is exact to 1e-21 relative.
fn atan_unit(q0: f64) -> f64 {
    var q = q0;
    for (var k = 0u; k < 3u; k++) {
        count_trip();
        q = q / (1.0lf + sqrt(1.0lf + q * q));
    }
    let q2 = q * q;
    var s = 1.0lf / 19.0lf;
    s = 1.0lf / 17.0lf - q2 * s;
    s = 1.0lf / 15.0lf - q2 * s;
    s = 1.0lf / 13.0lf - q2 * s;
    s = 1.0lf / 11.0lf - q2 * s;
    s = 1.0lf / 9.0lf - q2 * s;
    s = 1.0lf / 7.0lf - q2 * s;
    s = 1.0lf / 5.0lf - q2 * s;
    s = 1.0lf / 3.0lf - q2 * s;
    s = 1.0lf - q2 * s;
    return 8.0lf * q * s;
}

// atan2(y, x) in (-pi, pi] from the half-angle forms, without cancellation on either side.
fn atan2_f64(y: f64, x: f64) -> f64 {
    let r = sqrt(x * x + y * y);
    var out = 0.0lf;
    if r == 0.0lf {
        out = 0.0lf;
    } else if x >= 0.0lf {
        out = 2.0lf * atan_unit(y / (r + x));
    } else {
        let a = PI - 2.0lf * atan_unit(abs(y) / (r - x));
        out = select(a, -a, y < 0.0lf);
    }
    return out;
}

// Natural logarithm of a positive finite x: x = 2^e m with m in [sqrt(1/2), sqrt(2)], then
// ln m = 2 atanh(z), z = (m - 1) / (m + 1), |z| <= 0.1716, by its series through z^25
// (truncation below 1e-21).
fn ln_f64(x: f64) -> f64 {
    var m = x;
    var e = 0.0lf;
    for (var k = 0u; k < 9u && m >= TWO128; k++) {
        count_trip();
        m *= TWO_M128;
        e += 128.0lf;
    }
    for (var k = 0u; k < 9u && m < 1.0lf; k++) {
        count_trip();
        m *= TWO128;
        e -= 128.0lf;
    }
    if m >= 18446744073709551616.0lf {
        m *= 5.421010862427522e-20lf;
        e += 64.0lf;
    }
    if m >= 4294967296.0lf {
        m *= 2.3283064365386963e-10lf;
        e += 32.0lf;
    }
    if m >= 65536.0lf {
        m *= 1.52587890625e-05lf;
        e += 16.0lf;
    }
    if m >= 256.0lf {
        m *= 0.00390625lf;
        e += 8.0lf;
    }
    if m >= 16.0lf {
        m *= 0.0625lf;
        e += 4.0lf;
    }
    if m >= 4.0lf {
        m *= 0.25lf;
        e += 2.0lf;
    }
    if m >= 2.0lf {
        m *= 0.5lf;
        e += 1.0lf;
    }
    if m > SQRT2 {
        m *= 0.5lf;
        e += 1.0lf;
    }
    let z = (m - 1.0lf) / (m + 1.0lf);
    let z2 = z * z;
    var s = 1.0lf / 25.0lf;
    s = 1.0lf / 23.0lf + z2 * s;
    s = 1.0lf / 21.0lf + z2 * s;
    s = 1.0lf / 19.0lf + z2 * s;
    s = 1.0lf / 17.0lf + z2 * s;
    s = 1.0lf / 15.0lf + z2 * s;
    s = 1.0lf / 13.0lf + z2 * s;
    s = 1.0lf / 11.0lf + z2 * s;
    s = 1.0lf / 9.0lf + z2 * s;
    s = 1.0lf / 7.0lf + z2 * s;
    s = 1.0lf / 5.0lf + z2 * s;
    s = 1.0lf / 3.0lf + z2 * s;
    s = 1.0lf + z2 * s;
    return e * LN2_HI + (e * LN2_LO + 2.0lf * z * s);
}

// e^r - 1 for |r| <= ln(2) / 2 by the Taylor series of e^r through r^17 without its leading 1
// (truncation below 1e-24; no cancellation): `exp_f64`'s series, and `expm1_f64`'s
// (kernels/step.wgsl) for small arguments.
fn exp_series_m1(r: f64) -> f64 {
    var s = 1.0lf + r / 17.0lf;
    s = 1.0lf + r / 16.0lf * s;
    s = 1.0lf + r / 15.0lf * s;
    s = 1.0lf + r / 14.0lf * s;
    s = 1.0lf + r / 13.0lf * s;
    s = 1.0lf + r / 12.0lf * s;
    s = 1.0lf + r / 11.0lf * s;
    s = 1.0lf + r / 10.0lf * s;
    s = 1.0lf + r / 9.0lf * s;
    s = 1.0lf + r / 8.0lf * s;
    s = 1.0lf + r / 7.0lf * s;
    s = 1.0lf + r / 6.0lf * s;
    s = 1.0lf + r / 5.0lf * s;
    s = 1.0lf + r / 4.0lf * s;
    s = 1.0lf + r / 3.0lf * s;
    s = 1.0lf + r / 2.0lf * s;
    return r * s;
}

// e^y for |y| < 700: y = k ln 2 + r, |r| <= ln(2) / 2, e^r by its Taylor series through r^17
// (`exp_series_m1`), times 2^k by squaring.
fn exp_f64(y: f64) -> f64 {
    // Below -745 the CPU's value is 0; this gives the smallest subnormal or 0.
    let q = clamp(y, -745.0lf, 709.0lf) / LN2;
    let k = i32(q + select(-0.5lf, 0.5lf, q >= 0.0lf));
    let kf = f64(k);
    let r = (clamp(y, -745.0lf, 709.0lf) - kf * LN2_HI) - kf * LN2_LO;
    var s = 1.0lf + exp_series_m1(r);
    var kk = u32(abs(k));
    var pw = select(0.5lf, 2.0lf, k > 0);
    for (var b = 0u; b < 11u; b++) {
        count_trip();
        if (kk & 1u) != 0u {
            s *= pw;
        }
        kk >>= 1u;
        pw *= pw;
    }
    return s;
}

// The solution of least-squares normal equations (`x[m..4]` are 0), and whether they were
// singular (a zero pivot: `x` is then not to be used).
struct LsqSolution {
    x: vec4<f64>,
    singular: bool,
}

// Solves the normal equations of a least-squares fit of m <= 4 unknowns by Gaussian
// elimination with partial pivoting on the augmented m x 5 matrix, then back substitution
// (nalgebra's LU and its solve). `ne` holds the upper triangle of the symmetric matrix packed
// row by row ((0, 0), (0, 1), .., (0, m - 1), (1, 1), .., (m - 1, m - 1): m (m + 1) / 2
// entries from 0) and the right-hand side at 10..10 + m. The pivot of column c is the first
// row r >= c of largest |a[r][c]|; a pivot that is exactly 0 is set to 1 and the solution
// marked singular. Used by kernels/step.wgsl (the arc pressure fit, m = 2 or 4; the lift-off
// time fit, m = 3) and kernels/snap_fit.wgsl (the cubic of `dlnk_dt`, m = 4). Twin of
// `math::lsq_solve` (src/math.rs: the same packing, the same operations in the same order).
// Function-local arrays only: any invocation may call it, in any control flow.
fn lsq_solve(ne: array<f64, 14>, m: u32) -> LsqSolution {
    let packed = ne;
    var a: array<array<f64, 5>, 4>;
    var x: array<f64, 4>;
    var k = 0u;
    for (var r = 0u; r < m; r++) {
        count_trip();
        for (var c = r; c < m; c++) {
            count_trip();
            a[r][c] = packed[k];
            a[c][r] = packed[k];
            k++;
        }
    }
    for (var r = 0u; r < m; r++) {
        count_trip();
        a[r][4] = packed[10u + r];
    }
    var singular = false;
    for (var c = 0u; c < m; c++) {
        count_trip();
        var p = c;
        for (var r = c + 1u; r < m; r++) {
            count_trip();
            if abs(a[r][c]) > abs(a[p][c]) {
                p = r;
            }
        }
        if a[p][c] == 0.0lf {
            singular = true;
            a[p][c] = 1.0lf;
        }
        if p != c {
            let tmp = a[p];
            a[p] = a[c];
            a[c] = tmp;
        }
        for (var r = c + 1u; r < m; r++) {
            count_trip();
            let f = a[r][c] / a[c][c];
            for (var j = c; j < 5u; j++) {
                count_trip();
                a[r][j] -= f * a[c][j];
            }
        }
    }
    for (var kk = m; kk > 0u; kk--) {
        count_trip();
        let r = kk - 1u;
        var s = a[r][4];
        for (var j = r + 1u; j < m; j++) {
            count_trip();
            s -= a[r][j] * x[j];
        }
        x[r] = s / a[r][r];
    }
    return LsqSolution(vec4<f64>(x[0], x[1], x[2], x[3]), singular);
}
