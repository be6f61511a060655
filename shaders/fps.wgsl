// fps: farthest point sampling. One workgroup of 256 invocations per cloud.
// Invocation t owns points t, t + 256, t + 512, ... (at most 4 * CHUNKS of them);
// their min squared distances to the chosen set stay in a private array.
// Per iteration: update mins against the last chosen point, local argmax, then a
// two-level argmax over the workgroup (256 -> 16 -> 1) with two barriers.
// Ties go to the lower index: candidates compare by (distance desc, index asc).
//
// Loop iterations per invocation (Mesa 22.3 silently stops a shader after 65,535):
// (m - 1) * (1 + CHUNKS + 4 + 4) <= (m - 1) * 17; 4096 -> 1024: 13,299; 8192 -> 2048: 34,799.

struct Params {
    n: u32,
    m: u32,
    _pad0: u32,
    _pad1: u32,
}

// ceil(ceil(n / 256) / 4): groups of 4 owned points; at most 8 (n <= 8192).
override CHUNKS: u32 = 8u;

@group(0) @binding(0) var<storage, read> xyz: array<f32>;
@group(0) @binding(1) var<storage, read_write> idx: array<u32>;
@group(0) @binding(2) var<uniform> p: Params;

var<workgroup> level1_d: array<f32, 256>;
var<workgroup> level1_i: array<u32, 256>;
var<workgroup> level2_d: array<f32, 16>;
var<workgroup> level2_i: array<u32, 16>;

struct Cand {
    d: f32,
    i: u32,
}

// The farther candidate; the lower index on equal distance.
fn pick(a: Cand, b: Cand) -> Cand {
    if (b.d > a.d || (b.d == a.d && b.i < a.i)) {
        return b;
    }
    return a;
}

// Min-update of point j against the last chosen point `lp`, then the running argmax.
// Owned indices increase with each call: strict '>' keeps the lowest index on ties.
fn visit(j: u32, base: u32, lp: vec3<f32>, cur: f32, far: ptr<function, Cand>) -> f32 {
    if (j >= p.n) {
        return cur;
    }
    let o = base + j * 3u;
    let dx = xyz[o] - lp.x;
    let dy = xyz[o + 1u] - lp.y;
    let dz = xyz[o + 2u] - lp.z;
    let d = dx * dx + dy * dy + dz * dz;
    var v = cur;
    if (d < v) {
        v = d;
    }
    if (v > (*far).d) {
        *far = Cand(v, j);
    }
    return v;
}

@compute @workgroup_size(256)
fn main(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let t = lid.x;
    let cloud = wid.x;
    let base = cloud * p.n * 3u;
    var best: array<vec4<f32>, 8>;
    for (var c = 0u; c < CHUNKS; c++) {
        best[c] = vec4<f32>(bitcast<f32>(0x7f800000u)); // +inf, as the CPU reference
    }
    if (t == 0u) {
        idx[cloud * p.m] = 0u;
    }
    var last = 0u;
    for (var it = 1u; it < p.m; it++) {
        let lp = vec3<f32>(xyz[base + last * 3u], xyz[base + last * 3u + 1u], xyz[base + last * 3u + 2u]);
        var far = Cand(-1.0, 0u);
        for (var c = 0u; c < CHUNKS; c++) {
            // Unrolled by hand: the 4 points of a chunk cost no loop iterations.
            let j0 = t + c * 1024u;
            var v = best[c];
            v.x = visit(j0, base, lp, v.x, &far);
            v.y = visit(j0 + 256u, base, lp, v.y, &far);
            v.z = visit(j0 + 512u, base, lp, v.z, &far);
            v.w = visit(j0 + 768u, base, lp, v.w, &far);
            best[c] = v;
        }
        level1_d[t] = far.d;
        level1_i[t] = far.i;
        workgroupBarrier();
        if (t < 16u) {
            var r = Cand(level1_d[t * 16u], level1_i[t * 16u]);
            for (var k = 0u; k < 16u; k += 4u) {
                let s = t * 16u + k;
                r = pick(r, Cand(level1_d[s], level1_i[s]));
                r = pick(r, Cand(level1_d[s + 1u], level1_i[s + 1u]));
                r = pick(r, Cand(level1_d[s + 2u], level1_i[s + 2u]));
                r = pick(r, Cand(level1_d[s + 3u], level1_i[s + 3u]));
            }
            level2_d[t] = r.d;
            level2_i[t] = r.i;
        }
        // level1 is rewritten next iteration only after every invocation passed this barrier,
        // and level2 only after the next first barrier: two barriers per iteration suffice.
        workgroupBarrier();
        var r = Cand(level2_d[0], level2_i[0]);
        for (var k = 0u; k < 16u; k += 4u) {
            r = pick(r, Cand(level2_d[k], level2_i[k]));
            r = pick(r, Cand(level2_d[k + 1u], level2_i[k + 1u]));
            r = pick(r, Cand(level2_d[k + 2u], level2_i[k + 2u]));
            r = pick(r, Cand(level2_d[k + 3u], level2_i[k + 3u]));
        }
        last = r.i;
        if (t == 0u) {
            idx[cloud * p.m + it] = last;
        }
    }
}
