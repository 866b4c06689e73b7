//! Every numeric field of `configs/simulator.toml` and `configs/vehicle.toml` fed a bad value:
//! refused naming the field, or accepted and simulated without a panic; NaN and infinities
//! always refused.

use auv_runtime::config_probe;
use auv_sim::link::DevicePorts;
use auv_sim::plant::VehicleParams;
use auv_sim::{SimConfig, Simulator};

fn shipped(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/../../configs/{name}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

/// What `auv-sim` does: parse and check both files, build the simulator on in-memory lines,
/// and run it for half a second of simulated time.
fn simulate(simulator: &str, vehicle: &str) -> Result<(), String> {
    let config =
        SimConfig::from_toml_str(simulator, "simulator.toml").map_err(|e| e.to_string())?;
    let params = VehicleParams::from_toml_str(vehicle).map_err(|e| e.to_string())?;
    let (ports, hosts) = DevicePorts::memory();
    let mut sim = Simulator::new(&config, params, ports).map_err(|e| e.to_string())?;
    sim.run_for(0.5, |_| {});
    for host in &hosts {
        let _ = host.take();
    }
    Ok(())
}

#[test]
fn every_bad_number_in_the_simulator_config_is_refused_by_name_or_simulated_without_a_panic() {
    let (simulator, vehicle) = (shipped("simulator.toml"), shipped("vehicle.toml"));
    simulate(&simulator, &vehicle).unwrap();
    let probes = config_probe::bad_numbers(&simulator).unwrap().len();
    eprintln!("simulator.toml: {probes} probes");
    assert!(probes >= 21);
    let wrong = config_probe::check(&simulator, |text| simulate(text, &vehicle));
    assert!(
        wrong.is_empty(),
        "{} cases:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}

#[test]
fn every_bad_number_in_the_vehicle_is_refused_by_name_or_simulated_without_a_panic() {
    let (simulator, vehicle) = (shipped("simulator.toml"), shipped("vehicle.toml"));
    let probes = config_probe::bad_numbers(&vehicle).unwrap().len();
    eprintln!("vehicle.toml: {probes} probes");
    assert!(probes >= 21);
    let wrong = config_probe::check(&vehicle, |text| simulate(&simulator, text));
    assert!(
        wrong.is_empty(),
        "{} cases:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}
