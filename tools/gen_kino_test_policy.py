#!/usr/bin/env python3
"""Generates UNTRAINED ONNX policies with random weights for KINO-RT tests and benchmarks.

Nothing here is a trained controller: the weights are random (PyTorch's default Linear init,
U(-1/sqrt(fan_in), 1/sqrt(fan_in)), from numpy's PCG64 with the given seed), so the same arguments always give
the same file. Two uses:

  mlp     an rsl_rl-style actor (Gemm with transB=1 + activation per hidden layer, opset 17): the KINO-layout
          test policy (e.g. 1460-512-256-128-29, ELU). `--layout/--perm` export the same network with its joint
          order permuted (used to check that name mapping makes Isaac Lab and SDK order equivalent).
  random  small random graphs for parity checks against onnxruntime: `mlp` (MatMul+Add, mixed activations,
          Slice/Concat/Reshape), `lstm` (the ONNX LSTM op + actor), `lstm_cell` (the same cell written with
          MatMul/Add/Slice/Sigmoid/Tanh/Mul).

The runtime writes the policy contract (sidecar JSON) itself; see weights/README.md.
"""
import argparse
import json

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17


def linear(rng, fan_in, fan_out):
    b = 1.0 / np.sqrt(fan_in)
    w = rng.uniform(-b, b, size=(fan_out, fan_in)).astype(np.float32)
    bias = rng.uniform(-b, b, size=(fan_out,)).astype(np.float32)
    return w, bias


def save(graph, path, doc):
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="kino gen_kino_test_policy")
    model.ir_version = 8
    model.doc_string = doc
    onnx.checker.check_model(model)
    onnx.save(model, path)


def input_permutation(layout, perm):
    """Flat observation index map: new position -> position in the base (unpermuted) observation."""
    idx = []
    off = 0
    for dim, hist, joint in layout:
        for h in range(hist):
            base = off + h * dim
            if joint:
                idx.extend(base + p for p in perm)
            else:
                idx.extend(range(base, base + dim))
        off += dim * hist
    return np.array(idx)


def gen_mlp(args):
    sizes = [int(s) for s in args.sizes.split(",")]
    rng = np.random.default_rng(args.seed)
    layers = [linear(rng, sizes[i], sizes[i + 1]) for i in range(len(sizes) - 1)]
    if args.perm:
        perm = json.loads(args.perm)
        layout = json.loads(args.layout)
        src = input_permutation(layout, perm)
        assert len(src) == sizes[0], f"layout covers {len(src)} inputs, network has {sizes[0]}"
        w0, b0 = layers[0]
        layers[0] = (w0[:, src], b0)
        wl, bl = layers[-1]
        layers[-1] = (wl[perm, :], bl[perm])
    nodes, inits = [], []
    x = args.input
    for i, (w, b) in enumerate(layers):
        inits += [numpy_helper.from_array(w, f"actor.{2 * i}.weight"), numpy_helper.from_array(b, f"actor.{2 * i}.bias")]
        last = i == len(layers) - 1
        y = args.output if last else f"/actor/actor.{2 * i}/Gemm_output_0"
        nodes.append(helper.make_node("Gemm", [x, f"actor.{2 * i}.weight", f"actor.{2 * i}.bias"], [y], name=f"/actor/actor.{2 * i}/Gemm", alpha=1.0, beta=1.0, transB=1))
        if not last:
            a = f"/actor/actor.{2 * i + 1}/{args.act}_output_0"
            kw = {"alpha": 1.0} if args.act == "Elu" else {}
            nodes.append(helper.make_node(args.act, [y], [a], name=f"/actor/actor.{2 * i + 1}/{args.act}", **kw))
            x = a
    g = helper.make_graph(
        nodes,
        "kino_untrained_actor",
        [helper.make_tensor_value_info(args.input, TensorProto.FLOAT, [1, sizes[0]])],
        [helper.make_tensor_value_info(args.output, TensorProto.FLOAT, [1, sizes[-1]])],
        inits,
    )
    save(g, args.out, f"UNTRAINED random-weight test policy (seed {args.seed}, sizes {args.sizes}); not a controller")


def gen_random_mlp(rng, out):
    n_in = int(rng.integers(8, 64))
    h1, h2, n_out = (int(rng.integers(4, 48)) for _ in range(3))
    split = int(rng.integers(1, n_in))
    acts = ["Relu", "Tanh", "Sigmoid", "Elu", "Identity"]
    inits, nodes = [], []

    def const(name, arr):
        inits.append(numpy_helper.from_array(np.asarray(arr), name))
        return name

    const("s0", np.array([0], np.int64))
    const("s1", np.array([split], np.int64))
    const("s2", np.array([n_in], np.int64))
    const("ax", np.array([1], np.int64))
    nodes.append(helper.make_node("Slice", ["obs", "s0", "s1", "ax"], ["a"], name="slice_a"))
    nodes.append(helper.make_node("Slice", ["obs", "s1", "s2", "ax"], ["b"], name="slice_b"))
    wa, ba = linear(rng, split, h1)
    wb, bb = linear(rng, n_in - split, h1)
    nodes.append(helper.make_node("MatMul", ["a", const("wa", wa.T.copy())], ["ma"], name="mm_a"))
    nodes.append(helper.make_node("Add", ["ma", const("ba", ba)], ["ya"], name="add_a"))
    nodes.append(helper.make_node("MatMul", ["b", const("wb", wb.T.copy())], ["mb"], name="mm_b"))
    nodes.append(helper.make_node("Add", [const("bb", bb), "mb"], ["yb"], name="add_b"))
    act_a, act_b, act_c = (acts[int(rng.integers(0, len(acts)))] for _ in range(3))
    nodes.append(helper.make_node(act_a, ["ya"], ["za"], name="act_a"))
    nodes.append(helper.make_node(act_b, ["yb"], ["zb"], name="act_b"))
    nodes.append(helper.make_node("Concat", ["za", "zb"], ["cat"], name="concat", axis=1))
    nodes.append(helper.make_node("Reshape", ["cat", const("shape", np.array([1, 2 * h1], np.int64))], ["flat"], name="reshape"))
    w2, b2 = linear(rng, 2 * h1, h2)
    nodes.append(helper.make_node("Gemm", ["flat", const("w2", w2), const("b2", b2)], ["y2"], name="gemm2", transB=1))
    nodes.append(helper.make_node(act_c, ["y2"], ["z2"], name="act_c"))
    w3, b3 = linear(rng, h2, n_out)
    nodes.append(helper.make_node("Gemm", ["z2", const("w3", w3.T.copy()), const("b3", b3)], ["y3"], name="gemm3", transB=0, alpha=0.5, beta=2.0))
    nodes.append(helper.make_node("Mul", ["y3", const("gain", rng.uniform(0.5, 1.5, size=(n_out,)).astype(np.float32))], ["actions"], name="scale"))
    g = helper.make_graph(nodes, "random_mlp", [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [1, n_in])], [helper.make_tensor_value_info("actions", TensorProto.FLOAT, [1, n_out])], inits)
    save(g, out, "UNTRAINED random MLP graph for parity tests")


def lstm_weights(rng, n_in, hidden):
    # ONNX gate order i, o, f, c.
    b = 1.0 / np.sqrt(hidden)
    w = rng.uniform(-b, b, size=(1, 4 * hidden, n_in)).astype(np.float32)
    r = rng.uniform(-b, b, size=(1, 4 * hidden, hidden)).astype(np.float32)
    bias = rng.uniform(-b, b, size=(1, 8 * hidden)).astype(np.float32)
    return w, r, bias


def gen_random_lstm(rng, out, cell):
    n_in = int(rng.integers(8, 64))
    hidden = int(rng.integers(8, 64))
    n_mid, n_out = int(rng.integers(8, 40)), int(rng.integers(4, 30))
    w, r, bias = lstm_weights(rng, n_in, hidden)
    w1, b1 = linear(rng, hidden, n_mid)
    w2, b2 = linear(rng, n_mid, n_out)
    inits = [numpy_helper.from_array(w1.T.copy(), "w1"), numpy_helper.from_array(b1, "b1"), numpy_helper.from_array(w2.T.copy(), "w2"), numpy_helper.from_array(b2, "b2")]
    nodes = []
    sshape = [1, hidden] if cell else [1, 1, hidden]
    if not cell:
        inits += [numpy_helper.from_array(w, "W"), numpy_helper.from_array(r, "R"), numpy_helper.from_array(bias, "B"), numpy_helper.from_array(np.array([0], np.int64), "ax0")]
        nodes.append(helper.make_node("Unsqueeze", ["obs", "ax0"], ["x3"], name="unsqueeze"))
        nodes.append(helper.make_node("LSTM", ["x3", "W", "R", "B", "", "h_in", "c_in"], ["Y", "h_out", "c_out"], name="lstm", hidden_size=hidden))
        nodes.append(helper.make_node("Squeeze", ["Y", "ax0"], ["y3"], name="squeeze0"))
        nodes.append(helper.make_node("Squeeze", ["y3", "ax0"], ["h"], name="squeeze1"))
    else:
        inits += [
            numpy_helper.from_array(w[0].T.copy(), "Wt"),
            numpy_helper.from_array(r[0].T.copy(), "Rt"),
            numpy_helper.from_array(bias[0, : 4 * hidden].copy(), "Wb"),
            numpy_helper.from_array(bias[0, 4 * hidden :].copy(), "Rb"),
            numpy_helper.from_array(np.array([1], np.int64), "ax1"),
        ]
        nodes += [
            helper.make_node("MatMul", ["obs", "Wt"], ["gx"], name="mm_x"),
            helper.make_node("Add", ["gx", "Wb"], ["gxb"], name="add_wb"),
            helper.make_node("MatMul", ["h_in", "Rt"], ["gh"], name="mm_h"),
            helper.make_node("Add", ["gxb", "gh"], ["g0"], name="add_gates"),
            helper.make_node("Add", ["g0", "Rb"], ["g"], name="add_rb"),
        ]
        for k, gate in enumerate(["i", "o", "f", "c"]):
            inits += [numpy_helper.from_array(np.array([k * hidden], np.int64), f"st_{gate}"), numpy_helper.from_array(np.array([(k + 1) * hidden], np.int64), f"en_{gate}")]
            nodes.append(helper.make_node("Slice", ["g", f"st_{gate}", f"en_{gate}", "ax1"], [f"pre_{gate}"], name=f"slice_{gate}"))
            nodes.append(helper.make_node("Tanh" if gate == "c" else "Sigmoid", [f"pre_{gate}"], [f"gate_{gate}"], name=f"act_{gate}"))
        nodes += [
            helper.make_node("Mul", ["gate_f", "c_in"], ["fc"], name="mul_fc"),
            helper.make_node("Mul", ["gate_i", "gate_c"], ["ic"], name="mul_ic"),
            helper.make_node("Add", ["fc", "ic"], ["c_out"], name="add_c"),
            helper.make_node("Tanh", ["c_out"], ["tc"], name="tanh_c"),
            helper.make_node("Mul", ["gate_o", "tc"], ["h_out"], name="mul_h"),
            helper.make_node("Identity", ["h_out"], ["h"], name="identity_h"),
        ]
    nodes += [
        helper.make_node("MatMul", ["h", "w1"], ["m1"], name="mm1"),
        helper.make_node("Add", ["m1", "b1"], ["y1"], name="add1"),
        helper.make_node("Elu", ["y1"], ["z1"], name="elu", alpha=1.0),
        helper.make_node("MatMul", ["z1", "w2"], ["m2"], name="mm2"),
        helper.make_node("Add", ["m2", "b2"], ["actions"], name="add2"),
    ]
    vi = lambda n, s: helper.make_tensor_value_info(n, TensorProto.FLOAT, s)
    g = helper.make_graph(nodes, "random_lstm_cell" if cell else "random_lstm", [vi("obs", [1, n_in]), vi("h_in", sshape), vi("c_in", sshape)], [vi("actions", [1, n_out]), vi("h_out", sshape), vi("c_out", sshape)], inits)
    save(g, out, "UNTRAINED random LSTM graph for parity tests")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("mlp")
    m.add_argument("--out", required=True)
    m.add_argument("--sizes", required=True, help="comma-separated layer widths, input first")
    m.add_argument("--act", default="Elu", choices=["Elu", "Relu", "Tanh", "Sigmoid"])
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--input", default="obs")
    m.add_argument("--output", default="actions")
    m.add_argument("--layout", help="JSON [[dim, history, is_joint_term], ...] of the observation (with --perm)")
    m.add_argument("--perm", help="JSON list: joint k of the exported order is joint perm[k] of the base order")
    r = sub.add_parser("random")
    r.add_argument("--out", required=True)
    r.add_argument("--kind", required=True, choices=["mlp", "lstm", "lstm_cell"])
    r.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    if a.cmd == "mlp":
        gen_mlp(a)
    else:
        rng = np.random.default_rng(a.seed)
        if a.kind == "mlp":
            gen_random_mlp(rng, a.out)
        else:
            gen_random_lstm(rng, a.out, a.kind == "lstm_cell")


if __name__ == "__main__":
    main()
