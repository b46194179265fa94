//! Embed the MuJoCo library directory as an rpath so test and CLI binaries start without LD_LIBRARY_PATH.
//! mujoco-rs links `libmujoco.so` from MUJOCO_DYNAMIC_LINK_DIR; the wheel's SONAME is `libmujoco.so.3.17.0`,
//! which the dynamic loader must find at run time.
fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
