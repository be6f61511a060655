//! Runs a graph on the host with the kernels' CPU references: the executable
//! meaning of a graph, used to check the GPU executor and the model.

use std::collections::HashMap;

use super::ir::{ConstData, Graph, Op, TensorKind};
use crate::kernels::{attention, elementwise, fps, gather, interp3, knn, matmul, maxpool, pair_linear};
use crate::{Error, Result};

#[derive(Clone, Debug)]
pub enum Value {
    F32(Vec<f32>),
    U32(Vec<u32>),
}

impl Value {
    pub fn f32(&self) -> &[f32] {
        match self {
            Value::F32(v) => v,
            Value::U32(_) => panic!("expected f32 tensor"),
        }
    }
    pub fn u32(&self) -> &[u32] {
        match self {
            Value::U32(v) => v,
            Value::F32(_) => panic!("expected u32 tensor"),
        }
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
        let get = |t: usize| vals[t].as_ref().expect("graph checked: defined before use");
        let outs: Vec<(usize, Value)> = match op {
            Op::Fps { xyz, out, batch, n, m } => vec![(*out, Value::U32(fps::fps_cpu(get(*xyz).f32(), *batch, *n, *m)?))],
            Op::Knn { query, source, idx, dist2, batch, nq, ns, k } => {
                let (i, d) = knn::knn_cpu(get(*query).f32(), get(*source).f32(), *batch, *nq, *ns, *k)?;
                vec![(*idx, Value::U32(i)), (*dist2, Value::F32(d))]
            }
            Op::Gather { src, idx, out, shape } => {
                vec![(*out, Value::F32(gather::gather_cpu(*shape, get(*src).f32(), get(*idx).u32())))]
            }
            Op::Matmul { x, w, bias, out, rows, cin, cout, relu } => {
                let b = bias.map(|b| get(b).f32());
                vec![(*out, Value::F32(matmul::matmul_cpu(get(*x).f32(), get(*w).f32(), b, *rows, *cin, *cout, *relu)))]
            }
            Op::MatmulMaxPool { x, w, bias, out, rows, k, cin, cout, relu } => {
                let b = bias.map(|b| get(b).f32());
                vec![(
                    *out,
                    Value::F32(matmul::matmul_maxpool_cpu(get(*x).f32(), get(*w).f32(), b, *rows, *k, *cin, *cout, *relu)),
                )]
            }
            Op::PairLinear { a, p, idx, norm, out, shape } => {
                let nrm = norm.map(|(q, s, w)| (get(q).f32(), get(s).f32(), get(w).f32()));
                vec![(*out, Value::F32(pair_linear::pair_linear_cpu(*shape, get(*a).f32(), get(*p).f32(), get(*idx).u32(), nrm)))]
            }
            Op::MaxPool { x, out, g, k, c } => vec![(*out, Value::F32(maxpool::maxpool_cpu(get(*x).f32(), *g, *k, *c)))],
            Op::Attention { logits, values, out, g, k, c } => {
                vec![(*out, Value::F32(attention::attention_cpu(get(*logits).f32(), get(*values).f32(), *g, *k, *c)))]
            }
            Op::Interp3 { idx, dist2, feats, out, batch, nq, ns, c } => vec![(
                *out,
                Value::F32(interp3::interp3_cpu(get(*idx).u32(), get(*dist2).f32(), get(*feats).f32(), *batch, *nq, *ns, *c)),
            )],
            Op::Add { a, b, out, n } => {
                vec![(*out, Value::F32(elementwise::add_cpu(&get(*a).f32()[..*n], &get(*b).f32()[..*n])))]
            }
            Op::Concat { parts, out, rows } => {
                let cd: usize = parts.iter().map(|p| p.1).sum();
                let mut dst = vec![0f32; rows * cd];
                let mut offset = 0;
                for (t, cs) in parts {
                    elementwise::copy_channels_cpu(get(*t).f32(), &mut dst, *rows, *cs, cd, offset);
                    offset += cs;
                }
                vec![(*out, Value::F32(dst))]
            }
            Op::Slice { src, out, start, len } => {
                let v = match get(*src) {
                    Value::F32(v) => Value::F32(v[*start..start + len].to_vec()),
                    Value::U32(v) => Value::U32(v[*start..start + len].to_vec()),
                };
                vec![(*out, v)]
            }
        };
        for (t, v) in outs {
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
