//! Planner: drop ops whose results nobody reads (dead-node removal), then
//! give every temp tensor a storage slot shared with tensors whose
//! lifetimes do not overlap (liveness). Slots become pooled GPU buffers.

use super::ir::{Graph, TensorKind};

/// Which ops run and where each temp lives.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Indices into `graph.ops` that must run, in order.
    pub live_ops: Vec<usize>,
    /// For each tensor: its slot (temps that are computed), or `None`.
    pub slot_of: Vec<Option<usize>>,
    /// Size of each slot in bytes.
    pub slot_bytes: Vec<u64>,
    /// Largest sum of simultaneously live temps: the floor any slot assignment can reach.
    pub peak_live_bytes: u64,
}

impl Plan {
    /// Device bytes of all intermediate slots (what a run needs beyond weights and inputs).
    pub fn temp_bytes(&self) -> u64 {
        self.slot_bytes.iter().sum()
    }
}

/// Plans `graph`: live ops from its outputs backwards, then slots by liveness.
pub fn plan(graph: &Graph) -> Plan {
    let n_t = graph.tensors.len();
    // Dead-node removal: walk backwards from the outputs.
    let mut needed = vec![false; n_t];
    for (_, t) in &graph.outputs {
        needed[*t] = true;
    }
    let mut live = vec![false; graph.ops.len()];
    for (i, op) in graph.ops.iter().enumerate().rev() {
        if op.outputs().iter().any(|(t, _)| needed[*t]) {
            live[i] = true;
            for (t, _) in op.inputs() {
                needed[t] = true;
            }
        }
    }
    let live_ops: Vec<usize> = (0..graph.ops.len()).filter(|&i| live[i]).collect();

    // Last reader of every tensor (outputs live to the end).
    let end = live_ops.len();
    let mut last_use = vec![0usize; n_t];
    for (pos, &i) in live_ops.iter().enumerate() {
        for (t, _) in graph.ops[i].inputs() {
            last_use[t] = last_use[t].max(pos);
        }
        for (t, _) in graph.ops[i].outputs() {
            last_use[t] = last_use[t].max(pos);
        }
    }
    for (_, t) in &graph.outputs {
        last_use[*t] = end;
    }

    // Lifetimes [first write, last read] (closed: an op's output never shares
    // a slot with its inputs).
    let mut lifetimes: Vec<(usize, usize, usize, u64)> = Vec::new(); // (tensor, start, end, bytes)
    let mut peak_live_bytes = 0u64;
    let mut live_delta = vec![0i64; end + 2];
    for (pos, &i) in live_ops.iter().enumerate() {
        for (t, len) in graph.ops[i].outputs() {
            if matches!(graph.tensors[t].kind, TensorKind::Temp) {
                let bytes = (len as u64 * 4).max(4).next_multiple_of(256);
                lifetimes.push((t, pos, last_use[t], bytes));
                live_delta[pos] += bytes as i64;
                live_delta[last_use[t] + 1] -= bytes as i64;
            }
        }
    }
    let mut live = 0i64;
    for d in &live_delta {
        live += d;
        peak_live_bytes = peak_live_bytes.max(live as u64);
    }

    // Greedy by size: largest tensors first, each into the smallest existing
    // slot whose tensors' lifetimes do not overlap its own, else a new slot.
    // Near the live-peak floor in practice, with whole-buffer bindings.
    lifetimes.sort_by_key(|&(t, _, _, bytes)| (std::cmp::Reverse(bytes), t));
    let mut slot_of = vec![None; n_t];
    let mut slot_bytes: Vec<u64> = Vec::new();
    let mut slot_users: Vec<Vec<(usize, usize)>> = Vec::new();
    for &(t, a, b, bytes) in &lifetimes {
        let fits = |s: usize| slot_users[s].iter().all(|&(c, d)| b < c || d < a);
        let pick = (0..slot_bytes.len()).filter(|&s| slot_bytes[s] >= bytes && fits(s)).min_by_key(|&s| slot_bytes[s]);
        let slot = pick.unwrap_or_else(|| {
            slot_bytes.push(bytes);
            slot_users.push(Vec::new());
            slot_bytes.len() - 1
        });
        slot_users[slot].push((a, b));
        slot_of[t] = Some(slot);
    }
    Plan { live_ops, slot_of, slot_bytes, peak_live_bytes }
}
