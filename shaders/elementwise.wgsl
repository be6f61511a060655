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

@compute @workgroup_size(WG)
fn copy_channels(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let r = gid.x + gid.y * nwg.x * WG;
    if (r >= q.n) {
        return;
    }
    let read_at = r * q.cs;
    let write_at = r * q.cd + q.offset;
    for (var ch = 0u; ch < q.cs; ch++) {
        dst[write_at + ch] = src[read_at + ch];
    }
}

@group(0) @binding(0) var<storage, read> src4: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> dst4: array<vec4<f32>>;

@compute @workgroup_size(WG)
fn copy_channels4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let r = gid.x + gid.y * nwg.x * WG;
    if (r >= q.n) {
        return;
    }
    let read_at = r * q.cs;
    let write_at = r * q.cd + q.offset;
    for (var ch = 0u; ch < q.cs; ch++) {
        dst4[write_at + ch] = src4[read_at + ch];
    }
}
