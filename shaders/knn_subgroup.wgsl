// knn_subgroup: the tail of knn.wgsl for subgroups of exactly 8 invocations
// (the launcher checks). Lane l loads source j0 + l of each chunk of 8 and
// subgroupShuffle hands it to the other lanes: one load instead of eight.
// Invocations are numbered by (subgroup, lane), so the 8 lanes of a subgroup
// are 8 queries of the same slice (Q is a multiple of 8) and scan the same
// chunks together.

var<private> mine: vec3<f32>;

fn load_chunk(sbase: u32, j0: u32, end: u32, lane: u32) {
    // Lanes past the slice's end load its last source (valid memory, never shuffled from).
    mine = source_point(sbase + min(j0 + lane, end - 1u));
}

fn chunk_point(sbase: u32, j0: u32, c: u32) -> vec3<f32> {
    return vec3<f32>(subgroupShuffle(mine.x, c), subgroupShuffle(mine.y, c), subgroupShuffle(mine.z, c));
}

@compute @workgroup_size(Q * S)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(subgroup_id) sg: u32,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    knn(sg * CHUNK + lane, wid.x, wid.y, lane);
}
