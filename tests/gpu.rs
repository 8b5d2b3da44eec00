//! The WGSL kernels: validated by naga (no GPU needed), mirrored structs checked against
//! naga's layout, and each kernel run on an adapter against its CPU twin.
//!
//! Without an adapter with SHADER_F64 the GPU test prints why and passes, unless
//! `ATWOOD_REQUIRE_GPU=1` (CI, on lavapipe), where it fails.

use atwood::cpu::solve::Vec2;
use atwood::cpu::step::free_update;
use atwood::gpu::{GpuContext, KERNELS, RunParams};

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

#[test]
fn workgroup_memory_is_counted_and_bounded() {
    use atwood::gpu::{WORKGROUP_MEMORY_BUDGET, check_workgroup_memory, workgroup_bytes};
    for (name, src) in KERNELS {
        let bytes = check_workgroup_memory(name, src, 32768).unwrap();
        assert!(bytes <= WORKGROUP_MEMORY_BUDGET);
    }
    let kernel = |n: u32| {
        format!(
            "var<workgroup> a: array<f64, {n}>;\nvar<workgroup> b: array<vec2<f64>, 2>;\n\
             @compute @workgroup_size(1) fn main() {{ a[0] = b[1].x; }}\n"
        )
    };
    // 8 n + 32 bytes.
    assert_eq!(workgroup_bytes(&kernel(10)).unwrap(), 112);
    assert!(check_workgroup_memory("fits", &kernel(4092), 32768).is_ok());
    let e = check_workgroup_memory("too big", &kernel(4093), 32768).unwrap_err();
    assert!(
        e.to_string()
            .contains("32776 bytes of workgroup memory, allowed 32768"),
        "{e}"
    );
    assert!(check_workgroup_memory("small adapter", &kernel(2100), 16384).is_err());
}

#[test]
fn run_params_matches_the_wgsl_struct() {
    let m = module(KERNELS[0].1);
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(m.to_ctx()).unwrap();
    let (handle, _) = m
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some("RunParams"))
        .expect("struct RunParams in the kernel");
    assert_eq!(
        layouter[handle].size as usize,
        std::mem::size_of::<RunParams>(),
        "RunParams size differs between Rust and WGSL"
    );
    let naga::TypeInner::Struct { members, .. } = &m.types[handle].inner else {
        panic!("RunParams is a struct");
    };
    let offsets: Vec<u32> = members.iter().map(|x| x.offset).collect();
    assert_eq!(offsets, [0, 4, 8, 12, 16, 24]);
}

/// The kernel does the same f64 arithmetic as the twin; fused multiply-add is allowed on the
/// device, so the results may differ in the last bits: a few ulps of |x| + h |v|.
const FREE_UPDATE_RTOL: f64 = 4.0 * f64::EPSILON;

#[test]
fn free_update_kernel_matches_its_cpu_twin() {
    let ctx = match GpuContext::new() {
        Ok(c) => c,
        Err(e) => {
            assert!(
                std::env::var("ATWOOD_REQUIRE_GPU").as_deref() != Ok("1"),
                "ATWOOD_REQUIRE_GPU=1 but no suitable adapter: {e}"
            );
            eprintln!("skipping the GPU test: {e}");
            return;
        }
    };
    eprintln!("adapter: {:?}", ctx.adapter);
    // Three runs of different sizes back to back, deterministic pseudo-random states.
    let sizes = [5usize, 130, 1001];
    let mut seed = 7u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let (mut x, mut v, mut params) = (Vec::new(), Vec::new(), Vec::new());
    for (r, &n) in sizes.iter().enumerate() {
        params.push(RunParams {
            offset: x.len() as u32,
            n_nodes: n as u32,
            _pad0: 0,
            _pad1: 0,
            h: 1e-3 * (r + 1) as f64,
            gravity: r as f64,
        });
        for _ in 0..n {
            x.push(Vec2::new(rnd(), rnd()));
            v.push(Vec2::new(rnd(), rnd()));
        }
    }
    let gpu = ctx.free_update(&params, &x, &v).unwrap();
    for p in &params {
        let (a, b) = (p.offset as usize, (p.offset + p.n_nodes) as usize);
        let mut cpu = vec![Vec2::zeros(); b - a];
        free_update(&x[a..b], &v[a..b], p.h, p.gravity, &mut cpu);
        for (i, (c, g)) in cpu.iter().zip(&gpu[a..b]).enumerate() {
            let scale = x[a + i].norm() + p.h * v[a + i].norm() + p.h * p.h * p.gravity;
            let d = (c - g).norm();
            assert!(
                d <= FREE_UPDATE_RTOL * scale.max(1e-300) && d.is_finite(),
                "run at {}, node {i}: cpu {c:?} gpu {g:?} diff {d:e}",
                p.offset
            );
        }
    }
}
