// fps_subgroup: farthest point sampling (as fps.wgsl) for devices whose
// subgroups are exactly 8 invocations (lavapipe), one subgroup per cloud and
// no workgroup barrier: lavapipe runs a 256-invocation workgroup as 32
// coroutines and switches all of them at every barrier, two per sampled point.
//
// Lane l owns points l, l + 8, l + 16, ... (slot s is point 8s + l): their
// min squared distances to the chosen set stay in workgroup memory (32 KiB
// for n <= 8192). Private arrays of the points and distances ran 2x faster
// but took lavapipe about 20 s to compile (its first run on a machine).
// Slots past n read point n - 1 and hold distance -inf: never below a new
// distance, never above the running maximum, so never picked, with no branch
// in the loop. Per sampled point each lane
// keeps its farthest slot (the first on ties: slots ascend), then the
// subgroup takes the largest distance and, among lanes holding it, the lowest
// point index: the same pick as the CPU reference (lowest index on ties).
//
// Loop iterations per invocation: about m * n / 8 (2,048 -> 1,024: 262,144),
// past Mesa 22.3's silent 65,535 cut: launched on Mesa 25 or later only.

struct Params {
    n: u32,
    m: u32,
    _pad0: u32,
    _pad1: u32,
}

// The points padded to vec4s (the launcher's copy; w unused): one 16-byte
// load per point, where lavapipe loads a storage buffer lane by lane.
@group(0) @binding(0) var<storage, read> xyz4: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> idx: array<u32>;
@group(0) @binding(2) var<uniform> p: Params;

var<workgroup> best: array<f32, 8192>;

@compute @workgroup_size(8)
fn main(@builtin(subgroup_invocation_id) lane: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    let cloud = wid.x;
    let base = cloud * p.n;
    // Slots per lane: ceil(n / 8), at most 1,024 (n <= 8192). A uniform, not
    // an override constant: a constant trip count let the compiler unroll
    // these loops, which took seconds to compile per cloud size.
    let slots = (p.n + 7u) >> 3u;
    for (var s = 0u; s < slots; s++) {
        best[s * 8u + lane] = select(bitcast<f32>(0xff800000u), bitcast<f32>(0x7f800000u), s * 8u + lane < p.n); // -inf / +inf
    }
    if (lane == 0u) {
        idx[cloud * p.m] = 0u;
    }
    var last = 0u;
    for (var it = 1u; it < p.m; it++) {
        let lp = xyz4[base + last].xyz;
        var far_d = -1.0;
        var far_s = 0u;
        for (var s = 0u; s < slots; s++) {
            // Slots past n read point n - 1 (valid memory).
            let j = min(s * 8u + lane, p.n - 1u);
            let q = xyz4[base + j];
            let dx = q.x - lp.x;
            let dy = q.y - lp.y;
            let dz = q.z - lp.z;
            let d = dx * dx + dy * dy + dz * dz;
            let b = best[s * 8u + lane];
            let v = select(b, d, d < b);
            best[s * 8u + lane] = v;
            let farther = v > far_d;
            far_d = select(far_d, v, farther);
            far_s = select(far_s, s, farther);
        }
        let top = subgroupMax(far_d);
        last = subgroupMin(select(0xffffffffu, far_s * 8u + lane, far_d == top));
        if (lane == 0u) {
            idx[cloud * p.m + it] = last;
        }
    }
}
