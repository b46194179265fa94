"""Oracle for tests/fk_mujoco.rs: reads qpos rows (whitespace separated, nq numbers each) from stdin, runs
mj_kinematics on the given MJCF, and prints per row the world position and quaternion (w, x, y, z) of every
body named on the command line, then position and rotation matrix (row-major) of every site named."""
import sys
import mujoco
import numpy as np

xml, bodies, sites = sys.argv[1], sys.argv[2].split(","), sys.argv[3].split(",")
m = mujoco.MjModel.from_xml_path(xml)
d = mujoco.MjData(m)
bids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies]
sids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in sites]
assert min(bids + sids) >= 0, "unknown body or site"
rows = np.loadtxt(sys.stdin, ndmin=2)
out = []
for q in rows:
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    parts = [d.xpos[bids].ravel(), d.xquat[bids].ravel(), d.site_xpos[sids].ravel(), d.site_xmat[sids].ravel()]
    out.append(np.concatenate(parts))
np.savetxt(sys.stdout, np.array(out), fmt="%.17g")
