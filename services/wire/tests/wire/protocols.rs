//! One [`Proto`] description per decoder, and the generic tests instantiated for each.

use crate::common::{Proto, protocol_tests};
use auv_wire::*;
use proptest::prelude::*;

/// An NMEA sentence with a correct checksum around `body` (between `$` and `*`).
pub fn nmea_line(body: &str) -> Vec<u8> {
    format!("${body}*{:02X}\r\n", checksum::xor8(body.as_bytes())).into_bytes()
}

/// An A50 line with a correct CRC around `text` (from `w`, before `*`).
pub fn a50_line(text: &str) -> Vec<u8> {
    format!("{text}*{:02x}\r\n", checksum::crc8(text.as_bytes())).into_bytes()
}

fn bytes_of(f: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut v = Vec::new();
    f(&mut v);
    v
}

// ---------------------------------------------------------------------------------------
// NMEA

pub struct Nmea;

fn arb_talker() -> impl Strategy<Value = nmea::Talker> {
    prop::sample::select(vec![*b"GP", *b"GN", *b"GL", *b"GA", *b"GB"]).prop_map(nmea::Talker)
}

fn arb_format() -> impl Strategy<Value = nmea::NmeaFormat> {
    prop::sample::select(vec![nmea::NmeaFormat::REFERENCE, nmea::NmeaFormat::PRECISE])
}

fn arb_gga() -> impl Strategy<Value = nmea::Gga> {
    (
        (arb_talker(), prop::option::of(0.0..86399.0f64)),
        (
            prop::option::of(-89.9..89.9f64),
            prop::option::of(-179.9..179.9f64),
        ),
        (
            0u8..=8,
            prop::option::of(0u8..40),
            prop::option::of(0.5..30.0f64),
        ),
        (
            prop::option::of(-100.0..5000.0f64),
            prop::option::of(-100.0..100.0f64),
            prop::option::of(0.0..100.0f64),
            prop::option::of(0u16..=1023),
        ),
    )
        .prop_map(
            |((talker, time_s), (lat, lon), (q, sats, hdop), (alt, geoid, age, station))| {
                nmea::Gga {
                    talker,
                    time_s,
                    latitude_deg: lat,
                    longitude_deg: lon,
                    fix_quality: q,
                    satellites: sats,
                    hdop,
                    altitude_m: alt,
                    geoid_separation_m: geoid,
                    dgps_age_s: age,
                    dgps_station: station,
                }
            },
        )
}

fn arb_rmc() -> impl Strategy<Value = nmea::Rmc> {
    (
        (
            arb_talker(),
            prop::option::of(0.0..86399.0f64),
            any::<bool>(),
        ),
        (
            prop::option::of(-89.9..89.9f64),
            prop::option::of(-179.9..179.9f64),
        ),
        (
            prop::option::of(0.0..100.0f64),
            prop::option::of(0.0..359.9f64),
        ),
        prop::option::of((1u8..=28, 1u8..=12, 0u8..=99)),
        prop::option::of(-30.0..30.0f64),
        prop::option::of((
            prop::sample::select(b"ADEN".to_vec()),
            prop::option::of(prop::sample::select(b"SCUV".to_vec())),
        )),
    )
        .prop_map(
            |((talker, time_s, valid), (lat, lon), (speed, course), date, var, mode)| nmea::Rmc {
                talker,
                time_s,
                valid,
                latitude_deg: lat,
                longitude_deg: lon,
                speed_knots: speed,
                course_true_deg: course,
                date: date.map(|(day, month, year_yy)| nmea::NmeaDate {
                    day,
                    month,
                    year_yy,
                }),
                magnetic_variation_deg: var,
                mode: mode.map(|m| m.0),
                nav_status: mode.and_then(|m| m.1),
            },
        )
}

fn arb_vtg() -> impl Strategy<Value = nmea::Vtg> {
    (
        arb_talker(),
        prop::option::of(0.0..359.9f64),
        prop::option::of(0.0..359.9f64),
        prop::option::of(0.0..100.0f64),
        prop::option::of(0.0..180.0f64),
        prop::option::of(prop::sample::select(b"ADEN".to_vec())),
    )
        .prop_map(|(talker, t, m, kn, kmh, mode)| nmea::Vtg {
            talker,
            course_true_deg: t,
            course_magnetic_deg: m,
            speed_knots: kn,
            speed_kmh: kmh,
            mode,
        })
}

impl Proto for Nmea {
    type D = nmea::NmeaDecoder;

    fn samples() -> Vec<Vec<u8>> {
        crate::vectors::NMEA_VECTORS
            .iter()
            .map(|s| format!("{s}\r\n").into_bytes())
            .collect()
    }

    fn oversized() -> Option<Vec<u8>> {
        Some(format!("$GPGGA,{}*00\r\n", "1".repeat(120)).into_bytes())
    }

    fn out_of_range() -> Vec<Vec<u8>> {
        vec![
            nmea_line("GPGGA,123519,9100.000,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"),
            nmea_line("GPGGA,123519,4807.038,N,18100.000,E,1,08,0.9,545.4,M,46.9,M,,"),
            nmea_line("GPGGA,123519,4807.038,N,01160.000,E,1,08,0.9,545.4,M,46.9,M,,"),
            nmea_line("GPGGA,253519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"),
            nmea_line("GPGGA,123519,4807.038,N,01131.000,E,1,08,nan,545.4,M,46.9,M,,"),
            nmea_line("GPGGA,123519,4807.038,N,01131.000,E,9,08,0.9,545.4,M,46.9,M,,"),
            nmea_line("GPRMC,123519,A,4807.038,N,01131.000,E,inf,084.4,230394,003.1,W"),
            nmea_line("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,400.0,230394,003.1,W"),
            nmea_line("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,231394,003.1,W"),
            nmea_line("GNVTG,054.7,T,034.4,M,-005.5,N,010.2,K,A"),
            nmea_line("GNVTG,NaN,T,034.4,M,005.5,N,010.2,K,A"),
        ]
    }

    fn garbage_ok(b: u8) -> bool {
        b != b'$'
    }

    fn case_insensitive_hex() -> bool {
        true
    }

    fn arb_frame() -> BoxedStrategy<Vec<u8>> {
        prop_oneof![
            (arb_gga(), arb_format()).prop_map(|(g, f)| bytes_of(|o| nmea::encode_gga(o, &g, &f))),
            (arb_rmc(), arb_format()).prop_map(|(r, f)| bytes_of(|o| nmea::encode_rmc(o, &r, &f))),
            (arb_vtg(), arb_format()).prop_map(|(v, f)| bytes_of(|o| nmea::encode_vtg(o, &v, &f))),
            (
                prop::sample::select(vec!["GPGSV", "GNGSA", "GPZDA", "PGRME", "GLGSV", "GPTXT"]),
                "(,[0-9A-Za-z.]{0,6}){0,8}",
            )
                .prop_map(|(address, fields)| nmea_line(&format!("{address}{fields}"))),
        ]
        .boxed()
    }
}

protocol_tests!(nmea_decoder, Nmea);

// ---------------------------------------------------------------------------------------
// Xsens

pub struct Xsens;

impl Proto for Xsens {
    type D = xsens::XsensDecoder;

    fn samples() -> Vec<Vec<u8>> {
        let mtdata2 = crate::vectors::hex(crate::vectors::XSENS_GOLDEN_6);
        vec![
            bytes_of(|o| xsens::encode_message(o, xsens::mid::MT_DATA2, &mtdata2).unwrap()),
            vec![0xFA, 0xFF, 0x30, 0x00, 0xD1],
            vec![0xFA, 0xFF, 0x10, 0x00, 0xF1],
            bytes_of(|o| xsens::encode_message(o, 0x36, &[0x5A; 300]).unwrap()),
        ]
    }

    fn oversized() -> Option<Vec<u8>> {
        Some(vec![0xFA, 0xFF, 0x36, 0xFF, 0x08, 0x01])
    }

    fn out_of_range() -> Vec<Vec<u8>> {
        // The raw decoder has no values to check; MTData2 ranges are checked by
        // `MtData2::parse` (see `values.rs`).
        Vec::new()
    }

    fn garbage_ok(b: u8) -> bool {
        b != 0xFA
    }

    fn arb_frame() -> BoxedStrategy<Vec<u8>> {
        (
            any::<u8>(),
            prop_oneof![
                prop::collection::vec(any::<u8>(), 0..64),
                prop::collection::vec(any::<u8>(), 250..400),
            ],
        )
            .prop_map(|(mid, p)| bytes_of(|o| xsens::encode_message(o, mid, &p).unwrap()))
            .boxed()
    }
}

protocol_tests!(xsens_decoder, Xsens);

// ---------------------------------------------------------------------------------------
// PD0

pub struct Pd0;

pub fn pd0_spec(number: u32, pg: u8, month: u8) -> pd0::EnsembleSpec {
    pd0::EnsembleSpec {
        ensemble_number: number,
        time: pd0::RtcTime {
            year: 2025,
            month,
            day: 14,
            hour: 9,
            minute: 30,
            second: 5,
            hundredths: 25,
        },
        coordinates: pd0::Coordinates::Ship,
        speed_of_sound_mps: 1500,
        bottom_track: pd0::BottomTrack {
            range_m: [Some(12.34), Some(12.5), None, Some(700.01)],
            velocity_mps: [Some(-0.512), Some(1.5), Some(0.0), None],
            correlation: [120, 121, 0, 119],
            eval_amplitude: [80, 81, 0, 79],
            percent_good: [100, 99, pg, 100],
        },
    }
}

fn arb_pd0() -> impl Strategy<Value = pd0::EnsembleSpec> {
    let range = prop::option::of((1u32..2_000_000).prop_map(|cm| cm as f32 / 100.0));
    let vel = prop::option::of((-20_000i32..20_000).prop_map(|mm| mm as f32 / 1000.0));
    (
        (0u32..0x00FF_FFFF, 2000u16..2100, 1u8..=12, 1u8..=28),
        (0u8..24, 0u8..60, 0u8..60, 0u8..100),
        prop::sample::select(vec![
            pd0::Coordinates::Beam,
            pd0::Coordinates::Instrument,
            pd0::Coordinates::Ship,
            pd0::Coordinates::Earth,
        ]),
        (prop::array::uniform4(range), prop::array::uniform4(vel)),
        (
            any::<[u8; 4]>(),
            any::<[u8; 4]>(),
            prop::array::uniform4(0u8..=100),
        ),
    )
        .prop_map(
            |(
                (n, year, month, day),
                (hour, minute, second, hundredths),
                c,
                (r, v),
                (corr, amp, pg),
            )| {
                pd0::EnsembleSpec {
                    ensemble_number: n,
                    time: pd0::RtcTime {
                        year,
                        month,
                        day,
                        hour,
                        minute,
                        second,
                        hundredths,
                    },
                    coordinates: c,
                    speed_of_sound_mps: 1500,
                    bottom_track: pd0::BottomTrack {
                        range_m: r,
                        velocity_mps: v,
                        correlation: corr,
                        eval_amplitude: amp,
                        percent_good: pg,
                    },
                }
            },
        )
}

impl Proto for Pd0 {
    type D = pd0::Pd0Decoder;

    fn samples() -> Vec<Vec<u8>> {
        vec![
            bytes_of(|o| pd0::encode_ensemble(o, &pd0_spec(7, 98, 6))),
            crate::vectors::ooici_ensemble(),
            bytes_of(|o| pd0::encode_ensemble(o, &pd0_spec(0x01_0203, 97, 7))),
        ]
    }

    fn oversized() -> Option<Vec<u8>> {
        Some(vec![0x7F, 0x7F, 0x01, 0x10, 0x00, 0x03])
    }

    fn out_of_range() -> Vec<Vec<u8>> {
        vec![
            bytes_of(|o| pd0::encode_ensemble(o, &pd0_spec(1, 101, 6))),
            bytes_of(|o| pd0::encode_ensemble(o, &pd0_spec(1, 100, 13))),
            bytes_of(|o| pd0::encode_ensemble(o, &pd0_spec(1, 100, 0))),
        ]
    }

    fn arb_frame() -> BoxedStrategy<Vec<u8>> {
        arb_pd0()
            .prop_map(|s| bytes_of(|o| pd0::encode_ensemble(o, &s)))
            .boxed()
    }
}

protocol_tests!(pd0_decoder, Pd0);

// ---------------------------------------------------------------------------------------
// Water Linked DVL-A50

pub struct A50;

pub fn a50_velocity(vx: f64) -> a50::VelocityReport {
    a50::VelocityReport {
        vx_mps: vx,
        vy_mps: -0.4,
        vz_mps: 0.002,
        valid: true,
        altitude_m: 1.3,
        fom_mps: 0.002,
        covariance: [1e-7, 0.0, 1.4e-6, 0.0, 1.2e-7, 0.0, 2e-7, 0.0, 1e-7],
        time_of_validity_us: 1_700_000_000_123_456,
        time_of_transmission_us: 1_700_000_000_140_000,
        time_since_last_ms: 123.0,
        status: 0,
    }
}

fn arb_a50() -> impl Strategy<Value = Vec<u8>> {
    let v = (-5000i32..5000).prop_map(|mm| f64::from(mm) / 1000.0);
    prop_oneof![
        (
            (v.clone(), v.clone(), v.clone(), any::<bool>()),
            (
                (-100i32..50_000).prop_map(|cm| f64::from(cm) / 100.0),
                (0i32..3000).prop_map(|x| f64::from(x) / 1000.0)
            ),
            prop::array::uniform9((-1000i32..1000).prop_map(|x| f64::from(x) / 1.0e6)),
            (
                any::<u32>(),
                any::<u32>(),
                (0i32..100_000).prop_map(|x| f64::from(x) / 100.0),
                any::<u8>()
            ),
        )
            .prop_map(
                |((vx, vy, vz, valid), (alt, fom), cov, (tov, tot, ms, status))| {
                    let r = a50::VelocityReport {
                        vx_mps: vx,
                        vy_mps: vy,
                        vz_mps: vz,
                        valid,
                        altitude_m: alt.max(-1.0),
                        fom_mps: fom,
                        covariance: cov,
                        time_of_validity_us: u64::from(tov) * 1000,
                        time_of_transmission_us: u64::from(tot) * 1000,
                        time_since_last_ms: ms,
                        status,
                    };
                    bytes_of(|o| a50::encode_velocity_report(o, &r))
                }
            ),
        (
            0u8..4,
            v.clone(),
            (-100i32..10_000).prop_map(|cm| f64::from(cm) / 100.0),
            -120i32..0,
            -150i32..0
        )
            .prop_map(|(id, vel, dist, rssi, nsd)| {
                let r = a50::TransducerReport {
                    id,
                    velocity_mps: vel,
                    distance_m: dist.max(-1.0),
                    rssi_dbm: f64::from(rssi),
                    nsd_dbm: f64::from(nsd),
                };
                bytes_of(|o| a50::encode_transducer_report(o, &r))
            }),
        (
            0u32..2_000_000_000,
            prop::array::uniform3(-100_000i32..100_000),
            0i32..1000,
            prop::array::uniform3(-1800i32..1800),
            0u8..2
        )
            .prop_map(|(t, xyz, std, rpy, status)| {
                let r = a50::DeadReckoningReport {
                    time_stamp_s: f64::from(t) / 1000.0,
                    x_m: f64::from(xyz[0]) / 100.0,
                    y_m: f64::from(xyz[1]) / 100.0,
                    z_m: f64::from(xyz[2]) / 100.0,
                    pos_std_m: f64::from(std) / 10.0,
                    roll_deg: f64::from(rpy[0]) / 10.0,
                    pitch_deg: f64::from(rpy[1]) / 20.0,
                    yaw_deg: f64::from(rpy[2]) / 10.0,
                    status,
                };
                bytes_of(|o| a50::encode_dead_reckoning_report(o, &r))
            }),
        prop::sample::select(vec![
            "wra",
            "wrn",
            "wr?",
            "wr!",
            "wrv,2.6.0",
            "wrx,112.83,0.007,0.017,0.006,0.000,0.93,y,0"
        ])
        .prop_map(a50_line),
    ]
}

impl Proto for A50 {
    type D = a50::A50Decoder;

    fn samples() -> Vec<Vec<u8>> {
        vec![
            bytes_of(|o| a50::encode_velocity_report(o, &a50_velocity(0.12))),
            format!("{}\r\n", crate::vectors::A50_WRU).into_bytes(),
            format!("{}\n", crate::vectors::A50_WRP).into_bytes(),
        ]
    }

    fn oversized() -> Option<Vec<u8>> {
        Some(format!("wrz,{}", "0.0,".repeat(80)).into_bytes())
    }

    fn out_of_range() -> Vec<Vec<u8>> {
        vec![
            bytes_of(|o| a50::encode_velocity_report(o, &a50_velocity(f64::NAN))),
            bytes_of(|o| a50::encode_velocity_report(o, &a50_velocity(f64::INFINITY))),
            bytes_of(|o| a50::encode_velocity_report(o, &a50_velocity(50.0))),
            a50_line(
                "wrz,0.120,-0.400,2.000,y,-5.00,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1",
            ),
            a50_line("wru,7,0.070,1.10,-40,-95"),
            a50_line("wru,0,0.070,nan,-40,-95"),
            a50_line("wrp,49056.809,0.41,0.15,1.23,0.4,inf,13.0,19.3,0"),
        ]
    }

    fn garbage_ok(b: u8) -> bool {
        b != b'w'
    }

    fn case_insensitive_hex() -> bool {
        true
    }

    fn arb_frame() -> BoxedStrategy<Vec<u8>> {
        arb_a50().boxed()
    }
}

protocol_tests!(a50_decoder, A50);

// ---------------------------------------------------------------------------------------
// Keller

/// Keller frames have no start marker: any address byte followed by a function code is a
/// candidate. Garbage for the equality property leaves out the function codes (48, 73 and
/// exceptions, ≥ 0x80), so that no candidate can begin inside it.
/// Keller frames have no start marker: any address byte (1-250) can begin a candidate, and a
/// candidate of garbage followed by the first bytes of a real frame passes the CRC-16 once in
/// 65 536 tries (a long property run found one: `7D B0 80 B8 95`). The exact-equality property
/// would then measure that collision rate, so its garbage holds no address bytes; the
/// never-panics properties still get arbitrary bytes.
fn keller_garbage_ok(b: u8) -> bool {
    b == 0 || b > keller::TRANSPARENT_ADDRESS
}

pub struct KellerRequests;

impl Proto for KellerRequests {
    type D = keller::RequestDecoder;

    fn samples() -> Vec<Vec<u8>> {
        vec![
            bytes_of(|o| keller::encode_read_channel_request(o, 1, keller::P1)),
            bytes_of(|o| keller::encode_initialise_request(o, 1)),
            bytes_of(|o| keller::encode_read_channel_request(o, 250, keller::TOB1)),
        ]
    }

    fn oversized() -> Option<Vec<u8>> {
        None
    }

    fn out_of_range() -> Vec<Vec<u8>> {
        Vec::new()
    }

    fn garbage_ok(b: u8) -> bool {
        keller_garbage_ok(b)
    }

    fn arb_frame() -> BoxedStrategy<Vec<u8>> {
        prop_oneof![
            (0u8..=250).prop_map(|a| keller::Request::Initialise { address: a }),
            (0u8..=250, 0u8..=5)
                .prop_map(|(address, channel)| keller::Request::ReadChannel { address, channel }),
        ]
        .prop_map(|r| bytes_of(|o| keller::encode_request(o, &r)))
        .boxed()
    }
}

protocol_tests!(keller_requests, KellerRequests);

pub struct KellerReplies;

impl Proto for KellerReplies {
    type D = keller::ReplyDecoder;

    fn samples() -> Vec<Vec<u8>> {
        vec![
            bytes_of(|o| keller::encode_channel_reply(o, 1, 1.013_25, 0)),
            bytes_of(|o| {
                keller::encode_initialise_reply(
                    o,
                    1,
                    &keller::DeviceInfo {
                        class: 5,
                        group: 20,
                        year: 10,
                        week: 32,
                        buffer: 10,
                        state: 0,
                    },
                )
            }),
            bytes_of(|o| {
                keller::encode_exception_reply(
                    o,
                    1,
                    keller::FN_READ_CHANNEL,
                    keller::EXC_NOT_INITIALISED,
                )
            }),
        ]
    }

    fn oversized() -> Option<Vec<u8>> {
        None
    }

    fn out_of_range() -> Vec<Vec<u8>> {
        [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 2000.0, -5.0]
            .iter()
            .map(|&v| bytes_of(|o| keller::encode_channel_reply(o, 1, v, 0)))
            .collect()
    }

    fn garbage_ok(b: u8) -> bool {
        keller_garbage_ok(b)
    }

    fn arb_frame() -> BoxedStrategy<Vec<u8>> {
        let body = prop_oneof![
            any::<[u8; 6]>().prop_map(|b| keller::ReplyBody::Initialise(keller::DeviceInfo {
                class: b[0],
                group: b[1],
                year: b[2],
                week: b[3],
                buffer: b[4],
                state: b[5],
            })),
            (-1.0f32..1000.0, any::<u8>()).prop_map(|(value, status)| {
                keller::ReplyBody::ChannelValue(keller::ChannelValue {
                    channel: keller::P1,
                    value,
                    status,
                })
            }),
            (0u8..0x80, any::<u8>())
                .prop_map(|(function, code)| keller::ReplyBody::Exception { function, code }),
        ];
        (1u8..=250, body)
            .prop_map(|(address, body)| {
                bytes_of(|o| keller::encode_reply(o, &keller::Reply { address, body }))
            })
            .boxed()
    }
}

protocol_tests!(keller_replies, KellerReplies);

// ---------------------------------------------------------------------------------------
// Ping360

pub struct Ping;

pub fn ping_settings(angle: u16, gain: u8) -> ping360::PingSettings {
    ping360::PingSettings {
        mode: 1,
        gain_setting: gain,
        angle_grad: angle,
        transmit_duration_us: 32,
        sample_period_ticks: 80,
        transmit_frequency_khz: 740,
        number_of_samples: 10,
    }
}

fn packet(message: ping360::Message) -> Vec<u8> {
    bytes_of(|o| {
        ping360::encode(
            o,
            &ping360::Packet {
                src: 0,
                dst: 1,
                message,
            },
        )
        .unwrap()
    })
}

fn arb_ping_settings(with_angle: bool) -> impl Strategy<Value = ping360::PingSettings> {
    (
        0u8..=2,
        0u16..400,
        any::<u16>(),
        80u16..40000,
        500u16..1000,
        0u16..=1200,
    )
        .prop_map(
            move |(gain_setting, angle, td, sp, tf, n)| ping360::PingSettings {
                mode: 1,
                gain_setting,
                angle_grad: if with_angle { angle } else { 0 },
                transmit_duration_us: td,
                sample_period_ticks: sp,
                transmit_frequency_khz: tf,
                number_of_samples: n,
            },
        )
}

fn arb_sector() -> impl Strategy<Value = ping360::Sector> {
    (0u16..400, 0u16..400, 1u8..=10, 0u8..=100).prop_map(|(a, b, s, d)| ping360::Sector {
        start_angle_grad: a,
        stop_angle_grad: b,
        num_steps: s,
        delay_ms: d,
    })
}

fn arb_samples() -> impl Strategy<Value = ping360::Samples> {
    prop::collection::vec(any::<u8>(), 0..1201).prop_map(|v| ping360::Samples::new(&v).unwrap())
}

impl Proto for Ping {
    type D = ping360::PingDecoder;

    fn samples() -> Vec<Vec<u8>> {
        vec![
            crate::vectors::PING_GENERAL_REQUEST.to_vec(),
            packet(ping360::Message::DeviceData {
                settings: ping_settings(200, 1),
                samples: ping360::Samples::new(&[0, 1, 2, 3, 250, 251, 252, 253, 254, 255])
                    .unwrap(),
            }),
            packet(ping360::Message::Transducer {
                settings: ping_settings(399, 0),
                transmit: true,
            }),
        ]
    }

    fn oversized() -> Option<Vec<u8>> {
        Some(vec![b'B', b'R', 0xFF, 0x10, 0x00, 0x00])
    }

    fn out_of_range() -> Vec<Vec<u8>> {
        let transducer_payload = |transmit: u8| {
            let mut p = vec![1, 1, 0, 0, 32, 0, 80, 0, 0xE4, 0x02, 10, 0];
            p.extend_from_slice(&[transmit, 0]);
            p
        };
        vec![
            packet(ping360::Message::DeviceData {
                settings: ping_settings(400, 1),
                samples: ping360::Samples::new(&[1, 2, 3]).unwrap(),
            }),
            packet(ping360::Message::Transducer {
                settings: ping_settings(10, 3),
                transmit: false,
            }),
            bytes_of(|o| {
                ping360::encode_raw(o, ping360::id::TRANSDUCER, 0, 1, &transducer_payload(2))
                    .unwrap()
            }),
        ]
    }

    fn arb_frame() -> BoxedStrategy<Vec<u8>> {
        use ping360::Message as M;
        let message = prop_oneof![
            any::<u16>().prop_map(|acked_id| M::Ack { acked_id }),
            (any::<u16>(), prop::collection::vec(any::<u8>(), 0..128)).prop_map(
                |(nacked_id, t)| M::Nack {
                    nacked_id,
                    text: ping360::Text::new(&t).unwrap()
                }
            ),
            any::<u16>().prop_map(|requested_id| M::GeneralRequest { requested_id }),
            (arb_ping_settings(true), arb_samples())
                .prop_map(|(settings, samples)| M::DeviceData { settings, samples }),
            (arb_ping_settings(true), arb_sector(), arb_samples()).prop_map(
                |(settings, sector, samples)| M::AutoDeviceData {
                    settings,
                    sector,
                    samples
                }
            ),
            (arb_ping_settings(true), any::<bool>())
                .prop_map(|(settings, transmit)| M::Transducer { settings, transmit }),
            (arb_ping_settings(false), arb_sector())
                .prop_map(|(settings, sector)| M::AutoTransmit { settings, sector }),
            (0u8..=1).prop_map(|bootloader| M::Reset { bootloader }),
            Just(M::MotorOff),
            (any::<u8>(), any::<u8>(), any::<[u8; 3]>()).prop_map(
                |(device_type, device_revision, firmware_version)| M::DeviceInformation {
                    device_type,
                    device_revision,
                    firmware_version
                }
            ),
        ];
        (any::<u8>(), any::<u8>(), message)
            .prop_map(|(src, dst, message)| {
                bytes_of(|o| ping360::encode(o, &ping360::Packet { src, dst, message }).unwrap())
            })
            .boxed()
    }
}

protocol_tests!(ping_decoder, Ping);

// ---------------------------------------------------------------------------------------
// Dynamixel

fn dxl(id: u8, instruction: dynamixel::Instruction) -> Vec<u8> {
    bytes_of(|o| {
        dynamixel::encode_instruction(o, &dynamixel::InstructionPacket { id, instruction }).unwrap()
    })
}

fn params(b: &[u8]) -> dynamixel::Params {
    dynamixel::Params::new(b).unwrap()
}

pub struct DxlInstructions;

impl Proto for DxlInstructions {
    type D = dynamixel::InstructionDecoder;

    fn samples() -> Vec<Vec<u8>> {
        use dynamixel::Instruction as I;
        vec![
            dxl(
                1,
                I::Read {
                    address: dynamixel::PRESENT_POSITION,
                    length: 6,
                },
            ),
            bytes_of(|o| dynamixel::encode_goal_position(o, 1, 700)),
            dxl(1, I::Ping),
            dxl(
                dynamixel::BROADCAST_ID,
                I::SyncWrite {
                    address: dynamixel::GOAL_POSITION,
                    data_len: 4,
                    entries: params(&[1, 0x10, 0x02, 0x50, 0x00, 2, 0x00, 0x02, 0x00, 0x01]),
                },
            ),
        ]
    }

    fn oversized() -> Option<Vec<u8>> {
        Some(vec![0xFF, 0xFF, 0x01, 0xFF])
    }

    fn out_of_range() -> Vec<Vec<u8>> {
        use dynamixel::Instruction as I;
        vec![
            bytes_of(|o| dynamixel::encode_goal_position(o, 1, 2000)),
            dxl(
                1,
                I::Write {
                    address: dynamixel::TORQUE_ENABLE,
                    data: params(&[2]),
                },
            ),
            dxl(
                1,
                I::RegWrite {
                    address: dynamixel::MOVING_SPEED,
                    data: params(&[0xDC, 0x05]),
                },
            ),
            dxl(
                dynamixel::BROADCAST_ID,
                I::SyncWrite {
                    address: dynamixel::GOAL_POSITION,
                    data_len: 2,
                    entries: params(&[1, 0x00, 0x02, 2, 0x00, 0x04]),
                },
            ),
        ]
    }

    fn garbage_ok(b: u8) -> bool {
        b != 0xFF
    }

    fn arb_frame() -> BoxedStrategy<Vec<u8>> {
        use dynamixel::Instruction as I;
        // Data written well away from the checked registers (0x18..=0x21) is arbitrary.
        let data = prop::collection::vec(any::<u8>(), 1..20);
        let instruction = prop_oneof![
            Just(I::Ping),
            (any::<u8>(), any::<u8>()).prop_map(|(address, length)| I::Read { address, length }),
            (0x30u8..0x60, data.clone()).prop_map(|(address, d)| I::Write {
                address,
                data: params(&d)
            }),
            (0x30u8..0x60, data).prop_map(|(address, d)| I::RegWrite {
                address,
                data: params(&d)
            }),
            Just(I::Action),
            Just(I::Reset),
            (
                0u16..=1023,
                0u16..=1023,
                prop::collection::vec(0u8..=253, 1..6)
            )
                .prop_map(|(pos, speed, ids)| {
                    let mut e = Vec::new();
                    for id in ids {
                        e.push(id);
                        e.extend_from_slice(&pos.to_le_bytes());
                        e.extend_from_slice(&speed.to_le_bytes());
                    }
                    I::SyncWrite {
                        address: dynamixel::GOAL_POSITION,
                        data_len: 4,
                        entries: params(&e),
                    }
                }),
        ];
        (0u8..=254, instruction)
            .prop_map(|(id, i)| dxl(id, i))
            .boxed()
    }
}

protocol_tests!(dynamixel_instructions, DxlInstructions);

pub struct DxlStatus;

/// The driver's status decoder after it asked for 6 bytes (present position, speed, load).
#[derive(Debug, Clone)]
pub struct Status6(dynamixel::StatusDecoder);

impl Default for Status6 {
    fn default() -> Self {
        let mut d = dynamixel::StatusDecoder::new();
        d.expect_params(Some(6));
        Status6(d)
    }
}

impl Decoder for Status6 {
    type Frame = dynamixel::StatusPacket;
    fn push(&mut self, byte: u8) -> Option<Decoded<Self::Frame>> {
        self.0.push(byte)
    }
    fn reset(&mut self) {
        self.0.reset();
    }
}

impl DecoderExt for Status6 {
    fn poll(&mut self) -> Option<Decoded<Self::Frame>> {
        self.0.poll()
    }
    fn flush(&mut self) -> Option<Decoded<Self::Frame>> {
        self.0.flush()
    }
}

fn status(id: u8, error: u8, p: &[u8]) -> Vec<u8> {
    bytes_of(|o| {
        dynamixel::encode_status(
            o,
            &dynamixel::StatusPacket {
                id,
                error,
                params: params(p),
            },
        )
        .unwrap()
    })
}

impl Proto for DxlStatus {
    type D = Status6;

    fn samples() -> Vec<Vec<u8>> {
        vec![
            status(1, 0, &[0x00, 0x02, 0x10, 0x04, 0x20, 0x00]),
            status(1, 0, &[0xFF, 0x03, 0x00, 0x00, 0xFF, 0x07]),
            status(
                3,
                dynamixel::error::OVERLOAD | dynamixel::error::OVERHEATING,
                &[0x20, 0, 0, 0, 0, 0],
            ),
        ]
    }

    fn oversized() -> Option<Vec<u8>> {
        Some(vec![0xFF, 0xFF, 0x01, 0xF0])
    }

    fn out_of_range() -> Vec<Vec<u8>> {
        vec![status(1, 0x80, &[0; 6])]
    }

    fn garbage_ok(b: u8) -> bool {
        b != 0xFF
    }

    fn arb_frame() -> BoxedStrategy<Vec<u8>> {
        (0u8..=253, 0u8..0x80, prop::collection::vec(any::<u8>(), 6))
            .prop_map(|(id, e, p)| status(id, e, &p))
            .boxed()
    }
}

protocol_tests!(dynamixel_status, DxlStatus);

// ---------------------------------------------------------------------------------------
// auvbus

pub struct Auvbus;

pub fn auvbus_frame(m: auvbus::Message) -> Vec<u8> {
    bytes_of(|o| auvbus::encode(o, &m))
}

impl Proto for Auvbus {
    type D = auvbus::AuvbusDecoder;

    fn samples() -> Vec<Vec<u8>> {
        use auvbus::*;
        vec![
            auvbus_frame(Message::ThrusterCommand(ThrusterCommand {
                thrust_n: 12.5,
                seq: 7,
            })),
            auvbus_frame(Message::ShifterStatus(ShifterStatus {
                position_m: -0.05,
                velocity_mps: 0.01,
                current_a: 0.8,
                flags: shifter_flag::HOMED,
                seq: 42,
            })),
            auvbus_frame(Message::ThrusterStatus(ThrusterStatus {
                thrust_n: 12.0,
                rpm: 1500.0,
                current_a: 3.2,
                faults: 0,
                seq: 7,
            })),
        ]
    }

    fn oversized() -> Option<Vec<u8>> {
        Some(vec![0xA5, 0x5A, 0x41, 0x10])
    }

    fn out_of_range() -> Vec<Vec<u8>> {
        use auvbus::*;
        let tc = |t: f32| {
            auvbus_frame(Message::ThrusterCommand(ThrusterCommand {
                thrust_n: t,
                seq: 1,
            }))
        };
        vec![
            tc(f32::NAN),
            tc(f32::INFINITY),
            tc(150.0),
            tc(-100.5),
            auvbus_frame(Message::ThrusterStatus(ThrusterStatus {
                thrust_n: 0.0,
                rpm: f32::NEG_INFINITY,
                current_a: 0.0,
                faults: 0,
                seq: 0,
            })),
            auvbus_frame(Message::ShifterStatus(ShifterStatus {
                position_m: 0.3,
                velocity_mps: 0.0,
                current_a: 0.0,
                flags: 0,
                seq: 0,
            })),
            auvbus_frame(Message::ShifterCommand(ShifterCommand {
                mode: ShifterMode::Run,
                force_n: 250.0,
                seq: 0,
            })),
            bytes_of(|o| encode_raw(o, id::MASS_SHIFTER_COMMAND, &[5, 0, 0, 0, 0, 1, 0]).unwrap()),
        ]
    }

    fn arb_frame() -> BoxedStrategy<Vec<u8>> {
        use auvbus::*;
        let m = prop_oneof![
            (-100.0f32..=100.0, any::<u16>()).prop_map(|(thrust_n, seq)| Message::ThrusterCommand(
                ThrusterCommand { thrust_n, seq }
            )),
            (
                -100.0f32..=100.0,
                -10000.0f32..=10000.0,
                -50.0f32..=50.0,
                any::<u16>(),
                any::<u16>()
            )
                .prop_map(|(thrust_n, rpm, current_a, faults, seq)| {
                    Message::ThrusterStatus(ThrusterStatus {
                        thrust_n,
                        rpm,
                        current_a,
                        faults,
                        seq,
                    })
                }),
            (
                prop::sample::select(vec![ShifterMode::Stop, ShifterMode::Run, ShifterMode::Home]),
                -200.0f32..=200.0,
                any::<u16>()
            )
                .prop_map(|(mode, force_n, seq)| Message::ShifterCommand(
                    ShifterCommand { mode, force_n, seq }
                )),
            (
                -0.2f32..=0.2,
                -1.0f32..=1.0,
                -20.0f32..=20.0,
                any::<u16>(),
                any::<u16>()
            )
                .prop_map(|(position_m, velocity_mps, current_a, flags, seq)| {
                    Message::ShifterStatus(ShifterStatus {
                        position_m,
                        velocity_mps,
                        current_a,
                        flags,
                        seq,
                    })
                }),
            (0u8..=1, any::<u16>())
                .prop_map(|(actions, seq)| Message::HullCommand(HullCommand { actions, seq })),
            (
                (any::<u8>(), any::<u8>()),
                (0.0f32..=400.0, -150.0f32..=150.0),
                (0.0f32..=60.0, -100.0f32..=100.0),
                any::<u16>()
            )
                .prop_map(
                    |((leaks, flags), (pressure, temperature), (voltage, current), seq)| {
                        Message::HullStatus(HullStatus {
                            leaks,
                            flags,
                            internal_pressure_kpa: pressure,
                            internal_temperature_c: temperature,
                            battery_voltage_v: voltage,
                            battery_current_a: current,
                            seq,
                        })
                    }
                ),
        ];
        m.prop_map(auvbus_frame).boxed()
    }
}

protocol_tests!(auvbus_decoder, Auvbus);
