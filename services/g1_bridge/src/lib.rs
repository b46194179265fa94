//! Unitree G1 bridge over Unitree DDS (rt/lowcmd, rt/lowstate) with hardware safety.
