// Embeds the MuJoCo library's folder as a runtime path, so binaries, tests and the Python
// extension that link it run without LD_LIBRARY_PATH (mujoco-rs's build script only adds the
// link-time -L). Every crate with a `mujoco` feature whose targets link the simulator uses this
// one script (`build = "../touchstone-sim/build.rs"`): touchstone-eval, touchstone-cli,
// touchstone-py.
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_some() {
        if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
            println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
        }
    }
}
