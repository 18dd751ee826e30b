//! Build script: an rpath to the MuJoCo shared library the `dac` crate links
//! (`MUJOCO_DYNAMIC_LINK_DIR`, set in the repository's .cargo/config.toml to
//! `.deps/mujoco/lib`, which `scripts/setup.sh` fills), so the extension
//! imports without LD_LIBRARY_PATH. The root crate's build script does the
//! same for its own binaries; link arguments do not cross packages.

use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    println!("cargo::rerun-if-changed=build.rs");
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let lib_dir = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest.join("../.deps/mujoco/lib"));
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{}", lib_dir.display());
    }
}
