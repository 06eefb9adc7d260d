//! The Python package (python/): its extension module built with the workspace (the same
//! dependency features as `cargo test`, so nothing else is rebuilt), staged with the package's
//! Python files and tested with pytest in a virtual environment of its own (`python/test.sh
//! --prebuilt`, kept in target/python-venv), Gymnasium's env checker and a local Ray cluster
//! included. Runs where `python3` with `venv` exists; `.ci/run` sets `SYLVA_PYTHON_TEST=1`,
//! which makes a missing Python a failure.

use std::process::Command;

#[test]
fn python_package_passes_its_tests() {
    let required = std::env::var("SYLVA_PYTHON_TEST").is_ok_and(|v| v == "1");
    let has_python = Command::new("python3")
        .args(["-c", "import venv, ensurepip"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_python {
        assert!(!required, "SYLVA_PYTHON_TEST=1 but python3 with venv is not available");
        eprintln!("python: python3 with venv not found, the Python package's tests are skipped");
        return;
    }
    let root = env!("CARGO_MANIFEST_DIR");
    // `--lib --tests` resolves features as `cargo test --workspace` does (dev-dependencies
    // included): the units this test run was built from are reused, the cdylib is added.
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let o = Command::new(cargo)
        .args(["build", "--release", "--workspace", "--lib", "--tests"])
        .current_dir(root)
        .output()
        .expect("run cargo build");
    assert!(
        o.status.success(),
        "building the extension module failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let exe = std::env::current_exe().expect("the test's path");
    let release = exe.parent().and_then(|d| d.parent()).expect("target/release/deps/…");
    let lib = release.join(format!("{}_sylva{}", std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX));
    assert!(lib.is_file(), "{} was not built", lib.display());
    let o = Command::new("bash")
        .arg(format!("{root}/python/test.sh"))
        .arg("--prebuilt")
        .arg(&lib)
        .output()
        .expect("run python/test.sh");
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "python/test.sh failed:\n{out}\n{err}");
    assert!(out.contains(" passed") && !out.contains("failed"), "{out}");
}
