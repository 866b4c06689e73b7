//! Whatever arrives on the wire, no driver panics, and what it publishes holds what its flags
//! promise: every device's logic (the same code the processes run, through the same
//! [`Engine`]) is fed valid frames, corrupted frames and random bytes, in random chunks, with
//! ticks in between.

use auv_sensors::depth::{DepthConfig, DepthDevice};
use auv_sensors::driver::{Device, Engine, HealthLimits};
use auv_sensors::dvl::{DvlConfig, DvlDevice, DvlProtocol};
use auv_sensors::gps::{GpsConfig, GpsDevice};
use auv_sensors::imu::{ImuConfig, ImuDevice};
use auv_sensors::serial::PortSettings;
use auv_sensors::sonar::{SonarConfig, SonarDevice};
use auv_wire::{a50, keller, nmea, pd0, ping360, xsens};
use ipc_types::{Message, status};
use proptest::prelude::*;

const MS: u64 = 1_000_000;

/// How a protocol's frame carries its checksum, so that a mutated seed can be made valid
/// again and reach the code behind the checksum.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Seal {
    /// Xbus: the last byte makes the sum of every byte after `FA` zero.
    Xsens,
    /// PD0: the sum of the bytes before the last two, u16 little-endian.
    Pd0,
    /// A50: CRC-8 of the text before `*`, two hex digits.
    A50,
    /// NMEA: XOR of the text between `$` and `*`, two hex digits.
    Nmea,
    /// Keller: CRC-16/MODBUS of the bytes before the last two, high byte first.
    Keller,
    /// Ping: the sum of the bytes before the last two, u16 little-endian.
    Ping,
}

/// Makes the checksum of `frame` (a seed of protocol `seal`, maybe mutated) right again.
fn reseal(seal: Seal, frame: &mut [u8]) {
    use auv_wire::checksum;
    let n = frame.len();
    if n < 3 {
        return;
    }
    let hex = |b: u8, upper: bool| {
        let digits = if upper {
            b"0123456789ABCDEF"
        } else {
            b"0123456789abcdef"
        };
        [digits[usize::from(b >> 4)], digits[usize::from(b & 15)]]
    };
    match seal {
        Seal::Xsens => {
            let sum = checksum::sum8(&frame[1..n - 1]);
            frame[n - 1] = sum.wrapping_neg();
        }
        Seal::Pd0 | Seal::Ping => {
            let sum = checksum::sum16(&frame[..n - 2]);
            frame[n - 2..].copy_from_slice(&sum.to_le_bytes());
        }
        Seal::Keller => {
            let crc = checksum::crc16_modbus(&frame[..n - 2]);
            frame[n - 2..].copy_from_slice(&crc.to_be_bytes());
        }
        Seal::A50 | Seal::Nmea => {
            let Some(star) = frame.iter().rposition(|&c| c == b'*') else {
                return;
            };
            if star + 3 > n {
                return;
            }
            let (sum, upper) = if seal == Seal::Nmea {
                (checksum::xor8(&frame[1..star]), true)
            } else {
                (checksum::crc8(&frame[..star]), false)
            };
            frame[star + 1..star + 3].copy_from_slice(&hex(sum, upper));
        }
    }
}

/// Valid frames of every protocol, so that mutations of them reach deep into the parsers.
fn seed_frames() -> &'static [(Seal, Vec<u8>)] {
    static SEEDS: std::sync::OnceLock<Vec<(Seal, Vec<u8>)>> = std::sync::OnceLock::new();
    SEEDS.get_or_init(|| {
        let mut frames = Vec::new();
        let mut out = Vec::new();
        let mtdata = xsens::MtData2 {
            packet_counter: Some(1),
            acceleration_mps2: Some([0.0, 0.0, -9.8]),
            rate_of_turn_radps: Some([0.1, 0.0, 0.0]),
            magnetic_field_au: Some([0.5, 0.0, 0.8]),
            ..Default::default()
        };
        xsens::encode_mtdata2(&mut out, &mtdata);
        frames.push((Seal::Xsens, std::mem::take(&mut out)));
        xsens::encode_ack(&mut out, xsens::mid::GO_TO_CONFIG, &[]).unwrap();
        frames.push((Seal::Xsens, std::mem::take(&mut out)));
        let ensemble = |coordinates, velocity_mps| pd0::EnsembleSpec {
            ensemble_number: 1,
            time: pd0::RtcTime::at(2026, 1, 1, 0, 0, 0),
            coordinates,
            speed_of_sound_mps: 1500,
            bottom_track: pd0::BottomTrack {
                range_m: [Some(5.0); 4],
                velocity_mps,
                ..Default::default()
            },
        };
        pd0::encode_ensemble(
            &mut out,
            &ensemble(
                pd0::Coordinates::Ship,
                [Some(0.1), Some(-1.0), Some(0.0), Some(0.0)],
            ),
        );
        frames.push((Seal::Pd0, std::mem::take(&mut out)));
        frames.push((
        Seal::A50,
        b"wrz,0.120,-0.400,2.000,y,1.30,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1*50\r\n"
            .to_vec(),
    ));
        frames.push((
            Seal::Nmea,
            b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n".to_vec(),
        ));
        frames.push((
            Seal::Nmea,
            b"$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A\r\n".to_vec(),
        ));
        frames.push((
            Seal::Nmea,
            b"$GPVTG,054.7,T,034.4,M,005.5,N,010.2,K*48\r\n".to_vec(),
        ));
        keller::encode_initialise_reply(&mut out, 1, &keller::DeviceInfo::default());
        frames.push((Seal::Keller, std::mem::take(&mut out)));
        keller::encode_channel_reply(&mut out, 1, 2.0, 0);
        frames.push((Seal::Keller, std::mem::take(&mut out)));
        keller::encode_exception_reply(&mut out, 1, 73, 32);
        frames.push((Seal::Keller, std::mem::take(&mut out)));
        let samples: Vec<u8> = (0..300)
            .map(|i| if (100..110).contains(&i) { 200 } else { 5 })
            .collect();
        ping360::encode(
            &mut out,
            &ping360::Packet {
                src: 2,
                dst: 0,
                message: ping360::Message::DeviceData {
                    settings: ping360::PingSettings {
                        mode: 1,
                        gain_setting: 1,
                        angle_grad: 200,
                        transmit_duration_us: 100,
                        sample_period_ticks: 800,
                        transmit_frequency_khz: 750,
                        number_of_samples: 300,
                    },
                    samples: ping360::Samples::new(&samples).unwrap(),
                },
            },
        )
        .unwrap();
        frames.push((Seal::Ping, std::mem::take(&mut out)));
        // Without bottom lock: a velocity that is not valid must not be published as valid.
        frames.push((
            Seal::A50,
            b"wrz,0.000,0.000,0.000,n,-1.00,0.000,0;0;0;0;0;0;0;0;0,7,14,123.00,0*3d\r\n".to_vec(),
        ));
        pd0::encode_ensemble(
            &mut out,
            &ensemble(
                pd0::Coordinates::Instrument,
                [Some(0.3), None, Some(0.0), None],
            ),
        );
        frames.push((Seal::Pd0, std::mem::take(&mut out)));
        frames
    })
}

/// Input: a sequence of pieces, each a seed frame (maybe mutated, its checksum maybe made
/// right again) or random bytes.
fn input() -> impl Strategy<Value = Vec<u8>> {
    let n = seed_frames().len();
    let piece = prop_oneof![
        (0..n).prop_map(|i| seed_frames()[i].1.clone()),
        ((0..n), any::<u16>(), any::<u8>()).prop_map(|(i, at, x)| {
            let mut f = seed_frames()[i].1.clone();
            let k = usize::from(at) % f.len();
            f[k] ^= x | 1;
            f
        }),
        // A changed byte under a checksum made right: the content checks see it.
        (
            (0..n),
            proptest::collection::vec((any::<u16>(), any::<u8>()), 1..4)
        )
            .prop_map(|(i, changes)| {
                let (seal, ref seed) = seed_frames()[i];
                let mut f = seed.clone();
                for (at, x) in changes {
                    let k = usize::from(at) % f.len();
                    f[k] ^= x | 1;
                }
                reseal(seal, &mut f);
                f
            }),
        ((0..n), any::<u16>()).prop_map(|(i, at)| {
            let mut f = seed_frames()[i].1.clone();
            f.truncate(usize::from(at) % f.len());
            f
        }),
        proptest::collection::vec(any::<u8>(), 0..64),
    ];
    proptest::collection::vec(piece, 0..24).prop_map(|pieces| pieces.concat())
}

/// The origin near the check vector's position (48° 07.038' N, 11° 31.000' E).
fn gps_config() -> GpsConfig {
    GpsConfig {
        origin_latitude_deg: 48.1,
        origin_longitude_deg: 11.5,
        ..GpsConfig::default()
    }
}

fn check_imu(s: &ipc_types::ImuSample) {
    assert!(
        s.angular_rate_radps
            .iter()
            .chain(&s.specific_force_mps2)
            .all(|x| x.is_finite())
    );
}

fn check_dvl(s: &ipc_types::DvlSample) {
    // `VALID` is the velocity's flag (the harness runs without the stuck check, which may
    // clear it), and what is not valid is NaN, never a made-up number.
    assert_eq!(
        s.header.has(status::VALID),
        s.velocity_valid,
        "VALID and velocity_valid disagree: {s:?}"
    );
    if s.velocity_valid {
        assert!(
            s.velocity_body_mps
                .iter()
                .all(|x| x.is_finite() && x.abs() <= 10.3),
            "{s:?}"
        );
    } else {
        assert!(s.velocity_body_mps.iter().all(|x| x.is_nan()), "{s:?}");
    }
    if s.altitude_valid {
        assert!(s.altitude_m.is_finite() && s.altitude_m >= 0.0, "{s:?}");
    } else {
        assert!(s.altitude_m.is_nan(), "{s:?}");
    }
}

fn check_gps(s: &ipc_types::GpsFix) {
    if s.header.has(status::VALID) {
        assert!(s.latitude_deg.is_finite() && s.longitude_deg.is_finite());
        assert!(s.position_ned_m[0].is_finite() && s.position_ned_m[1].is_finite());
    }
}

fn check_depth(s: &ipc_types::DepthSample) {
    assert!(s.pressure_pa.is_finite() && s.depth_m.is_finite());
    assert!((-5.0..=300.0).contains(&s.depth_m));
}

fn check_sonar(s: &ipc_types::SonarContacts) {
    assert!(s.count as usize <= ipc_types::SonarContacts::CAPACITY);
    assert!(
        s.contacts().iter().all(|c| c.range_m.is_finite()
            && c.range_m >= 0.0
            && (0.0..=1.0).contains(&c.strength))
    );
    assert!(s.beam_bearing_rad.is_finite());
}

/// Feeds `bytes` in chunks of `chunk` bytes, a tick of `dt_ms` after each, through `device`.
fn run<D: Device>(
    device: D,
    bytes: &[u8],
    chunk: usize,
    dt_ms: u64,
    check: impl Fn(&D::Message),
) -> usize {
    let mut engine = Engine::new(
        device,
        HealthLimits::default(),
        &PortSettings::with_baud(115_200),
    );
    let mut now = 1_000 * MS;
    engine.on_open(now);
    let mut published = 0usize;
    let mut last_stamp = 0;
    for piece in bytes.chunks(chunk.max(1)) {
        let mut out = Vec::new();
        engine.push_bytes(piece, now, &mut |m| out.push(m));
        let read_at = now;
        now += dt_ms * MS;
        engine.tick(now, true, &mut |m| out.push(m));
        engine.requests().clear();
        for m in out {
            check(&m);
            let h = m.header();
            assert!(
                h.stamp_ns >= last_stamp && h.stamp_ns <= read_at.max(now),
                "stamps never decrease nor lie ahead: {} stamped {} ns after {} ns, read at {} ns, ticked at {} ns",
                std::any::type_name::<D>(),
                h.stamp_ns,
                last_stamp,
                read_at,
                now
            );
            assert_eq!(h.origin_ns, h.stamp_ns);
            last_stamp = h.stamp_ns;
            published += 1;
        }
    }
    let _ = engine.take_tally();
    published
}

/// A case proptest found: two MTData2 frames, a frame start cut short (`FA FF 31`), an NMEA
/// sentence, and a third frame, fed in 118-byte chunks 50 ms apart.
#[test]
fn a_cut_frame_start_between_frames_keeps_the_stamps_in_order() {
    let hex = "faff3632102002000140200c0000000000000000c11ccccd80200c3dcccccd0000000000000000c0200c3f000000000000003f4ccccde7faff31faff3632102002000140200c0000000000000000c11ccccd80200c3dcccccd0000000000000000c0200c3f000000000000003f4ccccde72447504747412c3132333531392c343830372e3033382c4e2c30313133312e3030302c452c312c30382c302e392c3534352e342c4d2c34362e392c4d2c2c2a34370d0afaff3632102002000140200c0000000000000000c11ccccd80200c3dcccccd0000000000000000c0200c3f000000000000003f4ccccde7";
    let bytes: Vec<u8> = (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect();
    run(
        ImuDevice::new(&ImuConfig::default()),
        &bytes,
        118,
        50,
        check_imu,
    );
    run(
        DvlDevice::new(&DvlConfig::default()),
        &bytes,
        118,
        50,
        check_dvl,
    );
    let a50 = DvlConfig {
        protocol: DvlProtocol::A50,
        ..DvlConfig::default()
    };
    run(DvlDevice::new(&a50), &bytes, 118, 50, check_dvl);
    run(GpsDevice::new(&gps_config()), &bytes, 118, 50, check_gps);
    run(
        DepthDevice::new(&DepthConfig::default()),
        &bytes,
        118,
        50,
        check_depth,
    );
    run(
        SonarDevice::new(&SonarConfig::default()),
        &bytes,
        118,
        50,
        check_sonar,
    );
}

proptest! {
    #[test]
    fn no_driver_panics_on_anything_from_the_wire(bytes in input(), chunk in 1usize..300, dt_ms in 0u64..80) {
        run(ImuDevice::new(&ImuConfig::default()), &bytes, chunk, dt_ms, check_imu);
        run(DvlDevice::new(&DvlConfig::default()), &bytes, chunk, dt_ms, check_dvl);
        run(DvlDevice::new(&DvlConfig { protocol: DvlProtocol::A50, ..DvlConfig::default() }), &bytes, chunk, dt_ms, check_dvl);
        run(GpsDevice::new(&gps_config()), &bytes, chunk, dt_ms, check_gps);
        run(DepthDevice::new(&DepthConfig::default()), &bytes, chunk, dt_ms, check_depth);
        run(DepthDevice::new(&DepthConfig { address: keller::TRANSPARENT_ADDRESS, ..DepthConfig::default() }), &bytes, chunk, dt_ms, check_depth);
        run(SonarDevice::new(&SonarConfig::default()), &bytes, chunk, dt_ms, check_sonar);
    }
}

#[test]
fn the_seed_frames_are_valid() {
    // The property is only as deep as its seeds: each decodes in its protocol, to one
    // frame, and resealing a valid frame leaves it as it is.
    use auv_wire::{Decoded, DecoderExt};
    fn frames_of<D: DecoderExt>(mut decoder: D, bytes: &[u8]) -> usize {
        let mut n = 0;
        decoder.feed(bytes, |r| n += matches!(r, Decoded::Frame(_)) as usize);
        n
    }
    let frames = seed_frames();
    for (seal, frame) in frames {
        let decoded = match seal {
            Seal::Xsens => frames_of(xsens::XsensDecoder::new(), frame),
            Seal::Pd0 => frames_of(pd0::Pd0Decoder::new(), frame),
            Seal::A50 => frames_of(a50::A50Decoder::new(), frame),
            Seal::Nmea => frames_of(nmea::NmeaDecoder::new(), frame),
            Seal::Keller => frames_of(keller::ReplyDecoder::new(), frame),
            Seal::Ping => frames_of(ping360::PingDecoder::new(), frame),
        };
        assert_eq!(decoded, 1, "{seal:?} seed {:02x?}", frame);
        let mut resealed = frame.clone();
        reseal(*seal, &mut resealed);
        assert_eq!(
            &resealed, frame,
            "{seal:?}: resealing a valid frame changes it"
        );
    }
    let all: Vec<u8> = frames.iter().flat_map(|(_, f)| f.clone()).collect();
    // And the harness publishes from them: the property is not vacuous.
    assert!(
        run(
            ImuDevice::new(&ImuConfig::default()),
            &all,
            64,
            5,
            check_imu
        ) >= 1
    );
    assert!(
        run(
            DvlDevice::new(&DvlConfig::default()),
            &all,
            64,
            5,
            check_dvl
        ) >= 1
    );
    let a50 = DvlConfig {
        protocol: DvlProtocol::A50,
        ..DvlConfig::default()
    };
    assert!(run(DvlDevice::new(&a50), &all, 64, 5, check_dvl) >= 1);
    // Both sides of the DVL's flags are exercised: a velocity that is valid and one that is not.
    for config in [DvlConfig::default(), a50] {
        let (valid, invalid) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
        run(DvlDevice::new(&config), &all, 64, 5, |s| {
            check_dvl(s);
            let seen = if s.velocity_valid { &valid } else { &invalid };
            seen.set(seen.get() + 1);
        });
        assert!(
            valid.get() >= 1 && invalid.get() >= 1,
            "{:?}: {} valid, {} not",
            config.protocol,
            valid.get(),
            invalid.get()
        );
    }
    assert!(run(GpsDevice::new(&gps_config()), &all, 64, 5, check_gps) >= 1);
    assert!(
        run(
            SonarDevice::new(&SonarConfig::default()),
            &all,
            64,
            5,
            check_sonar
        ) >= 1
    );
}
