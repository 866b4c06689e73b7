//! Every numeric field of `configs/simulator.toml` and `configs/vehicle.toml` fed a bad value:
//! refused naming the field, or accepted and simulated without a panic; NaN and infinities
//! always refused.

use auv_runtime::config_probe;
use auv_sim::link::DevicePorts;
use auv_sim::plant::VehicleParams;
use auv_sim::{SimConfig, Simulator};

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

fn shipped(name: &str) -> String {
    config_probe::shipped(env!("CARGO_MANIFEST_DIR"), name)
}

#[test]
fn every_bad_number_in_the_simulator_config_is_refused_by_name_or_simulated_without_a_panic() {
    let (simulator, vehicle) = (shipped("simulator.toml"), shipped("vehicle.toml"));
    config_probe::assert_every_number_safe("configs/simulator.toml", &simulator, 21, |text| {
        simulate(text, &vehicle)
    });
}

#[test]
fn every_bad_number_in_the_vehicle_is_refused_by_name_or_simulated_without_a_panic() {
    let (simulator, vehicle) = (shipped("simulator.toml"), shipped("vehicle.toml"));
    config_probe::assert_every_number_safe("configs/vehicle.toml", &vehicle, 21, |text| {
        simulate(&simulator, text)
    });
}
