// The free (unconstrained) part of the SHAKE position stage, one workgroup per run:
//   x_tilde_i = x_i + h v_i + h^2/2 g        (g = (0, -gravity))
// CPU twin: `free_update` in src/cpu/step.rs. Ensemble buffers hold every run's nodes
// back to back; run r owns nodes [params[r].offset, params[r].offset + params[r].n_nodes).
// f64 throughout (Features::SHADER_F64; no `enable` line).

// Mirrors `RunParams` in src/gpu/mod.rs (32 bytes).
struct RunParams {
    offset: u32,
    n_nodes: u32,
    _pad0: u32,
    _pad1: u32,
    h: f64,
    gravity: f64,
}

@group(0) @binding(0) var<storage, read> params: array<RunParams>;
@group(0) @binding(1) var<storage, read> x: array<vec2<f64>>;
@group(0) @binding(2) var<storage, read> v: array<vec2<f64>>;
@group(0) @binding(3) var<storage, read_write> x_tilde: array<vec2<f64>>;

const WORKGROUP_SIZE: u32 = 64u;

@compute @workgroup_size(64)
fn free_update(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let p = params[wid.x];
    let g = vec2<f64>(0.0lf, -p.gravity);
    for (var i = lid; i < p.n_nodes; i += WORKGROUP_SIZE) {
        let k = p.offset + i;
        x_tilde[k] = x[k] + p.h * v[k] + 0.5lf * p.h * p.h * g;
    }
}
