//! Planner: drop ops whose results nobody reads (dead-node removal), then
//! give every temp tensor a storage slot, reusing a slot once its last
//! reader has run (liveness). Slots become pooled GPU buffers.

use super::ir::{Graph, TensorKind};

#[derive(Clone, Debug)]
pub struct Plan {
    /// Indices into `graph.ops` that must run, in order.
    pub live_ops: Vec<usize>,
    /// For each tensor: its slot (temps that are computed), or `None`.
    pub slot_of: Vec<Option<usize>>,
    /// Size of each slot in bytes.
    pub slot_bytes: Vec<u64>,
}

impl Plan {
    /// Device bytes of all intermediate slots (what a run needs beyond weights and inputs).
    pub fn temp_bytes(&self) -> u64 {
        self.slot_bytes.iter().sum()
    }
}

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

    // Greedy best-fit slot assignment in execution order.
    let mut slot_of = vec![None; n_t];
    let mut slot_bytes: Vec<u64> = Vec::new();
    let mut free: Vec<usize> = Vec::new();
    let mut releases: Vec<Vec<usize>> = vec![Vec::new(); end + 1];
    for (pos, &i) in live_ops.iter().enumerate() {
        for (t, len) in graph.ops[i].outputs() {
            if !matches!(graph.tensors[t].kind, TensorKind::Temp) {
                continue;
            }
            let bytes = (len as u64 * 4).max(4);
            let pick = free
                .iter()
                .enumerate()
                .filter(|(_, &s)| slot_bytes[s] >= bytes)
                .min_by_key(|(_, &s)| slot_bytes[s])
                .map(|(j, _)| j)
                .or_else(|| free.iter().enumerate().max_by_key(|(_, &s)| slot_bytes[s]).map(|(j, _)| j));
            let slot = match pick {
                Some(j) => {
                    let s = free.swap_remove(j);
                    slot_bytes[s] = slot_bytes[s].max(bytes);
                    s
                }
                None => {
                    slot_bytes.push(bytes);
                    slot_bytes.len() - 1
                }
            };
            slot_of[t] = Some(slot);
            releases[last_use[t]].push(slot);
        }
        // Slots whose tensors were last read by this op become free for later ops.
        free.append(&mut releases[pos]);
    }
    Plan { live_ops, slot_of, slot_bytes }
}
