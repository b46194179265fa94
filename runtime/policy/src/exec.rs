//! The compiled executor: one f32 arena holding every intermediate value, and a list of steps over it.
//! `run` allocates nothing; all buffers are sized at compile time.
use crate::kernels::{Act, DenseWeights};

/// A slice of the arena.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Region {
    pub off: usize,
    pub len: usize,
}

impl Region {
    fn range(self) -> std::ops::Range<usize> {
        self.off..self.off + self.len
    }
}

/// A graph input or output bound to the arena.
#[derive(Debug, Clone)]
pub struct Port {
    pub name: String,
    pub shape: Vec<usize>,
    pub(crate) region: Region,
}

impl Port {
    pub fn len(&self) -> usize {
        self.region.len
    }
    pub fn is_empty(&self) -> bool {
        self.region.len == 0
    }
}

/// Where an elementwise operand comes from and how it broadcasts to the output.
#[derive(Debug, Clone)]
pub(crate) enum Operand {
    Dyn { region: Region, map: Broadcast },
    Const { data: Vec<f32>, map: Broadcast },
}

#[derive(Debug, Clone)]
pub(crate) enum Broadcast {
    /// Same number of elements as the output, same order.
    Direct,
    /// One value for every output element.
    Scalar,
    /// Output element i reads element idx[i].
    Index(Vec<u32>),
}

impl Broadcast {
    #[inline(always)]
    fn at(&self, src: &[f32], i: usize) -> f32 {
        match self {
            Broadcast::Direct => src[i],
            Broadcast::Scalar => src[0],
            Broadcast::Index(idx) => src[idx[i] as usize],
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
}

impl BinOp {
    #[inline(always)]
    pub(crate) fn eval(self, a: f32, b: f32) -> f32 {
        match self {
            BinOp::Add => a + b,
            BinOp::Sub => a - b,
            BinOp::Mul => a * b,
            BinOp::Div => a / b,
        }
    }
}

/// Source of a block copy (Concat).
#[derive(Debug, Clone, Copy)]
pub(crate) enum BlockSrc {
    Arena(usize),
    Const(usize),
}

/// Initial LSTM state source.
#[derive(Debug, Clone)]
pub(crate) enum StateSrc {
    Zero,
    Dyn(Region),
    Const(Vec<f32>),
}

#[derive(Debug, Clone)]
pub(crate) struct LstmStep {
    pub x: Region,
    pub h0: StateSrc,
    pub c0: StateSrc,
    pub h: Region,
    pub c: Region,
    pub input: usize,
    pub hidden: usize,
    /// [4H][I+H]: W and R side by side, ONNX gate order i, o, f, c.
    pub w: DenseWeights,
    /// Wb + Rb.
    pub bias: Vec<f32>,
    pub xh: Vec<f32>,
    pub gates: Vec<f32>,
    pub hbuf: Vec<f32>,
    pub cbuf: Vec<f32>,
}

#[derive(Debug, Clone)]
pub(crate) enum Step {
    /// y[i] = act(W x[i] + b) for each of `m` rows.
    Dense {
        x: Region,
        y: Region,
        m: usize,
        w: DenseWeights,
        bias: Option<Vec<f32>>,
        act: Act,
    },
    Lstm(Box<LstmStep>),
    Binary {
        op: BinOp,
        a: Operand,
        b: Operand,
        y: Region,
    },
    Unary {
        act: Act,
        x: Region,
        y: Region,
    },
    /// y[i] = src[idx[i]] (Slice).
    Gather {
        src: Region,
        idx: Vec<u32>,
        y: Region,
    },
    /// Mean over the middle axis of x viewed as [outer, n, inner] (ReduceMean over one axis or all).
    Mean {
        x: Region,
        y: Region,
        outer: usize,
        n: usize,
        inner: usize,
    },
    /// Block copies (Concat): (source, source offset, destination offset within y, length).
    Blocks {
        blocks: Vec<(BlockSrc, usize, usize, usize)>,
        consts: Vec<Vec<f32>>,
        y: Region,
    },
}

/// Read access to every part of the arena except the one being written.
struct Reader<'a> {
    left: &'a [f32],
    right: &'a [f32],
    right_off: usize,
}

impl Reader<'_> {
    #[inline(always)]
    fn get(&self, r: Region) -> &[f32] {
        if r.off + r.len <= self.left.len() {
            &self.left[r.range()]
        } else {
            assert!(
                r.off >= self.right_off,
                "executor region overlaps the step's output"
            );
            &self.right[r.off - self.right_off..r.off - self.right_off + r.len]
        }
    }
}

fn split_out(arena: &mut [f32], y: Region) -> (Reader<'_>, &mut [f32]) {
    let (left, rest) = arena.split_at_mut(y.off);
    let (mid, right) = rest.split_at_mut(y.len);
    (
        Reader {
            left,
            right,
            right_off: y.off + y.len,
        },
        mid,
    )
}

fn read_state<'a>(arena: &'a [f32], s: &'a StateSrc) -> Option<&'a [f32]> {
    match s {
        StateSrc::Zero => None,
        StateSrc::Dyn(r) => Some(&arena[r.range()]),
        StateSrc::Const(v) => Some(v),
    }
}

impl Step {
    #[inline]
    pub(crate) fn run(&mut self, arena: &mut [f32]) {
        match self {
            Step::Dense {
                x,
                y,
                m,
                w,
                bias,
                act,
            } => {
                let (rd, out) = split_out(arena, *y);
                let xs = rd.get(*x);
                let (k, n) = (w.cols(), w.rows());
                for i in 0..*m {
                    let yi = &mut out[i * n..(i + 1) * n];
                    w.gemv(&xs[i * k..(i + 1) * k], bias.as_deref(), yi);
                    act.apply(yi);
                }
            }
            Step::Lstm(l) => {
                let l = &mut **l;
                let (i_sz, h_sz) = (l.input, l.hidden);
                l.xh[..i_sz].copy_from_slice(&arena[l.x.range()]);
                // xh = [x, h, zero padding].
                match read_state(arena, &l.h0) {
                    Some(h) => l.xh[i_sz..i_sz + h_sz].copy_from_slice(h),
                    None => l.xh[i_sz..i_sz + h_sz].fill(0.0),
                }
                l.w.gemv(&l.xh, Some(&l.bias), &mut l.gates);
                // Gate activations as whole-slice passes so they vectorise: i, o, f sigmoid; c tanh.
                let (sig, cand) = l.gates.split_at_mut(3 * h_sz);
                Act::Sigmoid.apply(sig);
                Act::Tanh.apply(cand);
                let c0 = read_state(arena, &l.c0);
                let (ig, rest) = sig.split_at(h_sz);
                let (og, fg) = rest.split_at(h_sz);
                for j in 0..h_sz {
                    let cp = c0.map_or(0.0, |c| c[j]);
                    l.cbuf[j] = fg[j] * cp + ig[j] * cand[j];
                }
                l.hbuf.copy_from_slice(&l.cbuf);
                Act::Tanh.apply(&mut l.hbuf);
                for (h, o) in l.hbuf.iter_mut().zip(og) {
                    *h *= o;
                }
                arena[l.c.range()].copy_from_slice(&l.cbuf);
                arena[l.h.range()].copy_from_slice(&l.hbuf);
            }
            Step::Binary { op, a, b, y } => {
                let (rd, out) = split_out(arena, *y);
                let (sa, ma) = match a {
                    Operand::Dyn { region, map } => (rd.get(*region), &*map),
                    Operand::Const { data, map } => (&data[..], &*map),
                };
                let (sb, mb) = match b {
                    Operand::Dyn { region, map } => (rd.get(*region), &*map),
                    Operand::Const { data, map } => (&data[..], &*map),
                };
                let op = *op;
                if let (Broadcast::Direct, Broadcast::Direct) = (ma, mb) {
                    for ((o, &u), &v) in out.iter_mut().zip(sa).zip(sb) {
                        *o = op.eval(u, v);
                    }
                } else {
                    for (i, o) in out.iter_mut().enumerate() {
                        *o = op.eval(ma.at(sa, i), mb.at(sb, i));
                    }
                }
            }
            Step::Unary { act, x, y } => {
                let (rd, out) = split_out(arena, *y);
                out.copy_from_slice(rd.get(*x));
                act.apply(out);
            }
            Step::Gather { src, idx, y } => {
                let (rd, out) = split_out(arena, *y);
                let s = rd.get(*src);
                for (o, &i) in out.iter_mut().zip(idx.iter()) {
                    *o = s[i as usize];
                }
            }
            Step::Mean {
                x,
                y,
                outer,
                n,
                inner,
            } => {
                let (rd, out) = split_out(arena, *y);
                let xs = rd.get(*x);
                let (n, inner) = (*n, *inner);
                for o in 0..*outer {
                    for i in 0..inner {
                        let mut acc = 0.0f32;
                        for k in 0..n {
                            acc += xs[(o * n + k) * inner + i];
                        }
                        out[o * inner + i] = acc / n as f32;
                    }
                }
            }
            Step::Blocks { blocks, consts, y } => {
                let (rd, out) = split_out(arena, *y);
                for &(src, so, d, len) in blocks.iter() {
                    let s = match src {
                        BlockSrc::Arena(off) => rd.get(Region { off: off + so, len }),
                        BlockSrc::Const(k) => &consts[k][so..so + len],
                    };
                    out[d..d + len].copy_from_slice(s);
                }
            }
        }
    }
}

/// What `kino policy check` prints about the compiled program.
#[derive(Debug, Clone, Default)]
pub struct ExecSummary {
    /// One line per executed step.
    pub steps: Vec<String>,
    /// Nodes that became aliases (reshapes) or were folded at compile time.
    pub folded_nodes: usize,
    pub weight_bytes: usize,
    pub macs: usize,
    pub arena_floats: usize,
    pub isa: &'static str,
    /// Symbolic graph dimensions bound to 1 (batch 1).
    pub bound_dims: Vec<String>,
}

/// A compiled graph. Fill inputs with [`Executor::input_mut`], call [`Executor::run`], read [`Executor::output`].
#[derive(Debug, Clone)]
pub struct Executor {
    pub(crate) arena: Vec<f32>,
    pub(crate) steps: Vec<Step>,
    pub(crate) inputs: Vec<Port>,
    pub(crate) outputs: Vec<Port>,
    pub(crate) summary: ExecSummary,
}

impl Executor {
    pub fn inputs(&self) -> &[Port] {
        &self.inputs
    }
    pub fn outputs(&self) -> &[Port] {
        &self.outputs
    }
    pub fn input_index(&self, name: &str) -> Option<usize> {
        self.inputs.iter().position(|p| p.name == name)
    }
    pub fn output_index(&self, name: &str) -> Option<usize> {
        self.outputs.iter().position(|p| p.name == name)
    }
    pub fn input_mut(&mut self, i: usize) -> &mut [f32] {
        let r = self.inputs[i].region;
        &mut self.arena[r.range()]
    }
    pub fn output(&self, i: usize) -> &[f32] {
        let r = self.outputs[i].region;
        &self.arena[r.range()]
    }
    /// Copies output `o` into input `i` (recurrent state); lengths were checked when the pair was bound.
    pub fn feed_back(&mut self, o: usize, i: usize) {
        let (src, dst) = (self.outputs[o].region, self.inputs[i].region);
        assert_eq!(src.len, dst.len);
        self.arena.copy_within(src.range(), dst.off);
    }
    /// Runs every step once. Allocation-free.
    pub fn run(&mut self) {
        let arena = &mut self.arena[..];
        for s in self.steps.iter_mut() {
            s.run(arena);
        }
    }
    pub fn summary(&self) -> &ExecSummary {
        &self.summary
    }
}
