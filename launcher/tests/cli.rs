//! What `auv` says when a command fails: with `RUST_BACKTRACE=1` the backtrace comes out, and
//! the last line is still the error and its causes, where a reader of a long log looks.

use std::process::Command;

const AUV: &str = env!("CARGO_BIN_EXE_auv");

#[test]
fn a_failed_command_ends_its_output_with_the_error_even_with_a_backtrace() {
    let missing = std::env::temp_dir().join(format!("auv-cli-{}-missing.mcap", std::process::id()));
    let output = Command::new(AUV)
        .arg("replay")
        .arg(&missing)
        .args(["--domain", &format!("c{}-cli", std::process::id())])
        .env("RUST_BACKTRACE", "1")
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    let last = stderr
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("");
    assert!(
        last.starts_with("auv: error: ") && last.contains("missing.mcap"),
        "the last line is not the error: {last:?}\n{stderr}"
    );
}
