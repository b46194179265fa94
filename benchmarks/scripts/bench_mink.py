"""mink baseline of `kino bench retarget`: the same G1 problem as the Rust solvers, on mjlab's G1 MJCF.

From the knees_bent keyframe: pelvis FrameTask 10 cm lower (orientation held), both sole sites held
(position + orientation), both palm sites 25 cm forward and 10 cm up (position only), PostureTask 1e-2,
ConfigurationLimit, dt 0.02, LM damping 1e-3, daqp; 20 iterations per solve. Prints one JSON object."""
import json
import sys
import time

import mink
import mujoco
import numpy as np

xml, trials, iters = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
model = mujoco.MjModel.from_xml_path(xml)
cfg = mink.Configuration(model)
cfg.update_from_keyframe("knees_bent")
q0 = cfg.q.copy()

pelvis = mink.FrameTask("pelvis", "body", position_cost=1.0, orientation_cost=1.0)
feet = [mink.FrameTask(s, "site", position_cost=1.0, orientation_cost=1.0) for s in ("left_foot", "right_foot")]
palms = [mink.FrameTask(s, "site", position_cost=1.0, orientation_cost=0.0) for s in ("left_palm", "right_palm")]
posture = mink.PostureTask(model, cost=1e-2)
limits = [mink.ConfigurationLimit(model)]


def targets():
    cfg.update(q0)
    out = {}
    t = cfg.get_transform_frame_to_world("pelvis", "body")
    out["pelvis"] = mink.SE3.from_rotation_and_translation(t.rotation(), t.translation() + np.array([0, 0, -0.10]))
    for s in ("left_foot", "right_foot"):
        out[s] = cfg.get_transform_frame_to_world(s, "site")
    for s in ("left_palm", "right_palm"):
        t = cfg.get_transform_frame_to_world(s, "site")
        out[s] = mink.SE3.from_rotation_and_translation(t.rotation(), t.translation() + np.array([0.25, 0, 0.10]))
    return out


goal = targets()
pelvis.set_target(goal["pelvis"])
for t, s in zip(feet, ("left_foot", "right_foot")):
    t.set_target(goal[s])
for t, s in zip(palms, ("left_palm", "right_palm")):
    t.set_target(goal[s])
posture.set_target(q0)
tasks = [pelvis, *feet, *palms, posture]


def solve():
    cfg.update(q0)
    for _ in range(iters):
        v = mink.solve_ik(cfg, tasks, 0.02, "daqp", damping=1e-3, limits=limits)
        cfg.integrate_inplace(v, 0.02)


for _ in range(20):
    solve()
times = []
for _ in range(trials):
    t0 = time.perf_counter()
    solve()
    times.append((time.perf_counter() - t0) * 1e3)
errs = {}
for name, kind in (("pelvis", "body"), ("left_foot", "site"), ("right_foot", "site"), ("left_palm", "site"), ("right_palm", "site")):
    p = cfg.get_transform_frame_to_world(name, kind).translation()
    errs[name] = float(np.linalg.norm(p - goal[name].translation()) * 1e3)
lo = np.array([model.jnt_range[j][0] for j in range(1, model.njnt)])
hi = np.array([model.jnt_range[j][1] for j in range(1, model.njnt)])
q = cfg.q[7:]
print(json.dumps({
    "p50_ms": float(np.percentile(times, 50)),
    "p99_ms": float(np.percentile(times, 99)),
    "max_err_mm": max(errs.values()),
    "err_mm": errs,
    "within_limits": bool(np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)),
    "trials": trials,
    "iterations": iters,
    "mink": getattr(mink, "__version__", "1.3.0"),
    "mujoco": mujoco.__version__,
}))
