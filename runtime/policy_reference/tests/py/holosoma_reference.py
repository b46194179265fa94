"""Reference side of the holosoma tests (runtime/policy_reference/tests/holosoma.rs), run with the project venv.

  ort --model M.onnx --in obs.csv --out act.csv   onnxruntime on each row of observations (input 'actor_obs')
  obs --in states.csv --out obs.csv               observations built by holosoma_inference 0.1.3's own code

`obs` runs the installed package's LocomotionPolicy methods (policies/base.py, policies/locomotion.py) with the
package's G1 29-DoF configuration (config/config_values/inference.py `g1_29dof_loco`): per row, as its run loop
does, update_phase_time() and then prepare_obs_for_rl(). The package is installed with --no-deps (tools/setup),
so the imports it makes for logging, networking, keyboards, W&B and pinocchio are satisfied by inert stand-ins
(none of them takes part in building an observation); pydantic's dataclass decorator becomes the stdlib one.

states.csv rows: quat w x y z (4), gyro (3), q (29), dq (29), command vx vy wz (3), previous raw action (29).
"""
import argparse
import csv
import dataclasses
import importlib.abc
import importlib.machinery
import importlib.metadata
import sys
import types

import numpy as np

STAND_INS = {"netifaces", "loguru", "termcolor", "pydantic", "tyro", "wandb", "zmq", "sshkeyboard", "evdev",
             "defusedxml", "yaml", "pinocchio"}


def _inert(*a, **k):
    if len(a) == 1 and callable(a[0]) and not k:
        return a[0]
    return _inert


class _InertModule(types.ModuleType):
    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return _inert


class _StandIns(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in STAND_INS:
            return importlib.machinery.ModuleSpec(name, self, is_package=True)
        return None

    def create_module(self, spec):
        m = _InertModule(spec.name)
        m.__path__ = []
        return m

    def exec_module(self, m):
        if m.__name__ == "pydantic.dataclasses":
            m.dataclass = lambda *a, **k: dataclasses.dataclass(*a, **k)


def holosoma_policy():
    sys.meta_path.insert(0, _StandIns())
    sys.modules.setdefault("importlib_metadata", importlib.metadata)  # the stdlib original of the backport
    from holosoma_inference.config.config_values import inference
    from holosoma_inference.policies.locomotion import LocomotionPolicy

    p = LocomotionPolicy.__new__(LocomotionPolicy)  # no robot interface, input devices or ONNX session
    p.config = inference.g1_29dof_loco
    p._init_robot_config(p.config.robot)
    p._init_obs_config()
    p.rl_rate = p.config.task.rl_rate
    p._init_command_components()
    p._init_phase_components()
    p.last_policy_action = np.zeros((1, p.num_dofs))
    p.is_standing = False
    p.stand_command[0, 0] = 1  # walk mode: commands are applied as given
    return p


def read_rows(path):
    with open(path, newline="") as f:
        return [[float(v) for v in r] for r in csv.reader(f) if r]


def write_rows(path, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        for r in rows:
            w.writerow([repr(float(v)) for v in r])


def cmd_obs(a):
    p = holosoma_policy()
    n = p.num_dofs
    out = []
    for r in read_rows(a.inp):
        quat, gyro = r[0:4], r[4:7]
        q, dq = r[7:7 + n], r[7 + n:7 + 2 * n]
        cmd = r[7 + 2 * n:10 + 2 * n]
        last = r[10 + 2 * n:10 + 3 * n]
        p.lin_vel_command[0] = (cmd[0], cmd[1])
        p.ang_vel_command[0, 0] = cmd[2]
        p.update_phase_time()
        p.last_policy_action = np.array([last])
        state = np.concatenate([np.zeros(3), quat, q, np.zeros(3), gyro, dq]).reshape(1, -1)
        obs = p.prepare_obs_for_rl(state)["actor_obs"]
        out.append(list(obs[0]) + list(p.phase[0]))
    write_rows(a.out, out)


def cmd_ort(a):
    import onnxruntime as ort

    s = ort.InferenceSession(a.model, providers=["CPUExecutionProvider"])
    out = []
    for r in read_rows(a.inp):
        y = s.run(["action"], {"actor_obs": np.array([r], dtype=np.float32)})[0]
        out.append(list(y[0]))
    write_rows(a.out, out)


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    o = sub.add_parser("obs")
    o.add_argument("--in", dest="inp", required=True)
    o.add_argument("--out", required=True)
    r = sub.add_parser("ort")
    r.add_argument("--model", required=True)
    r.add_argument("--in", dest="inp", required=True)
    r.add_argument("--out", required=True)
    a = ap.parse_args()
    {"obs": cmd_obs, "ort": cmd_ort}[a.cmd](a)


if __name__ == "__main__":
    main()
