//! Steady-state steps allocate nothing on the heap: IMU steps (prediction, zero-rate, gravity
//! and heading updates), every aid update, the outputs and the checkpoint write, counted with a
//! global allocator.

use auv_estimator::{Config, Estimator};
use auv_synthetic::{
    DepthModel, DvlModel, DvlSpec, GpsModel, GpsSpec, ImuModel, ImuSpec, Lcg, Path,
};

#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

/// This thread's allocations so far (other tests' threads do not count).
fn allocations() -> u64 {
    auv_runtime::alloc::thread_allocations()
}

#[test]
fn steady_state_steps_do_not_allocate() {
    let spec = ImuSpec::default();
    let mut config = Config {
        declination_deg: spec.declination_rad().to_degrees(),
        ..Config::default()
    };
    config.initial.position_ned_m = [0.0, 0.0, 3.0];
    let mut filter = Estimator::new(config).unwrap();
    let checkpoint_file =
        std::env::temp_dir().join(format!("auv-zero-alloc-checkpoint-{}", std::process::id()));
    let mut checkpoint =
        auv_estimator::checkpoint::CheckpointWriter::create(&checkpoint_file).unwrap();
    let path = Path::new([0.0, 0.0, 3.0], [0.0, 0.0, 0.0])
        .hold(12.0)
        .line_to([30.0, 0.0, 3.0], 1.0, 2.0)
        .turn(90.0, 3.0)
        .hold(3.0);
    let mut imu = ImuModel::new(spec);
    let mut noise = Lcg(1);
    let mut gps = GpsModel::new(GpsSpec::default(), &mut noise);
    let dvl = DvlModel::new(DvlSpec::default());
    let depth = DepthModel::default();
    let steps = (path.duration_s() * 100.0) as u64;
    let mut counted = 0;
    for k in 0..=steps {
        let m = path.motion(k as f64 * 0.01);
        let stamp = k * 10_000_000;
        let imu_sample = imu.sample(&m, stamp, 0.01, &mut noise);
        let fix = gps.sample(&m, stamp, &mut noise);
        let dvl_sample = dvl.sample(&m, 5.0, stamp, &mut noise);
        let depth_sample = depth.sample(&m, stamp, &mut noise);
        let before = allocations();
        filter.process_imu(&imu_sample).unwrap();
        if k % 20 == 0 {
            filter.update_gps(&fix);
        }
        if k % 20 == 10 {
            filter.update_dvl(&dvl_sample);
        }
        if k % 5 == 0 {
            filter.update_depth(&depth_sample);
        }
        let out = filter.output();
        let ahead = filter.propagate_to(stamp + 20_000_000);
        if let Some(state) = filter.checkpoint() {
            checkpoint.write(&state);
        }
        std::hint::black_box((out, ahead));
        let spent = allocations() - before;
        if k > 1100 {
            assert_eq!(spent, 0, "step {k} allocated {spent} times");
            counted += 1;
        }
    }
    assert!(counted > 3000);
    checkpoint.remove().unwrap();
}

#[test]
fn the_counting_allocator_sees_this_threads_allocations() {
    let before = allocations();
    let boxed = std::hint::black_box(Box::new([0u8; 64]));
    assert_eq!(allocations(), before + 1, "{}", boxed.len());
}
