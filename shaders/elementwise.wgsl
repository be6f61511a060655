// elementwise: `add` (out = a + b) and `copy_channels` (dst[r][offset + ch] = src[r][ch]).
// `add`: one invocation per element; `copy_channels`: one per row, over its
// channels (no runtime division); `copy_channels4` the same four channels at a
// time where cs, cd and offset are multiples of 4 (its params count vec4s):
// lavapipe loads and stores storage buffers lane by lane, so a vec4 costs
// about what one f32 does. The 2-D dispatch folds past 65,535 workgroups.

struct Params {
    n: u32,       // add: elements; copy_channels: rows
    cs: u32,
    cd: u32,
    offset: u32,
}

// Invocations per workgroup: set by the launcher (src/kernels), the one place it is defined.
override WG: u32;

@group(0) @binding(0) var<storage, read> a: array<f32>;
@group(0) @binding(1) var<storage, read> b: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;
@group(0) @binding(3) var<uniform> p: Params;

@compute @workgroup_size(WG)
fn add(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let e = gid.x + gid.y * nwg.x * WG;
    if (e >= p.n) {
        return;
    }
    out[e] = a[e] + b[e];
}

// copy_channels binds its own pair of buffers (entry points get separate layouts).
@group(0) @binding(0) var<storage, read> src: array<f32>;
@group(0) @binding(1) var<storage, read_write> dst: array<f32>;
@group(0) @binding(2) var<uniform> q: Params;

// Row r of a copy (2-D dispatch past 65,535 workgroups): rows past q.n get q.n.
fn copy_row(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return min(gid.x + gid.y * nwg.x * WG, q.n);
}

@compute @workgroup_size(WG)
fn copy_channels(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let r = copy_row(gid, nwg);
    for (var ch = 0u; ch < select(q.cs, 0u, r == q.n); ch++) {
        dst[r * q.cd + q.offset + ch] = src[r * q.cs + ch];
    }
}

@group(0) @binding(0) var<storage, read> src4: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> dst4: array<vec4<f32>>;

// copy_channels in vec4s (q.cs, q.cd and q.offset counted in vec4s).
@compute @workgroup_size(WG)
fn copy_channels4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let r = copy_row(gid, nwg);
    for (var ch = 0u; ch < select(q.cs, 0u, r == q.n); ch++) {
        dst4[r * q.cd + q.offset + ch] = src4[r * q.cs + ch];
    }
}
