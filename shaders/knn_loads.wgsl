// knn_loads: the portable tail of knn.wgsl: every invocation loads each source itself.

fn load_chunk(sbase: u32, j0: u32, end: u32, lane: u32) {}

// Source j0 + c of the cloud starting at row sbase.
fn chunk_point(sbase: u32, j0: u32, c: u32) -> vec3<f32> {
    return source_point(sbase + j0 + c);
}

@compute @workgroup_size(Q * S)
fn main(@builtin(local_invocation_index) t: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    knn(t, wid.x, wid.y, 0u);
}
