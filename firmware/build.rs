//! Puts `memory.x` where the linker (cortex-m-rt's `link.x`) finds it, and writes the gain table
//! the PIL image (`grasp-fw-pil`) is built with into `OUT_DIR/pil_table.rs`: the file named by
//! the environment variable `GRASP_PIL_TABLE` (the output of
//! `grasp-design gains SCENARIO --rust`), or the paper scenario's table by default.
use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").unwrap_or_default());
    if let Err(e) = fs::copy("memory.x", out.join("memory.x")) {
        panic!("copying memory.x to {}: {e}", out.display());
    }
    let table = env::var_os("GRASP_PIL_TABLE")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../core/src/gains/paper.rs"));
    match fs::read_to_string(&table) {
        Ok(text) if text.contains("GainTable {") => {
            if let Err(e) = fs::write(out.join("pil_table.rs"), text) {
                panic!("writing pil_table.rs: {e}");
            }
        }
        Ok(_) => panic!(
            "{}: not a gain table (make it with grasp-design gains SCENARIO --rust)",
            table.display()
        ),
        Err(e) => panic!("GRASP_PIL_TABLE {}: {e}", table.display()),
    }
    // GRASP_PIL_POLICY=none builds the image with LQR alone (the demo's comparison run).
    let policy = match env::var("GRASP_PIL_POLICY").as_deref() {
        Ok("none") => "Some(GripPolicy::None)",
        Ok("") | Err(_) => "None",
        Ok(other) => panic!("GRASP_PIL_POLICY={other}: only 'none' (or unset) is known"),
    };
    if let Err(e) = fs::write(out.join("pil_policy.rs"), policy) {
        panic!("writing pil_policy.rs: {e}");
    }
    println!("cargo:rerun-if-env-changed=GRASP_PIL_POLICY");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=GRASP_PIL_TABLE");
    println!("cargo:rerun-if-changed={}", table.display());
}
