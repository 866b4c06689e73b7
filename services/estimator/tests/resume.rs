//! A restarted estimator resumes from its predecessor's checkpoint, written to and read back
//! from a real shared-memory file, across a gap, instead of aligning again: it navigates from
//! its first DVL sample and stays with the uninterrupted filter and the truth.

mod common;

use auv_estimator::checkpoint::{self, CheckpointWriter};
use auv_estimator::{Estimator, Mode};
use auv_synthetic::{DepthModel, DvlModel, DvlSpec, ImuModel, ImuSpec, Path};
use common::{IMU_DT_NS, Rng, config_for, horizontal_error_m};

#[test]
fn a_resumed_filter_navigates_at_once_and_follows_the_uninterrupted_one() {
    let spec = ImuSpec::default();
    let mut config = config_for(&spec);
    config.initial.position_ned_m = [0.0, 0.0, 2.0];
    let path = Path::new([0.0, 0.0, 2.0], [0.0, 0.0, 0.0])
        .hold(12.0)
        .line_to([40.0, 0.0, 2.0], 1.0, 2.0)
        .turn(90.0, 3.0)
        .line_to([40.0, 30.0, 2.0], 1.0, 2.0);
    let mut imu = ImuModel::new(spec);
    let dvl = DvlModel::new(DvlSpec::default());
    let depth = DepthModel::default();
    let mut noise = Rng::new(7);
    let mut reference = Estimator::new(config).unwrap();
    let mut resumed: Option<Estimator> = None;
    let file = std::env::temp_dir().join(format!("auv-resume-test-{}", std::process::id()));
    let mut writer = CheckpointWriter::create(&file).unwrap();
    // The predecessor dies at 25 s (mid-leg, at speed); its successor starts 0.6 s later.
    let crash_k = 2500;
    let restart_k = 2560;
    let steps = (path.duration_s() * 100.0) as u64;
    let mut worst_vs_reference_m: f64 = 0.0;
    let mut worst_vs_truth_m: f64 = 0.0;
    for k in 0..=steps {
        let stamp = k * IMU_DT_NS;
        let truth = path.motion(k as f64 * 0.01);
        let imu_sample = imu.sample(&truth, stamp, 0.01, &mut noise);
        let dvl_sample = dvl.sample(&truth, 8.0, stamp, &mut noise);
        let depth_sample = depth.sample(&truth, stamp, &mut noise);
        if k == restart_k {
            let saved = checkpoint::read(&file, stamp, 5_000_000_000).expect("a fresh checkpoint");
            assert_eq!(saved.state.stamp_ns, crash_k * IMU_DT_NS);
            let filter = Estimator::resume(config, &saved).unwrap();
            assert!(filter.is_aligned(), "resumed without aligning");
            resumed = Some(filter);
        }
        for filter in std::iter::once(&mut reference).chain(resumed.as_mut()) {
            filter.process_imu(&imu_sample).unwrap();
            if k % 20 == 10 {
                filter.update_dvl(&dvl_sample);
            }
            if k % 5 == 0 {
                filter.update_depth(&depth_sample);
            }
        }
        if k <= crash_k
            && let Some(state) = reference.checkpoint()
        {
            writer.write(&state);
        }
        if let Some(filter) = &resumed {
            let out = filter.output();
            // Never aligning. The 0.6 s gap leaves the attitude σ at 12° (the gap noise, 20°/s),
            // over the 10° of a valid state, until its first DVL sample (0.1 s after the
            // restart) brings it in; dead reckoning or aided from then on.
            if k < restart_k + 10 {
                assert_ne!(out.mode, Mode::Aligning, "step {k}");
            } else {
                assert!(
                    matches!(out.mode, Mode::Navigating | Mode::DeadReckoning),
                    "step {k}: {:?}",
                    out.mode
                );
            }
            if k >= restart_k + 20 {
                assert_eq!(out.mode, Mode::Navigating, "step {k}");
            }
            let ours = reference.output();
            let apart = (out.position_ned_m[0] - ours.position_ned_m[0])
                .hypot(out.position_ned_m[1] - ours.position_ned_m[1]);
            worst_vs_reference_m = worst_vs_reference_m.max(apart);
            worst_vs_truth_m = worst_vs_truth_m.max(horizontal_error_m(&out, &truth));
        }
    }
    writer.remove().unwrap();
    // 0.6 s at 1 m/s coasted at constant velocity, then DVL-aided like the reference.
    assert!(
        worst_vs_reference_m < 1.0,
        "the resumed filter was {worst_vs_reference_m:.2} m from the uninterrupted one"
    );
    assert!(
        worst_vs_truth_m < 2.0,
        "the resumed filter was {worst_vs_truth_m:.2} m from the truth"
    );
    println!(
        "resumed after a 0.6 s gap: at most {worst_vs_reference_m:.3} m from the uninterrupted filter, {worst_vs_truth_m:.3} m from the truth"
    );
}
