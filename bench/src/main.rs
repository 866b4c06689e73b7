//! `auv-bench`: latency benchmarks of the AUV stack (IPC, loops, end to end).
//!
//! Not written yet: the benchmarks land with the latency-benchmark issue. This binary exists so
//! the workspace shows where they go; it measures nothing and says so.

fn main() {
    eprintln!("auv-bench: no benchmark is implemented yet (see the latency-benchmark issue)");
    std::process::exit(2);
}
