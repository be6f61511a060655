//! Runs a graph on the host with the kernels' CPU references: the executable
//! meaning of a graph, used to check the GPU executor and the model.

use std::collections::HashMap;

use super::ir::{ConstData, Graph, TensorKind};
pub use crate::kernels::op::Value;
use crate::kernels::op::{TensorId, Tensors};
use crate::{Error, Result};

struct Host<'a>(&'a [Option<Value>]);

impl Tensors<Value> for Host<'_> {
    fn get(&self, t: TensorId) -> &Value {
        self.0[t].as_ref().expect("graph checked: defined before use")
    }
}

/// Runs every op (no dead-node removal: the reference runs everything) and
/// returns the graph's outputs by output name plus every other tensor by
/// tensor name; inputs are given by name.
pub fn run(graph: &Graph, inputs: &HashMap<String, Vec<f32>>) -> Result<HashMap<String, Value>> {
    let mut vals: Vec<Option<Value>> = graph
        .tensors
        .iter()
        .map(|t| match &t.kind {
            TensorKind::Const(ConstData::F32(v)) => Ok(Some(Value::F32(v.clone()))),
            TensorKind::Const(ConstData::U32(v)) => Ok(Some(Value::U32(v.clone()))),
            TensorKind::Input => inputs
                .get(&t.name)
                .map(|v| Some(Value::F32(v.clone())))
                .ok_or_else(|| Error::invalid(format!("graph input {} not given", t.name))),
            TensorKind::Temp => Ok(None),
        })
        .collect::<Result<_>>()?;
    for op in &graph.ops {
        for (t, v) in op.run_cpu(&Host(&vals))? {
            vals[t] = Some(v);
        }
    }
    let mut named: HashMap<String, Value> =
        graph.outputs.iter().filter_map(|(n, t)| vals[*t].clone().map(|v| (n.clone(), v))).collect();
    for (t, v) in graph.tensors.iter().zip(vals) {
        if let Some(v) = v {
            named.entry(t.name.clone()).or_insert(v);
        }
    }
    Ok(named)
}
