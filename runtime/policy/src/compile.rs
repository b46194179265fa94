//! ONNX IR → [`Executor`]: shape inference, constant folding, fusion of MatMul/Gemm + bias + activation into
//! dense layers, the LSTM op into one fused cell, and refusal of everything else with the node's name.
use std::collections::HashMap;

use crate::exec::{
    BinOp, BlockSrc, Broadcast, ExecSummary, Executor, LstmStep, Operand, Port, Region, StateSrc,
    Step,
};
use crate::kernels::{Act, DenseWeights, Isa, WeightPrecision};
use crate::onnx::{AttrValue, ConstData, ConstTensor, Dim, Node, OnnxModel};
use crate::PolicyError;

/// Choices made when compiling a graph.
#[derive(Debug, Clone, Copy)]
pub struct CompileOptions {
    /// Storage of dense-layer weights (f32 = exact).
    pub precision: WeightPrecision,
    pub isa: Isa,
}

impl Default for CompileOptions {
    fn default() -> Self {
        CompileOptions {
            precision: WeightPrecision::F32,
            isa: Isa::detect(),
        }
    }
}

/// The ops the executor accepts (everything else is refused by name).
pub const SUPPORTED_OPS: &[&str] = &[
    "Gemm",
    "MatMul",
    "Add",
    "Sub",
    "Mul",
    "Div",
    "Relu",
    "Elu",
    "Tanh",
    "Sigmoid",
    "Clip",
    "Sqrt",
    "Pow",
    "ReduceMean",
    "Identity",
    "Dropout",
    "Reshape",
    "Flatten",
    "Squeeze",
    "Unsqueeze",
    "Concat",
    "Slice",
    "Constant",
    "LSTM",
];

#[derive(Debug, Clone)]
enum Val {
    Const { shape: Vec<usize>, data: ConstData },
    Dyn { shape: Vec<usize>, region: Region },
}

impl Val {
    fn shape(&self) -> &[usize] {
        match self {
            Val::Const { shape, .. } | Val::Dyn { shape, .. } => shape,
        }
    }
}

struct Compiler<'m> {
    opts: CompileOptions,
    vals: HashMap<String, Val>,
    arena_len: usize,
    steps: Vec<Step>,
    lines: Vec<String>,
    /// Value name → index of the Dense step producing it (for bias/activation fusion).
    dense_out: HashMap<String, usize>,
    uses: HashMap<&'m str, usize>,
    folded: usize,
    weight_bytes: usize,
    macs: usize,
}

fn numel(s: &[usize]) -> usize {
    // Saturating: a hostile file's shapes must not wrap to a small count.
    s.iter().fold(1usize, |a, &d| a.saturating_mul(d))
}

/// The most floats the executor's arena may hold (256 MiB): KINO policies need a few thousand; a file whose
/// shapes add up to more is corrupt or hostile and is refused before anything that size is allocated.
pub const MAX_ARENA_FLOATS: usize = 1 << 26;

fn attr_i(n: &Node, name: &str) -> Option<i64> {
    match n.attr(name) {
        Some(AttrValue::Int(v)) => Some(*v),
        _ => None,
    }
}
fn attr_f(n: &Node, name: &str) -> Option<f32> {
    match n.attr(name) {
        Some(AttrValue::Float(v)) => Some(*v),
        _ => None,
    }
}
fn attr_ints(n: &Node, name: &str) -> Option<Vec<i64>> {
    match n.attr(name) {
        Some(AttrValue::Ints(v)) => Some(v.clone()),
        _ => None,
    }
}

/// Numpy broadcasting of two shapes.
fn broadcast_shape(a: &[usize], b: &[usize]) -> Option<Vec<usize>> {
    let r = a.len().max(b.len());
    let mut out = vec![0; r];
    for i in 0..r {
        let da = if i + a.len() >= r {
            a[i + a.len() - r]
        } else {
            1
        };
        let db = if i + b.len() >= r {
            b[i + b.len() - r]
        } else {
            1
        };
        out[i] = if da == db || db == 1 {
            da
        } else if da == 1 {
            db
        } else {
            return None;
        };
    }
    // Broadcasting multiplies sizes; the index map built from the result must stay bounded.
    (numel(&out) <= MAX_ARENA_FLOATS).then_some(out)
}

/// How an operand of shape `s` is read for each element of `out`.
fn broadcast_map(s: &[usize], out: &[usize]) -> Broadcast {
    if numel(s) == 1 {
        return Broadcast::Scalar;
    }
    let r = out.len();
    let padded: Vec<usize> = std::iter::repeat_n(1, r - s.len())
        .chain(s.iter().copied())
        .collect();
    if padded == out {
        return Broadcast::Direct;
    }
    let mut strides = vec![0usize; r];
    let mut acc = 1;
    for i in (0..r).rev() {
        strides[i] = if padded[i] == 1 { 0 } else { acc };
        acc *= padded[i];
    }
    let total = numel(out);
    let mut idx = Vec::with_capacity(total);
    let mut coord = vec![0usize; r];
    for _ in 0..total {
        idx.push(
            coord
                .iter()
                .zip(&strides)
                .map(|(c, s)| c * s)
                .sum::<usize>() as u32,
        );
        for d in (0..r).rev() {
            coord[d] += 1;
            if coord[d] < out[d] {
                break;
            }
            coord[d] = 0;
        }
    }
    Broadcast::Index(idx)
}

fn norm_axis(node: &Node, axis: i64, rank: usize) -> Result<usize, PolicyError> {
    let a = if axis < 0 { axis + rank as i64 } else { axis };
    if a < 0 || a as usize >= rank.max(1) {
        return Err(PolicyError::shape(
            &node.name,
            &node.op,
            format!("axis {axis} out of range for rank {rank}"),
        ));
    }
    Ok(a as usize)
}

impl<'m> Compiler<'m> {
    fn alloc(&mut self, len: usize) -> Region {
        let r = Region {
            off: self.arena_len,
            len,
        };
        self.arena_len = self.arena_len.saturating_add(len);
        r
    }

    fn get(&self, node: &Node, name: &str) -> Result<&Val, PolicyError> {
        self.vals
            .get(name)
            .ok_or_else(|| PolicyError::UnknownValue {
                node: node.name.clone(),
                value: name.to_string(),
            })
    }

    fn input(&self, node: &Node, k: usize) -> Result<Option<&Val>, PolicyError> {
        match node.inputs.get(k) {
            Some(n) if !n.is_empty() => Ok(Some(self.get(node, n)?)),
            _ => Ok(None),
        }
    }

    fn required(&self, node: &Node, k: usize) -> Result<&Val, PolicyError> {
        self.input(node, k)?.ok_or_else(|| {
            PolicyError::shape(&node.name, &node.op, format!("input {k} is required"))
        })
    }

    fn const_f32(
        &self,
        node: &Node,
        k: usize,
        what: &str,
    ) -> Result<(Vec<usize>, Vec<f32>), PolicyError> {
        match self.required(node, k)? {
            Val::Const { shape, data: ConstData::F32(d) } => Ok((shape.clone(), d.clone())),
            Val::Const { .. } => Err(PolicyError::config(&node.name, &node.op, format!("{what} must be float32"))),
            Val::Dyn { .. } => Err(PolicyError::config(
                &node.name,
                &node.op,
                format!("{what} ('{}') must be a constant (weights computed at run time are not supported)", node.inputs[k]),
            )),
        }
    }

    fn const_ints(
        &self,
        node: &Node,
        k: usize,
        what: &str,
    ) -> Result<Option<Vec<i64>>, PolicyError> {
        match self.input(node, k)? {
            None => Ok(None),
            Some(Val::Const {
                data: ConstData::I64(v),
                ..
            }) => Ok(Some(v.clone())),
            Some(_) => Err(PolicyError::config(
                &node.name,
                &node.op,
                format!("{what} must be a constant int64 tensor"),
            )),
        }
    }

    fn set(&mut self, name: &str, v: Val) {
        if !name.is_empty() {
            self.vals.insert(name.to_string(), v);
        }
    }

    fn single_use(&self, name: &str) -> bool {
        self.uses.get(name).copied().unwrap_or(0) == 1
    }

    fn node(&mut self, node: &'m Node) -> Result<(), PolicyError> {
        if !(node.domain.is_empty() || node.domain == "ai.onnx")
            || !SUPPORTED_OPS.contains(&node.op.as_str())
        {
            return Err(PolicyError::UnsupportedOp {
                node: node.name.clone(),
                op: node.op.clone(),
                domain: node.domain.clone(),
            });
        }
        let out0 = node.outputs.first().cloned().unwrap_or_default();
        match node.op.as_str() {
            "Constant" => {
                let t = match node.attrs.first() {
                    Some((_, AttrValue::Tensor(t))) => t.clone(),
                    Some((k, AttrValue::Float(f))) if k == "value_float" => ConstTensor {
                        name: out0.clone(),
                        shape: vec![],
                        data: ConstData::F32(vec![*f]),
                    },
                    Some((k, AttrValue::Floats(f))) if k == "value_floats" => ConstTensor {
                        name: out0.clone(),
                        shape: vec![f.len()],
                        data: ConstData::F32(f.clone()),
                    },
                    Some((k, AttrValue::Int(i))) if k == "value_int" => ConstTensor {
                        name: out0.clone(),
                        shape: vec![],
                        data: ConstData::I64(vec![*i]),
                    },
                    Some((k, AttrValue::Ints(i))) if k == "value_ints" => ConstTensor {
                        name: out0.clone(),
                        shape: vec![i.len()],
                        data: ConstData::I64(i.clone()),
                    },
                    other => {
                        return Err(PolicyError::config(
                            &node.name,
                            "Constant",
                            format!("unsupported value attribute {other:?}"),
                        ))
                    }
                };
                if let ConstData::F32(d) = &t.data {
                    check_finite(&out0, d)?;
                }
                self.set(
                    &out0,
                    Val::Const {
                        shape: t.shape,
                        data: t.data,
                    },
                );
                self.folded += 1;
            }
            "Identity" | "Dropout" => {
                let v = self.required(node, 0)?.clone();
                self.set(&out0, v);
                self.folded += 1;
            }
            "Reshape" | "Flatten" | "Squeeze" | "Unsqueeze" => {
                let v = self.required(node, 0)?.clone();
                let s = v.shape().to_vec();
                let new = match node.op.as_str() {
                    "Reshape" => {
                        let spec = self.const_ints(node, 1, "shape")?.ok_or_else(|| {
                            PolicyError::shape(&node.name, "Reshape", "missing shape input")
                        })?;
                        reshape(node, &s, &spec)?
                    }
                    "Flatten" => {
                        let a = norm_axis(node, attr_i(node, "axis").unwrap_or(1), s.len() + 1)?;
                        vec![numel(&s[..a]), numel(&s[a..])]
                    }
                    "Squeeze" => {
                        let axes = match self.const_ints(node, 1, "axes")? {
                            Some(a) => Some(a),
                            None => attr_ints(node, "axes"),
                        };
                        match axes {
                            None => s.iter().copied().filter(|&d| d != 1).collect(),
                            Some(axes) => {
                                let axes: Vec<usize> = axes
                                    .iter()
                                    .map(|&a| norm_axis(node, a, s.len()))
                                    .collect::<Result<_, _>>()?;
                                for &a in &axes {
                                    if s[a] != 1 {
                                        return Err(PolicyError::shape(
                                            &node.name,
                                            "Squeeze",
                                            format!("axis {a} of {s:?} is not 1"),
                                        ));
                                    }
                                }
                                s.iter()
                                    .enumerate()
                                    .filter(|(i, _)| !axes.contains(i))
                                    .map(|(_, &d)| d)
                                    .collect()
                            }
                        }
                    }
                    _ => {
                        let axes = match self.const_ints(node, 1, "axes")? {
                            Some(a) => a,
                            None => attr_ints(node, "axes").ok_or_else(|| {
                                PolicyError::shape(&node.name, "Unsqueeze", "missing axes")
                            })?,
                        };
                        let r = s.len() + axes.len();
                        let axes: Vec<usize> = axes
                            .iter()
                            .map(|&a| norm_axis(node, a, r))
                            .collect::<Result<_, _>>()?;
                        let mut it = s.iter();
                        (0..r)
                            .map(|i| {
                                if axes.contains(&i) {
                                    1
                                } else {
                                    *it.next().unwrap_or(&1)
                                }
                            })
                            .collect()
                    }
                };
                if numel(&new) != numel(&s) {
                    return Err(PolicyError::shape(
                        &node.name,
                        &node.op,
                        format!("cannot reshape {s:?} to {new:?}"),
                    ));
                }
                let v = match v {
                    Val::Const { data, .. } => Val::Const { shape: new, data },
                    Val::Dyn { region, .. } => Val::Dyn { shape: new, region },
                };
                self.set(&out0, v);
                self.folded += 1;
            }
            "Gemm" => self.gemm(node)?,
            "MatMul" => self.matmul(node)?,
            "Add" | "Sub" | "Mul" | "Div" => self.binary(node)?,
            "Relu" | "Elu" | "Tanh" | "Sigmoid" | "Clip" | "Sqrt" | "Pow" => self.unary(node)?,
            "ReduceMean" => self.reduce_mean(node)?,
            "Concat" => self.concat(node)?,
            "Slice" => self.slice(node)?,
            "LSTM" => self.lstm(node)?,
            _ => unreachable!("op list and match arms agree"),
        }
        Ok(())
    }

    fn push_dense(
        &mut self,
        node: &Node,
        x: Region,
        (m, n, k): (usize, usize, usize),
        w: Vec<f32>,
        bias: Option<Vec<f32>>,
        out_shape: Vec<usize>,
    ) -> Result<(), PolicyError> {
        let weights =
            DenseWeights::new(n, k, w, self.opts.precision, self.opts.isa).map_err(|i| {
                PolicyError::Tensor {
                    tensor: node.inputs[1].clone(),
                    detail: format!(
                        "weight at flat index {i} does not fit in f16; use f32 or bf16"
                    ),
                }
            })?;
        self.weight_bytes += weights.bytes();
        self.macs += m * n * k;
        let y = self.alloc(m * n);
        self.dense_out
            .insert(node.outputs[0].clone(), self.steps.len());
        self.lines.push(format!(
            "dense {k} -> {n} ({}, from '{}')",
            self.opts.precision.name(),
            node.name
        ));
        self.steps.push(Step::Dense {
            x,
            y,
            m,
            w: weights,
            bias,
            act: Act::Identity,
        });
        self.set(
            &node.outputs[0],
            Val::Dyn {
                shape: out_shape,
                region: y,
            },
        );
        Ok(())
    }

    fn gemm(&mut self, node: &Node) -> Result<(), PolicyError> {
        let Val::Dyn {
            shape: a_shape,
            region: a,
        } = self.required(node, 0)?.clone()
        else {
            return Err(PolicyError::config(
                &node.name,
                "Gemm",
                "input A must be computed at run time (constant A is not supported)",
            ));
        };
        if attr_i(node, "transA").unwrap_or(0) != 0 {
            return Err(PolicyError::config(
                &node.name,
                "Gemm",
                "transA = 1 is not supported",
            ));
        }
        if a_shape.len() != 2 {
            return Err(PolicyError::shape(
                &node.name,
                "Gemm",
                format!("A must be 2-D, got {a_shape:?}"),
            ));
        }
        let (b_shape, b) = self.const_f32(node, 1, "B")?;
        if b_shape.len() != 2 {
            return Err(PolicyError::shape(
                &node.name,
                "Gemm",
                format!("B must be 2-D, got {b_shape:?}"),
            ));
        }
        let trans_b = attr_i(node, "transB").unwrap_or(0) != 0;
        let (m, k) = (a_shape[0], a_shape[1]);
        let (kb, n) = if trans_b {
            (b_shape[1], b_shape[0])
        } else {
            (b_shape[0], b_shape[1])
        };
        if kb != k {
            return Err(PolicyError::shape(
                &node.name,
                "Gemm",
                format!(
                    "A is {a_shape:?} but B{} is {b_shape:?}",
                    if trans_b { "ᵀ" } else { "" }
                ),
            ));
        }
        let alpha = attr_f(node, "alpha").unwrap_or(1.0);
        let beta = attr_f(node, "beta").unwrap_or(1.0);
        let mut w = if trans_b { b } else { transpose(&b, k, n) };
        if alpha != 1.0 {
            w.iter_mut().for_each(|v| *v *= alpha);
        }
        let bias = match self.input(node, 2)? {
            None => None,
            Some(_) => {
                let (c_shape, c) = self.const_f32(node, 2, "C")?;
                Some(bias_vector(node, &c_shape, &c, n, beta)?)
            }
        };
        self.push_dense(node, a, (m, n, k), w, bias, vec![m, n])
    }

    fn matmul(&mut self, node: &Node) -> Result<(), PolicyError> {
        let Val::Dyn {
            shape: a_shape,
            region: a,
        } = self.required(node, 0)?.clone()
        else {
            return Err(PolicyError::config(
                &node.name,
                "MatMul",
                "the first operand must be computed at run time",
            ));
        };
        let (b_shape, b) = self.const_f32(node, 1, "B")?;
        if b_shape.len() != 2 || a_shape.is_empty() {
            return Err(PolicyError::shape(
                &node.name,
                "MatMul",
                format!("need A [..., K] and constant B [K, N], got {a_shape:?} x {b_shape:?}"),
            ));
        }
        let k = *a_shape.last().expect("non-empty");
        if b_shape[0] != k {
            return Err(PolicyError::shape(
                &node.name,
                "MatMul",
                format!("A is {a_shape:?} but B is {b_shape:?}"),
            ));
        }
        let n = b_shape[1];
        let m = numel(&a_shape[..a_shape.len() - 1]);
        let mut out = a_shape.clone();
        *out.last_mut().expect("non-empty") = n;
        self.push_dense(node, a, (m, n, k), transpose(&b, k, n), None, out)
    }

    fn binary(&mut self, node: &Node) -> Result<(), PolicyError> {
        let op = match node.op.as_str() {
            "Add" => BinOp::Add,
            "Sub" => BinOp::Sub,
            "Mul" => BinOp::Mul,
            _ => BinOp::Div,
        };
        let a = self.required(node, 0)?.clone();
        let b = self.required(node, 1)?.clone();
        let out = broadcast_shape(a.shape(), b.shape()).ok_or_else(|| {
            PolicyError::shape(
                &node.name,
                &node.op,
                format!("cannot broadcast {:?} with {:?}", a.shape(), b.shape()),
            )
        })?;
        // Constant folding.
        if let (
            Val::Const {
                shape: sa,
                data: ConstData::F32(da),
            },
            Val::Const {
                shape: sb,
                data: ConstData::F32(db),
            },
        ) = (&a, &b)
        {
            let (ma, mb) = (broadcast_map(sa, &out), broadcast_map(sb, &out));
            let data = (0..numel(&out))
                .map(|i| op.eval(at(&ma, da, i), at(&mb, db, i)))
                .collect();
            self.set(
                &node.outputs[0],
                Val::Const {
                    shape: out,
                    data: ConstData::F32(data),
                },
            );
            self.folded += 1;
            return Ok(());
        }
        // Bias fusion: Dense output (used only here) + constant vector over its last axis.
        if op == BinOp::Add || op == BinOp::Sub {
            for (dyn_v, const_v, dyn_first) in [(&a, &b, true), (&b, &a, false)] {
                if op == BinOp::Sub && !dyn_first {
                    continue;
                }
                if let (
                    Val::Dyn { shape: ds, region },
                    Val::Const {
                        shape: cs,
                        data: ConstData::F32(cd),
                    },
                ) = (dyn_v, const_v)
                {
                    let src_name = &node.inputs[if dyn_first { 0 } else { 1 }];
                    let n = *ds.last().unwrap_or(&0);
                    let is_vec = numel(cs) == n
                        && cs.iter().rev().skip(1).all(|&d| d == 1)
                        && cs.last() == Some(&n)
                        && out == *ds;
                    if let (Some(&si), true, true) = (
                        self.dense_out.get(src_name.as_str()),
                        is_vec,
                        self.single_use(src_name),
                    ) {
                        if let Step::Dense {
                            bias,
                            act: Act::Identity,
                            ..
                        } = &mut self.steps[si]
                        {
                            let b = bias.get_or_insert_with(|| vec![0.0; n]);
                            for (bv, &c) in b.iter_mut().zip(cd) {
                                *bv = if op == BinOp::Add { *bv + c } else { *bv - c };
                            }
                            let region = *region;
                            self.dense_out.insert(node.outputs[0].clone(), si);
                            self.lines[si].push_str(" + bias");
                            self.set(&node.outputs[0], Val::Dyn { shape: out, region });
                            self.folded += 1;
                            return Ok(());
                        }
                    }
                }
            }
        }
        let operand = |v: &Val| -> Result<Operand, PolicyError> {
            let map = broadcast_map(v.shape(), &out);
            match v {
                Val::Dyn { region, .. } => Ok(Operand::Dyn {
                    region: *region,
                    map,
                }),
                Val::Const {
                    data: ConstData::F32(d),
                    ..
                } => Ok(Operand::Const {
                    data: d.clone(),
                    map,
                }),
                Val::Const { .. } => Err(PolicyError::config(
                    &node.name,
                    &node.op,
                    "integer operands are not supported",
                )),
            }
        };
        let (oa, ob) = (operand(&a)?, operand(&b)?);
        let y = self.alloc(numel(&out));
        self.lines.push(format!(
            "{} {:?} ('{}')",
            node.op.to_lowercase(),
            out,
            node.name
        ));
        self.steps.push(Step::Binary {
            op,
            a: oa,
            b: ob,
            y,
        });
        self.set(
            &node.outputs[0],
            Val::Dyn {
                shape: out,
                region: y,
            },
        );
        Ok(())
    }

    fn unary(&mut self, node: &Node) -> Result<(), PolicyError> {
        let act = match node.op.as_str() {
            "Relu" => Act::Relu,
            "Elu" => Act::Elu(attr_f(node, "alpha").unwrap_or(1.0)),
            "Tanh" => Act::Tanh,
            "Sigmoid" => Act::Sigmoid,
            "Sqrt" => Act::Sqrt,
            "Pow" => match self.input(node, 1)? {
                Some(Val::Const {
                    data: ConstData::F32(d),
                    ..
                }) if d.len() == 1 => Act::Pow(d[0]),
                _ => {
                    return Err(PolicyError::config(
                        &node.name,
                        "Pow",
                        "the exponent must be a constant float32 scalar",
                    ))
                }
            },
            _ => {
                let bound = |k: usize, attr: &str, dflt: f32| -> Result<f32, PolicyError> {
                    match self.input(node, k)? {
                        Some(Val::Const {
                            data: ConstData::F32(d),
                            ..
                        }) if d.len() == 1 => Ok(d[0]),
                        Some(_) => Err(PolicyError::config(
                            &node.name,
                            "Clip",
                            "bounds must be constant scalars",
                        )),
                        None => Ok(attr_f(node, attr).unwrap_or(dflt)),
                    }
                };
                Act::Clip(
                    bound(1, "min", f32::NEG_INFINITY)?,
                    bound(2, "max", f32::INFINITY)?,
                )
            }
        };
        let x = self.required(node, 0)?.clone();
        let Val::Dyn { shape, region } = x else {
            return Err(PolicyError::config(
                &node.name,
                &node.op,
                "activation of a constant is not supported",
            ));
        };
        let src = &node.inputs[0];
        if let (Some(&si), true) = (self.dense_out.get(src.as_str()), self.single_use(src)) {
            if let Step::Dense {
                act: a @ Act::Identity,
                ..
            } = &mut self.steps[si]
            {
                *a = act;
                self.lines[si].push_str(&format!(" + {}", act.name()));
                self.set(&node.outputs[0], Val::Dyn { shape, region });
                self.folded += 1;
                return Ok(());
            }
        }
        let y = self.alloc(region.len);
        self.lines
            .push(format!("{} {:?} ('{}')", act.name(), shape, node.name));
        self.steps.push(Step::Unary { act, x: region, y });
        self.set(&node.outputs[0], Val::Dyn { shape, region: y });
        Ok(())
    }

    /// ReduceMean over one axis (or over all axes), axes from the attribute (opset < 18) or the second input.
    fn reduce_mean(&mut self, node: &Node) -> Result<(), PolicyError> {
        let x = self.required(node, 0)?.clone();
        let Val::Dyn { shape, region } = x else {
            return Err(PolicyError::config(
                &node.name,
                "ReduceMean",
                "reducing a constant is not supported",
            ));
        };
        let axes = match self.const_ints(node, 1, "axes")? {
            Some(a) => Some(a),
            None => attr_ints(node, "axes"),
        };
        let keep = attr_i(node, "keepdims").unwrap_or(1) != 0;
        let axes: Vec<usize> = match axes {
            Some(a) if !a.is_empty() => a
                .iter()
                .map(|&v| norm_axis(node, v, shape.len()))
                .collect::<Result<_, _>>()?,
            _ if attr_i(node, "noop_with_empty_axes").unwrap_or(0) != 0 => {
                return Err(PolicyError::config(
                    &node.name,
                    "ReduceMean",
                    "noop_with_empty_axes = 1 is not supported",
                ))
            }
            _ => (0..shape.len()).collect(),
        };
        let (lo, hi) = (
            *axes.iter().min().unwrap_or(&0),
            *axes.iter().max().unwrap_or(&0),
        );
        // Reduced axes must be one contiguous block (one axis, or all of them).
        if hi + 1 - lo != axes.len() {
            return Err(PolicyError::config(
                &node.name,
                "ReduceMean",
                format!("axes {axes:?} are not contiguous"),
            ));
        }
        let (outer, n, inner) = (
            numel(&shape[..lo]),
            numel(&shape[lo..=hi]),
            numel(&shape[hi + 1..]),
        );
        let out: Vec<usize> = shape
            .iter()
            .enumerate()
            .filter_map(|(i, &d)| {
                if i < lo || i > hi {
                    Some(d)
                } else if keep {
                    Some(1)
                } else {
                    None
                }
            })
            .collect();
        let y = self.alloc(outer * inner);
        self.lines
            .push(format!("mean {shape:?} -> {out:?} ('{}')", node.name));
        self.steps.push(Step::Mean {
            x: region,
            y,
            outer,
            n,
            inner,
        });
        self.set(
            &node.outputs[0],
            Val::Dyn {
                shape: out,
                region: y,
            },
        );
        Ok(())
    }

    fn concat(&mut self, node: &Node) -> Result<(), PolicyError> {
        let parts: Vec<Val> = (0..node.inputs.len())
            .map(|k| self.required(node, k).cloned())
            .collect::<Result<_, _>>()?;
        let first = parts
            .first()
            .ok_or_else(|| PolicyError::shape(&node.name, "Concat", "no inputs"))?
            .shape()
            .to_vec();
        let axis = norm_axis(node, attr_i(node, "axis").unwrap_or(0), first.len())?;
        let mut out = first.clone();
        out[axis] = 0;
        for p in &parts {
            let s = p.shape();
            if s.len() != first.len()
                || s.iter()
                    .enumerate()
                    .any(|(i, &d)| i != axis && d != first[i])
            {
                return Err(PolicyError::shape(
                    &node.name,
                    "Concat",
                    format!("inputs {first:?} and {s:?} differ off axis {axis}"),
                ));
            }
            out[axis] += s[axis];
        }
        let outer = numel(&first[..axis]);
        let inner = numel(&first[axis + 1..]);
        let mut blocks = Vec::new();
        let mut consts = Vec::new();
        let mut all_const = true;
        let mut srcs = Vec::new();
        for p in &parts {
            match p {
                Val::Dyn { region, .. } => {
                    all_const = false;
                    srcs.push(BlockSrc::Arena(region.off));
                }
                Val::Const {
                    data: ConstData::F32(d),
                    ..
                } => {
                    srcs.push(BlockSrc::Const(consts.len()));
                    consts.push(d.clone());
                }
                Val::Const { .. } => {
                    return Err(PolicyError::config(
                        &node.name,
                        "Concat",
                        "integer tensors are not supported",
                    ))
                }
            }
        }
        let row: usize = out[axis] * inner;
        for o in 0..outer {
            let mut d = o * row;
            for (p, src) in parts.iter().zip(&srcs) {
                let len = p.shape()[axis] * inner;
                blocks.push((*src, o * len, d, len));
                d += len;
            }
        }
        if all_const {
            let mut data = vec![0.0; numel(&out)];
            for &(src, so, d, len) in &blocks {
                if let BlockSrc::Const(k) = src {
                    data[d..d + len].copy_from_slice(&consts[k][so..so + len]);
                }
            }
            self.set(
                &node.outputs[0],
                Val::Const {
                    shape: out,
                    data: ConstData::F32(data),
                },
            );
            self.folded += 1;
            return Ok(());
        }
        let y = self.alloc(numel(&out));
        self.lines
            .push(format!("concat {:?} ('{}')", out, node.name));
        self.steps.push(Step::Blocks { blocks, consts, y });
        self.set(
            &node.outputs[0],
            Val::Dyn {
                shape: out,
                region: y,
            },
        );
        Ok(())
    }

    fn slice(&mut self, node: &Node) -> Result<(), PolicyError> {
        let x = self.required(node, 0)?.clone();
        let s = x.shape().to_vec();
        let (starts, ends, axes, steps) = if node.inputs.len() >= 3 {
            (
                self.const_ints(node, 1, "starts")?.unwrap_or_default(),
                self.const_ints(node, 2, "ends")?.unwrap_or_default(),
                self.const_ints(node, 3, "axes")?,
                self.const_ints(node, 4, "steps")?,
            )
        } else {
            (
                attr_ints(node, "starts").unwrap_or_default(),
                attr_ints(node, "ends").unwrap_or_default(),
                attr_ints(node, "axes"),
                None,
            )
        };
        if starts.len() != ends.len() {
            return Err(PolicyError::shape(
                &node.name,
                "Slice",
                "starts and ends differ in length",
            ));
        }
        let axes: Vec<i64> = axes.unwrap_or_else(|| (0..starts.len() as i64).collect());
        let steps = steps.unwrap_or_else(|| vec![1; starts.len()]);
        // Per axis: (start, step, count).
        let mut spec: Vec<(i64, i64, usize)> = s.iter().map(|&d| (0, 1, d)).collect();
        for (j, &ax) in axes.iter().enumerate() {
            let a = norm_axis(node, ax, s.len())?;
            let d = s[a] as i64;
            let st = steps[j];
            if st == 0 {
                return Err(PolicyError::shape(&node.name, "Slice", "step 0"));
            }
            let fix = |v: i64| if v < 0 { v + d } else { v };
            let (b, e) = (fix(starts[j]), fix(ends[j]));
            let (b, e, cnt) = if st > 0 {
                let b = b.clamp(0, d);
                let e = e.clamp(0, d);
                (b, e, if e > b { (e - b + st - 1) / st } else { 0 })
            } else {
                let b = b.clamp(-1, d - 1);
                let e = e.clamp(-1, d - 1);
                (b, e, if b > e { (b - e - st - 1) / (-st) } else { 0 })
            };
            let _ = e;
            spec[a] = (b, st, cnt as usize);
        }
        let out: Vec<usize> = spec.iter().map(|t| t.2).collect();
        let mut strides = vec![1usize; s.len()];
        for i in (0..s.len().saturating_sub(1)).rev() {
            strides[i] = strides[i + 1] * s[i + 1];
        }
        let total = numel(&out);
        let mut idx = Vec::with_capacity(total);
        let mut coord = vec![0usize; out.len()];
        for _ in 0..total {
            let flat: i64 = coord
                .iter()
                .enumerate()
                .map(|(i, &c)| (spec[i].0 + c as i64 * spec[i].1) * strides[i] as i64)
                .sum();
            idx.push(flat as u32);
            for d in (0..out.len()).rev() {
                coord[d] += 1;
                if coord[d] < out[d] {
                    break;
                }
                coord[d] = 0;
            }
        }
        match x {
            Val::Const { data, .. } => {
                let data = match data {
                    ConstData::F32(d) => {
                        ConstData::F32(idx.iter().map(|&i| d[i as usize]).collect())
                    }
                    ConstData::I64(d) => {
                        ConstData::I64(idx.iter().map(|&i| d[i as usize]).collect())
                    }
                };
                self.set(&node.outputs[0], Val::Const { shape: out, data });
                self.folded += 1;
            }
            Val::Dyn { region, .. } => {
                let y = self.alloc(total);
                self.lines
                    .push(format!("slice {s:?} -> {out:?} ('{}')", node.name));
                self.steps.push(Step::Gather {
                    src: region,
                    idx,
                    y,
                });
                self.set(
                    &node.outputs[0],
                    Val::Dyn {
                        shape: out,
                        region: y,
                    },
                );
            }
        }
        Ok(())
    }

    fn lstm(&mut self, node: &Node) -> Result<(), PolicyError> {
        let n = &node.name;
        let cfg = |d: &str| PolicyError::config(n, "LSTM", d);
        if let Some(AttrValue::String(d)) = node.attr("direction") {
            if d != "forward" {
                return Err(cfg(&format!("direction '{d}' (only forward)")));
            }
        }
        if let Some(AttrValue::Strings(a)) = node.attr("activations") {
            if a.iter().map(|s| s.as_str()).ne(["Sigmoid", "Tanh", "Tanh"]) {
                return Err(cfg(&format!(
                    "activations {a:?} (only the default Sigmoid, Tanh, Tanh)"
                )));
            }
        }
        if node.attr("clip").is_some() {
            return Err(cfg("cell clipping"));
        }
        if attr_i(node, "input_forget").unwrap_or(0) != 0 {
            return Err(cfg("input_forget = 1"));
        }
        if attr_i(node, "layout").unwrap_or(0) != 0 {
            return Err(cfg("layout = 1"));
        }
        if self.input(node, 4)?.is_some() {
            return Err(cfg("sequence_lens input"));
        }
        if self.input(node, 7)?.is_some() {
            return Err(cfg("peephole weights P"));
        }
        let Val::Dyn {
            shape: xs,
            region: x,
        } = self.required(node, 0)?.clone()
        else {
            return Err(cfg("X must be computed at run time"));
        };
        if xs.len() != 3 || xs[0] != 1 || xs[1] != 1 {
            return Err(PolicyError::shape(
                n,
                "LSTM",
                format!("X must be [1, 1, input] (one step, batch 1), got {xs:?}"),
            ));
        }
        let i_sz = xs[2];
        let (ws, w) = self.const_f32(node, 1, "W")?;
        let (rs, r) = self.const_f32(node, 2, "R")?;
        if ws.len() != 3 || ws[0] != 1 || ws[2] != i_sz || ws[1] % 4 != 0 {
            return Err(PolicyError::shape(
                n,
                "LSTM",
                format!("W is {ws:?}, expected [1, 4H, {i_sz}]"),
            ));
        }
        let h_sz = ws[1] / 4;
        if let Some(hs) = attr_i(node, "hidden_size") {
            if hs as usize != h_sz {
                return Err(PolicyError::shape(
                    n,
                    "LSTM",
                    format!("hidden_size {hs} but W has 4H = {}", ws[1]),
                ));
            }
        }
        if rs != [1, 4 * h_sz, h_sz] {
            return Err(PolicyError::shape(
                n,
                "LSTM",
                format!("R is {rs:?}, expected [1, {}, {h_sz}]", 4 * h_sz),
            ));
        }
        let mut bias = vec![0.0f32; 4 * h_sz];
        if self.input(node, 3)?.is_some() {
            let (bs, b) = self.const_f32(node, 3, "B")?;
            if bs != [1, 8 * h_sz] {
                return Err(PolicyError::shape(
                    n,
                    "LSTM",
                    format!("B is {bs:?}, expected [1, {}]", 8 * h_sz),
                ));
            }
            for j in 0..4 * h_sz {
                bias[j] = b[j] + b[4 * h_sz + j];
            }
        }
        let state = |k: usize, what: &str| -> Result<StateSrc, PolicyError> {
            match self.input(node, k)? {
                None => Ok(StateSrc::Zero),
                Some(v) => {
                    if numel(v.shape()) != h_sz {
                        return Err(PolicyError::shape(
                            n,
                            "LSTM",
                            format!("{what} is {:?}, expected [1, 1, {h_sz}]", v.shape()),
                        ));
                    }
                    match v {
                        Val::Dyn { region, .. } => Ok(StateSrc::Dyn(*region)),
                        Val::Const {
                            data: ConstData::F32(d),
                            ..
                        } => Ok(StateSrc::Const(d.clone())),
                        Val::Const { .. } => Err(PolicyError::config(
                            n,
                            "LSTM",
                            format!("{what} must be float32"),
                        )),
                    }
                }
            }
        };
        let (h0, c0) = (state(5, "initial_h")?, state(6, "initial_c")?);
        // Rows padded with zeros to a multiple of 16 so the product has no scalar tail.
        let cols = (i_sz + h_sz).div_ceil(16) * 16;
        let mut wc = vec![0.0f32; 4 * h_sz * cols];
        for row in 0..4 * h_sz {
            wc[row * cols..row * cols + i_sz].copy_from_slice(&w[row * i_sz..(row + 1) * i_sz]);
            wc[row * cols + i_sz..row * cols + i_sz + h_sz]
                .copy_from_slice(&r[row * h_sz..(row + 1) * h_sz]);
        }
        let wd = DenseWeights::new(4 * h_sz, cols, wc, self.opts.precision, self.opts.isa)
            .map_err(|i| PolicyError::Tensor {
                tensor: node.inputs[1].clone(),
                detail: format!("weight {i} does not fit in f16"),
            })?;
        self.weight_bytes += wd.bytes();
        self.macs += 4 * h_sz * (i_sz + h_sz);
        let h = self.alloc(h_sz);
        let c = self.alloc(h_sz);
        self.lines.push(format!(
            "lstm {i_sz} -> {h_sz} (fused [W|R] {}x{cols}, {}, from '{n}')",
            4 * h_sz,
            self.opts.precision.name()
        ));
        self.steps.push(Step::Lstm(Box::new(LstmStep {
            x,
            h0,
            c0,
            h,
            c,
            input: i_sz,
            hidden: h_sz,
            w: wd,
            bias,
            xh: vec![0.0; cols],
            gates: vec![0.0; 4 * h_sz],
            hbuf: vec![0.0; h_sz],
            cbuf: vec![0.0; h_sz],
        })));
        let names: Vec<String> = (0..3)
            .map(|k| node.outputs.get(k).cloned().unwrap_or_default())
            .collect();
        self.set(
            &names[0],
            Val::Dyn {
                shape: vec![1, 1, 1, h_sz],
                region: h,
            },
        );
        self.set(
            &names[1],
            Val::Dyn {
                shape: vec![1, 1, h_sz],
                region: h,
            },
        );
        self.set(
            &names[2],
            Val::Dyn {
                shape: vec![1, 1, h_sz],
                region: c,
            },
        );
        Ok(())
    }
}

fn at(m: &Broadcast, d: &[f32], i: usize) -> f32 {
    match m {
        Broadcast::Direct => d[i],
        Broadcast::Scalar => d[0],
        Broadcast::Index(idx) => d[idx[i] as usize],
    }
}

fn transpose(b: &[f32], k: usize, n: usize) -> Vec<f32> {
    let mut w = vec![0.0; k * n];
    for i in 0..k {
        for j in 0..n {
            w[j * k + i] = b[i * n + j];
        }
    }
    w
}

fn bias_vector(
    node: &Node,
    shape: &[usize],
    c: &[f32],
    n: usize,
    beta: f32,
) -> Result<Vec<f32>, PolicyError> {
    let v: Vec<f32> = if c.len() == 1 {
        vec![c[0]; n]
    } else if c.len() == n && shape.last() == Some(&n) {
        c.to_vec()
    } else {
        return Err(PolicyError::shape(
            &node.name,
            &node.op,
            format!("bias C is {shape:?}, expected [{n}] or a scalar"),
        ));
    };
    Ok(v.into_iter().map(|x| x * beta).collect())
}

fn reshape(node: &Node, s: &[usize], spec: &[i64]) -> Result<Vec<usize>, PolicyError> {
    let mut out = Vec::with_capacity(spec.len());
    let mut infer = None;
    for (i, &d) in spec.iter().enumerate() {
        match d {
            0 => out.push(*s.get(i).ok_or_else(|| {
                PolicyError::shape(&node.name, "Reshape", "0 refers past the input rank")
            })?),
            -1 if infer.is_none() => {
                infer = Some(i);
                out.push(1);
            }
            d if d > 0 => out.push(d as usize),
            _ => {
                return Err(PolicyError::shape(
                    &node.name,
                    "Reshape",
                    format!("bad target shape {spec:?}"),
                ))
            }
        }
    }
    if let Some(i) = infer {
        let known = numel(&out);
        if known == 0 || !numel(s).is_multiple_of(known) {
            return Err(PolicyError::shape(
                &node.name,
                "Reshape",
                format!("cannot reshape {s:?} to {spec:?}"),
            ));
        }
        out[i] = numel(s) / known;
    }
    Ok(out)
}

fn check_finite(name: &str, d: &[f32]) -> Result<(), PolicyError> {
    if let Some((index, &value)) = d.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(PolicyError::NonFiniteWeight {
            tensor: name.to_string(),
            index,
            value,
        });
    }
    Ok(())
}

/// Compiles a decoded model.
pub fn compile(model: &OnnxModel, opts: CompileOptions) -> Result<Executor, PolicyError> {
    let mut uses: HashMap<&str, usize> = HashMap::new();
    for n in &model.nodes {
        for i in &n.inputs {
            *uses.entry(i.as_str()).or_default() += 1;
        }
    }
    for o in &model.outputs {
        *uses.entry(o.name.as_str()).or_default() += 1;
    }
    let mut c = Compiler {
        opts,
        vals: HashMap::new(),
        arena_len: 0,
        steps: Vec::new(),
        lines: Vec::new(),
        dense_out: HashMap::new(),
        uses,
        folded: 0,
        weight_bytes: 0,
        macs: 0,
    };
    for t in &model.initializers {
        if let ConstData::F32(d) = &t.data {
            check_finite(&t.name, d)?;
        }
        c.vals.insert(
            t.name.clone(),
            Val::Const {
                shape: t.shape.clone(),
                data: t.data.clone(),
            },
        );
    }
    let mut bound_dims = Vec::new();
    let mut inputs = Vec::new();
    for i in &model.inputs {
        if i.elem_type != 1 {
            return Err(PolicyError::Tensor {
                tensor: i.name.clone(),
                detail: format!(
                    "graph input has element type {} (only float32)",
                    i.elem_type
                ),
            });
        }
        for (k, d) in i.dims.iter().enumerate() {
            if let Dim::Symbolic(s) = d {
                bound_dims.push(format!("{}[{k}] '{s}' = 1", i.name));
            }
        }
        let shape = i.bound_shape();
        let region = c.alloc(numel(&shape));
        c.vals.insert(
            i.name.clone(),
            Val::Dyn {
                shape: shape.clone(),
                region,
            },
        );
        inputs.push(Port {
            name: i.name.clone(),
            shape,
            region,
        });
    }
    for n in &model.nodes {
        c.node(n)?;
    }
    let mut const_outputs = Vec::new();
    let mut outputs = Vec::new();
    for o in &model.outputs {
        let v = c
            .vals
            .get(&o.name)
            .ok_or_else(|| PolicyError::MissingOutput(o.name.clone()))?
            .clone();
        let (shape, region) = match v {
            Val::Dyn { shape, region } => (shape, region),
            Val::Const {
                shape,
                data: ConstData::F32(d),
            } => {
                let r = c.alloc(d.len());
                const_outputs.push((r, d));
                (shape, r)
            }
            Val::Const { .. } => {
                return Err(PolicyError::Tensor {
                    tensor: o.name.clone(),
                    detail: "integer graph outputs are not supported".into(),
                })
            }
        };
        let declared = o.bound_shape();
        if !o.dims.is_empty() && numel(&declared) != numel(&shape) {
            return Err(PolicyError::Tensor {
                tensor: o.name.clone(),
                detail: format!("graph declares shape {declared:?}, the nodes compute {shape:?}"),
            });
        }
        outputs.push(Port {
            name: o.name.clone(),
            shape,
            region,
        });
    }
    if c.arena_len > MAX_ARENA_FLOATS {
        return Err(PolicyError::Tensor {
            tensor: "<arena>".into(),
            detail: format!(
                "the graph's values need {} floats, more than the executor's limit of {MAX_ARENA_FLOATS}",
                c.arena_len
            ),
        });
    }
    let mut arena = vec![0.0f32; c.arena_len];
    for (r, d) in const_outputs {
        arena[r.off..r.off + r.len].copy_from_slice(&d);
    }
    let summary = ExecSummary {
        steps: c.lines,
        folded_nodes: c.folded,
        weight_bytes: c.weight_bytes,
        macs: c.macs,
        arena_floats: c.arena_len,
        isa: opts.isa.name(),
        bound_dims,
    };
    Ok(Executor {
        arena,
        steps: c.steps,
        inputs,
        outputs,
        summary,
    })
}
