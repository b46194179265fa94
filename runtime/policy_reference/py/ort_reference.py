"""onnxruntime as the reference runtime of kino_policy (run by kino_policy_reference through the project's venv).

run:   feed the rows of a CSV (non-recurrent inputs flattened in graph order, header optional) one step each;
       each input `X_in` is fed from output `X_out` of the previous step (zeros first); writes a CSV with a
       header and every graph output flattened in graph order.
bench: per-step latency at batch 1 on one core (1 intra-op thread, sequential), JSON on stdout.
"""
import argparse
import json
import os
import sys
import time

import numpy as np
import onnxruntime as ort


def session(path):
    o = ort.SessionOptions()
    o.intra_op_num_threads = 1
    o.inter_op_num_threads = 1
    o.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    o.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(path, o, providers=["CPUExecutionProvider"])


def shape_of(i):
    return [d if isinstance(d, int) and d > 0 else 1 for d in i.shape]


def bindings(s):
    outs = [o.name for o in s.get_outputs()]
    rec, free = {}, []
    for i in s.get_inputs():
        if i.name.endswith("_in") and i.name[:-3] + "_out" in outs:
            rec[i.name] = i.name[:-3] + "_out"
        else:
            free.append(i)
    return rec, free


def read_rows(path):
    rows = []
    with open(path) as f:
        for k, line in enumerate(f):
            line = line.strip()
            if not line:
                continue
            cells = line.split(",")
            try:
                rows.append([float(c) for c in cells])
            except ValueError:
                if k == 0 and not rows:
                    continue
                raise
    return rows


def run(a):
    s = session(a.model)
    rec, free = bindings(s)
    state = {i.name: np.zeros(shape_of(i), np.float32) for i in s.get_inputs() if i.name in rec}
    outs = s.get_outputs()
    lines = []
    for row in read_rows(a.inp):
        feed, off = dict(state), 0
        for i in free:
            shp = shape_of(i)
            n = int(np.prod(shp))
            feed[i.name] = np.array(row[off : off + n], np.float32).reshape(shp)
            off += n
        if off != len(row):
            sys.exit(f"row has {len(row)} values, inputs take {off}")
        res = s.run(None, feed)
        for name, val in zip([o.name for o in outs], res):
            for k, v in rec.items():
                if v == name:
                    state[k] = val
        lines.append(",".join(repr(float(x)) for r in res for x in np.asarray(r, np.float32).ravel()))
    header = []
    for o, r in zip(outs, res if lines else []):
        header += [f"{o.name}{k}" for k in range(np.asarray(r).size)]
    with open(a.out, "w") as f:
        f.write(",".join(header) + "\n")
        for l in lines:
            f.write(l + "\n")


def bench(a):
    if a.cpu is not None:
        os.sched_setaffinity(0, {a.cpu})
    s = session(a.model)
    rec, free = bindings(s)
    rng = np.random.default_rng(0)
    feed = {i.name: (rng.standard_normal(shape_of(i)).astype(np.float32) if i.name not in rec else np.zeros(shape_of(i), np.float32)) for i in s.get_inputs()}
    names = [o.name for o in s.get_outputs()]
    times = []
    for it in range(a.warmup + a.iters):
        t0 = time.perf_counter_ns()
        res = s.run(None, feed)
        t1 = time.perf_counter_ns()
        for k, v in rec.items():
            feed[k] = res[names.index(v)]
        if it >= a.warmup:
            times.append((t1 - t0) / 1000.0)
    t = np.sort(np.array(times))
    print(json.dumps({"onnxruntime": ort.__version__, "iters": a.iters, "p50_us": float(np.percentile(t, 50)), "p99_us": float(np.percentile(t, 99)), "max_us": float(t[-1]), "min_us": float(t[0])}))


def main():
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--model", required=True)
    r.add_argument("--in", dest="inp", required=True)
    r.add_argument("--out", required=True)
    b = sub.add_parser("bench")
    b.add_argument("--model", required=True)
    b.add_argument("--iters", type=int, default=5000)
    b.add_argument("--warmup", type=int, default=500)
    b.add_argument("--cpu", type=int)
    a = p.parse_args()
    run(a) if a.cmd == "run" else bench(a)


if __name__ == "__main__":
    main()
