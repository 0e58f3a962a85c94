//! The `touchstone` binary: the command line of the `touchstone_cli` library, started again by
//! this same executable where it runs processes of its own (`cv --jobs`).

fn main() {
    let relaunch = std::env::current_exe().map(|exe| vec![exe.into_os_string()]).unwrap_or_default();
    std::process::exit(touchstone_cli::main_with(std::env::args_os().collect(), relaunch));
}
