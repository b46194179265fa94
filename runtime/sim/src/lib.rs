//! Robot backends for development: the kinematic plant process (and MuJoCo through kino_sim_mujoco).
