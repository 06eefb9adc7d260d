//! The Python package (python/): built by maturin into a virtual environment of its own
//! (`python/test.sh`, kept in target/python-venv) and tested with pytest, Gymnasium's own
//! env checker included. Runs where `python3` with `venv` exists; `.ci/run` sets
//! `SYLVA_PYTHON_TEST=1`, which makes a missing Python a failure.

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
    let o = Command::new("bash").arg(format!("{root}/python/test.sh")).output().expect("run python/test.sh");
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "python/test.sh failed:\n{out}\n{err}");
    assert!(out.contains(" passed") && !out.contains("failed"), "{out}");
}
