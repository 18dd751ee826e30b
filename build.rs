//! Build script: lets binaries and tests find the MuJoCo shared library at
//! run time without LD_LIBRARY_PATH, by an rpath to the folder mujoco-rs
//! links against (`MUJOCO_DYNAMIC_LINK_DIR`, set in .cargo/config.toml to
//! the repository's `.deps/mujoco/lib`, which `scripts/setup.sh` fills).

use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    println!("cargo::rerun-if-changed=build.rs");
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let lib_dir = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest.join(".deps/mujoco/lib"));
    if !lib_dir.join("libmujoco.so").exists() {
        println!(
            "cargo::warning=the MuJoCo library {} is missing: run `bash scripts/setup.sh`",
            lib_dir.join("libmujoco.so").display()
        );
    }
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{}", lib_dir.display());
    }
}
