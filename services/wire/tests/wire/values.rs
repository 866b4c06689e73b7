//! Protocol-specific behaviour: values, units, helpers, leniency and the checks that the
//! generic tests do not reach.

use crate::common::{decode_all, frames};
use crate::protocols::{a50_line, nmea_line, pd0_spec};
use auv_wire::*;

fn bytes_of(f: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut v = Vec::new();
    f(&mut v);
    v
}

// ---------------------------------------------------------------------------------------
// NMEA

#[test]
fn nmea_precise_format_round_trips_byte_for_byte() {
    let gga = nmea::Gga {
        talker: nmea::Talker::GN,
        time_s: Some(45319.25),
        latitude_deg: Some(-33.123_456_7),
        longitude_deg: Some(151.987_654_3),
        fix_quality: 4,
        satellites: Some(17),
        hdop: Some(0.62),
        altitude_m: Some(-3.25),
        geoid_separation_m: Some(22.1),
        dgps_age_s: Some(1.5),
        dgps_station: Some(23),
    };
    let first = bytes_of(|o| nmea::encode_gga(o, &gga, &nmea::NmeaFormat::PRECISE));
    let text = String::from_utf8(first.clone()).unwrap();
    assert!(
        text.starts_with(
            "$GNGGA,123519.25,3307.40740,S,15159.25926,E,4,17,0.62,-3.25,M,22.10,M,1.50,0023*"
        ),
        "{text}"
    );
    let [nmea::Sentence::Gga(back)] = frames(decode_all::<nmea::NmeaDecoder>(&first))[..] else {
        panic!()
    };
    assert!((back.latitude_deg.unwrap() - gga.latitude_deg.unwrap()).abs() < 1e-7);
    assert!((back.longitude_deg.unwrap() - gga.longitude_deg.unwrap()).abs() < 1e-7);
    let second = bytes_of(|o| nmea::encode_gga(o, &back, &nmea::NmeaFormat::PRECISE));
    assert_eq!(first, second);
    // Absurd decimals are clamped rather than overflowing.
    let wide = nmea::NmeaFormat {
        time_decimals: 40,
        minute_decimals: 255,
        ..nmea::NmeaFormat::PRECISE
    };
    let line = bytes_of(|o| nmea::encode_gga(o, &gga, &wide));
    assert!(
        String::from_utf8(line)
            .unwrap()
            .starts_with("$GNGGA,123519.250000000,3307.407402000,S,")
    );
}

#[test]
fn nmea_leniency_and_limits() {
    // Lower-case checksum, LF only, NMEA 2.3 mode fields.
    let mut line = nmea_line("GNVTG,054.7,T,,M,005.5,N,010.2,K,D");
    line.truncate(line.len() - 2);
    let n = line.len();
    line[n - 2..].make_ascii_lowercase();
    line.push(b'\n');
    let got = frames(decode_all::<nmea::NmeaDecoder>(&line));
    assert!(
        matches!(got.as_slice(), [nmea::Sentence::Vtg(v)] if v.mode == Some(b'D') && v.course_magnetic_deg.is_none()),
        "{got:?}"
    );
    let mut rmc = format!("{}\n", crate::vectors::NMEA_VECTORS[1]).into_bytes();
    let n = rmc.len();
    rmc[n - 3..n - 1].make_ascii_lowercase();
    assert!(rmc.ends_with(b"*6a\n"));
    assert!(matches!(
        frames(decode_all::<nmea::NmeaDecoder>(&rmc))[..],
        [nmea::Sentence::Rmc(_)]
    ));
    // An unparsed type is `Other`, checksum still verified.
    let gsv = nmea_line("GPGSV,3,1,11,03,03,111,00,04,15,270,00,06,01,010,00,13,06,292,00");
    let got = frames(decode_all::<nmea::NmeaDecoder>(&gsv));
    assert!(matches!(got.as_slice(), [nmea::Sentence::Other(a)] if a.as_str() == "GPGSV"));
    let mut bad = gsv.clone();
    bad[10] ^= 1;
    assert_eq!(
        decode_all::<nmea::NmeaDecoder>(&bad),
        vec![Decoded::Rejected(Reject::Checksum)]
    );
    // 90 characters (over NMEA's 82) accepted, 97 not.
    let long = |n: usize| {
        let body = format!("GPTXT,{}", "A".repeat(n - 6 - 6));
        nmea_line(&body)
    };
    assert_eq!(long(90).len(), 90);
    assert!(matches!(
        frames(decode_all::<nmea::NmeaDecoder>(&long(90)))[..],
        [nmea::Sentence::Other(_)]
    ));
    assert_eq!(long(96).len(), 96);
    assert!(matches!(
        frames(decode_all::<nmea::NmeaDecoder>(&long(96)))[..],
        [nmea::Sentence::Other(_)]
    ));
    assert_eq!(
        decode_all::<nmea::NmeaDecoder>(&long(97)),
        vec![Decoded::Rejected(Reject::Framing)]
    );
    // A sentence without a checksum is a framing error.
    assert_eq!(
        decode_all::<nmea::NmeaDecoder>(b"$GPGGA,123519,,,,,0,,,,,,,,\r\n"),
        vec![Decoded::Rejected(Reject::Framing)]
    );
    // A cut-off sentence followed by a whole one: the whole one is still found.
    let mut input = b"$GPGGA,1235".to_vec();
    input.extend_from_slice(&gsv);
    let got = decode_all::<nmea::NmeaDecoder>(&input);
    assert_eq!(got.len(), 2, "{got:?}");
    assert_eq!(got[0], Decoded::Rejected(Reject::Framing));
}

// ---------------------------------------------------------------------------------------
// Xsens

fn item(id: u16, data: &[u8]) -> Vec<u8> {
    let mut v = id.to_be_bytes().to_vec();
    v.push(data.len() as u8);
    v.extend_from_slice(data);
    v
}

fn f32s(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_be_bytes()).collect()
}

#[test]
fn xsens_mtdata2_checks() {
    use xsens::{MtData2, data_id};
    let ok = |p: &[u8]| MtData2::parse(p);
    assert_eq!(
        ok(&item(data_id::ACCELERATION, &f32s(&[0.0, f32::NAN, 9.8]))),
        Err(Reject::Range)
    );
    assert_eq!(
        ok(&item(
            data_id::RATE_OF_TURN,
            &f32s(&[f32::INFINITY, 0.0, 0.0])
        )),
        Err(Reject::Range)
    );
    assert_eq!(
        ok(&item(data_id::ACCELERATION, &f32s(&[0.0, 0.0, 5000.0]))),
        Err(Reject::Range)
    );
    assert_eq!(
        ok(&item(data_id::QUATERNION, &f32s(&[2.0, 0.0, 0.0, 0.0]))),
        Err(Reject::Range)
    );
    assert_eq!(
        ok(&item(data_id::EULER_ANGLES, &f32s(&[0.0, 100.0, 0.0]))),
        Err(Reject::Range)
    );
    assert_eq!(
        ok(&item(
            data_id::MAGNETIC_FIELD,
            &f32s(&[f32::NEG_INFINITY, 0.0, 0.0])
        )),
        Err(Reject::Range)
    );
    // Truncated item, wrong size, bad frame bits.
    let mut truncated = item(data_id::ACCELERATION, &f32s(&[0.0, 0.0, 9.8]));
    truncated.pop();
    assert_eq!(ok(&truncated), Err(Reject::Framing));
    assert_eq!(ok(&[0x10, 0x20]), Err(Reject::Framing));
    assert_eq!(
        ok(&item(data_id::PACKET_COUNTER, &[1, 2, 3])),
        Err(Reject::Framing)
    );
    assert_eq!(
        ok(&item(
            data_id::QUATERNION | 0xC,
            &f32s(&[1.0, 0.0, 0.0, 0.0])
        )),
        Err(Reject::Framing)
    );
    // Unknown ids and non-float formats are skipped by their size.
    let mut p = item(0x0810, &f32s(&[37.6]));
    p.extend(item(data_id::ACCELERATION | 0x1, &[0; 12]));
    p.extend(item(
        data_id::QUATERNION | 0x4,
        &f32s(&[0.0, 1.0, 0.0, 0.0]),
    ));
    p.extend(item(
        data_id::EULER_ANGLES | 0x8,
        &f32s(&[-179.0, 89.0, 359.0]),
    ));
    p.extend(item(0x7777, &[]));
    let d = ok(&p).unwrap();
    assert_eq!(d.acceleration_mps2, None);
    assert_eq!(d.quaternion.unwrap().frame, xsens::CoordFrame::Ned);
    assert_eq!(d.euler.unwrap().frame, xsens::CoordFrame::Nwu);
    assert!((d.euler.unwrap().roll_pitch_yaw_rad()[1] - 89f64.to_radians()).abs() < 1e-6);
    // Round trip through the encoder, all fields.
    let full = MtData2 {
        packet_counter: Some(65535),
        sample_time_fine: Some(123_456_789),
        quaternion: Some(xsens::Quaternion {
            wxyz: [0.5, 0.5, -0.5, 0.5],
            frame: xsens::CoordFrame::Ned,
        }),
        euler: Some(xsens::Euler {
            roll_pitch_yaw_deg: [1.5, -2.25, 270.0],
            frame: xsens::CoordFrame::Enu,
        }),
        acceleration_mps2: Some([0.1, -0.2, 9.81]),
        rate_of_turn_radps: Some([0.01, 0.02, -0.03]),
        magnetic_field_au: Some([0.3, 1.4, 0.6]),
        status_word: Some(3),
    };
    let msg = bytes_of(|o| xsens::encode_mtdata2(o, &full));
    let got = frames(decode_all::<xsens::XsensDecoder>(&msg));
    assert_eq!(got[0].mid(), xsens::mid::MT_DATA2);
    assert_eq!(MtData2::parse(got[0].payload()), Ok(full));
    assert!((full.sample_time_s().unwrap() - 12_345.678_9).abs() < 1e-9);
}

#[test]
fn xsens_extended_length_and_limits() {
    let payload: Vec<u8> = (0..2048u32).map(|i| (i * 7) as u8).collect();
    let msg = bytes_of(|o| xsens::encode_message(o, 0x36, &payload).unwrap());
    assert_eq!(&msg[..6], &[0xFA, 0xFF, 0x36, 0xFF, 0x08, 0x00]);
    let got = frames(decode_all::<xsens::XsensDecoder>(&msg));
    assert_eq!(got[0].payload(), &payload[..]);
    assert_eq!(
        xsens::encode_message(&mut Vec::new(), 0x36, &[0; 2049]),
        Err(EncodeError::TooLong)
    );
    // Short length 254 is sent without the extension, 255 with it.
    let m254 = bytes_of(|o| xsens::encode_message(o, 1, &[0; 254]).unwrap());
    let m255 = bytes_of(|o| xsens::encode_message(o, 1, &[0; 255]).unwrap());
    assert_eq!((m254[3], m254.len()), (254, 4 + 254 + 1));
    assert_eq!((m255[3], m255.len()), (0xFF, 6 + 255 + 1));
}

// ---------------------------------------------------------------------------------------
// PD0

#[test]
fn pd0_encoder_layout_and_round_trip() {
    let spec = pd0_spec(0x01_0203, 98, 6);
    let e = bytes_of(|o| pd0::encode_ensemble(o, &spec));
    assert_eq!(e.len(), 223);
    assert_eq!(u16::from_le_bytes([e[2], e[3]]), 221);
    assert_eq!(e[5], 3);
    let offsets: Vec<usize> = (0..3)
        .map(|k| usize::from(u16::from_le_bytes([e[6 + 2 * k], e[7 + 2 * k]])))
        .collect();
    assert_eq!(offsets, [12, 71, 136]);
    // Fixed leader EX byte: ship coordinates (bits 4-3 = 10) plus tilts, 3-beam, bin mapping.
    assert_eq!(e[12 + 25], 0b1_0111);
    // Bottom track at its documented offsets: beam 4 range 700.01 m = 70001 cm = 0x01_1171.
    let bt = &e[136..];
    assert_eq!(u16::from_le_bytes([bt[0], bt[1]]), 0x0600);
    assert_eq!(u16::from_le_bytes([bt[16], bt[17]]), 1234);
    assert_eq!(u16::from_le_bytes([bt[22], bt[23]]), 0x1171);
    assert_eq!(bt[77 + 3], 0x01);
    assert_eq!(i16::from_le_bytes([bt[24], bt[25]]), -512);
    assert_eq!(i16::from_le_bytes([bt[30], bt[31]]), -32768);
    assert_eq!(&bt[32..36], &[120, 121, 0, 119]);
    assert_eq!(&bt[40..44], &[100, 99, 98, 100]);
    // Variable leader: ensemble number with its roll-over byte.
    let vl = &e[71..136];
    assert_eq!((u16::from_le_bytes([vl[2], vl[3]]), vl[11]), (0x0203, 0x01));

    let got = frames(decode_all::<pd0::Pd0Decoder>(&e));
    assert_eq!(
        got,
        vec![pd0::Ensemble {
            ensemble_number: Some(0x01_0203),
            time: Some(spec.time),
            coordinates: Some(pd0::Coordinates::Ship),
            beams: Some(4),
            bottom_track: Some(pd0::BottomTrack {
                percent_good: [100, 99, 98, 100],
                ..spec.bottom_track
            }),
            data_types: 3,
        }]
    );
    assert!((spec.time.seconds_of_day() - (9.0 * 3600.0 + 30.0 * 60.0 + 5.25)).abs() < 1e-9);
}

#[test]
fn pd0_bad_offsets_and_short_blocks_are_framing() {
    let mut e = bytes_of(|o| pd0::encode_ensemble(o, &pd0_spec(1, 100, 6)));
    let fix = |e: &mut Vec<u8>| {
        let n = e.len() - 2;
        let cs = checksum::sum16(&e[..n]).to_le_bytes();
        e[n..].copy_from_slice(&cs);
    };
    // Bottom-track offset pointing past the end.
    e[10] = 0xF0;
    fix(&mut e);
    assert_eq!(
        decode_all::<pd0::Pd0Decoder>(&e),
        vec![Decoded::Rejected(Reject::Framing)]
    );
    // Bottom track too short: offset moved so that fewer than 81 bytes remain.
    e[10] = 160;
    e[160] = 0x00;
    e[161] = 0x06;
    fix(&mut e);
    assert_eq!(
        decode_all::<pd0::Pd0Decoder>(&e),
        vec![Decoded::Rejected(Reject::Framing)]
    );
}

// ---------------------------------------------------------------------------------------
// A50

#[test]
fn a50_velocity_report_round_trip_and_others() {
    let r = crate::protocols::a50_velocity(-1.25);
    let line = bytes_of(|o| a50::encode_velocity_report(o, &r));
    let text = String::from_utf8(line.clone()).unwrap();
    assert!(
        text.starts_with("wrz,-1.250,-0.400,0.002,y,1.30,0.002,1e-7;0e0;1.4e-6;"),
        "{text}"
    );
    assert_eq!(
        frames(decode_all::<a50::A50Decoder>(&line)),
        vec![a50::Report::Velocity(r)]
    );
    // Later protocol versions may add fields: ignored.
    let extra = a50_line(
        "wrz,0.120,-0.400,2.000,y,1.30,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1,b",
    );
    assert!(matches!(
        frames(decode_all::<a50::A50Decoder>(&extra))[..],
        [a50::Report::Velocity(_)]
    ));
    // Acks and others, lines ending in CR only.
    let mut input = a50_line("wra");
    input.pop();
    input.extend(a50_line("wrn"));
    let got = frames(decode_all::<a50::A50Decoder>(&input));
    assert_eq!(
        got,
        vec![
            a50::Report::Other {
                direction: b'r',
                command: b'a'
            },
            a50::Report::Other {
                direction: b'r',
                command: b'n'
            },
        ]
    );
    // Wrong covariance count, bad valid flag.
    let eight = a50_line("wrz,0.1,0.2,0.3,y,1.30,1.855,0;0;0;0;0;0;0;0,7,14,123.00,0");
    assert_eq!(
        decode_all::<a50::A50Decoder>(&eight),
        vec![Decoded::Rejected(Reject::Framing)]
    );
    let valid = a50_line("wrz,0.1,0.2,0.3,x,1.30,1.855,0;0;0;0;0;0;0;0;0,7,14,123.00,0");
    assert_eq!(
        decode_all::<a50::A50Decoder>(&valid),
        vec![Decoded::Rejected(Reject::Framing)]
    );
}

// ---------------------------------------------------------------------------------------
// Keller

#[test]
fn keller_channels_and_replies() {
    use keller::*;
    let reply = |v: f32| bytes_of(|o| encode_channel_reply(o, 1, v, 0x40));
    let mut d = ReplyDecoder::new();
    assert_eq!(d.expected_channel(), P1);
    d.expect_channel(TOB1);
    let mut out = Vec::new();
    d.feed(&reply(21.5), |r| out.push(r));
    d.feed(&reply(200.0), |r| out.push(r));
    d.expect_channel(CH0);
    d.feed(&reply(5000.0), |r| out.push(r));
    d.feed(&reply(f32::NAN), |r| out.push(r));
    let tob1 = ChannelValue {
        channel: TOB1,
        value: 21.5,
        status: 0x40,
    };
    assert_eq!(
        out,
        vec![
            Decoded::Frame(Reply {
                address: 1,
                body: ReplyBody::ChannelValue(tob1)
            }),
            Decoded::Rejected(Reject::Range),
            Decoded::Frame(Reply {
                address: 1,
                body: ReplyBody::ChannelValue(ChannelValue {
                    channel: CH0,
                    value: 5000.0,
                    status: 0x40
                })
            }),
            Decoded::Rejected(Reject::Range),
        ]
    );
    assert_eq!(tob1.temperature_degc(), Some(21.5));
    assert_eq!(tob1.pressure_pa(), None);
    // Boundaries of the pressure check.
    for (v, ok) in [
        (-1.0, true),
        (1000.0, true),
        (-1.001, false),
        (1000.1, false),
    ] {
        let got = decode_all::<ReplyDecoder>(&reply(v));
        assert_eq!(matches!(got[..], [Decoded::Frame(_)]), ok, "{v}");
    }
    // Exception and identification replies.
    let exc = bytes_of(|o| encode_exception_reply(o, 7, FN_READ_CHANNEL, EXC_NOT_INITIALISED));
    assert_eq!(exc[1], 0x80 | 73);
    assert_eq!(
        frames(decode_all::<ReplyDecoder>(&exc)),
        vec![Reply {
            address: 7,
            body: ReplyBody::Exception {
                function: 73,
                code: 32
            }
        }]
    );
    // Requests, with an echo of garbage before them.
    let mut input = vec![0x00, 0xFF, 0x13];
    encode_request(
        &mut input,
        &Request::ReadChannel {
            address: 250,
            channel: P1,
        },
    );
    encode_request(&mut input, &Request::Initialise { address: 0 });
    assert_eq!(
        frames(decode_all::<RequestDecoder>(&input)),
        vec![
            Request::ReadChannel {
                address: 250,
                channel: P1
            },
            Request::Initialise { address: 0 }
        ]
    );
}

// ---------------------------------------------------------------------------------------
// Ping360

#[test]
fn ping360_helpers() {
    use ping360::*;
    assert!((sample_range_m(100, 80, DEFAULT_SPEED_OF_SOUND_MPS) - 0.15).abs() < 1e-12);
    assert!((gradians_to_rad(100.0) - core::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert_eq!(rad_to_gradians(core::f64::consts::PI), 200);
    assert_eq!(rad_to_gradians(-core::f64::consts::FRAC_PI_2), 300);
    assert_eq!(rad_to_gradians(core::f64::consts::TAU - 1e-9), 0);
    assert_eq!(rad_to_gradians(f64::NAN), 0);
    for g in 0..400u16 {
        assert_eq!(rad_to_gradians(gradians_to_rad(f64::from(g))), g);
    }
    let s = crate::protocols::ping_settings(0, 1);
    assert!((s.sample_period_s() - 2e-6).abs() < 1e-15);
    assert!((s.sample_range_m(1199, 1500.0) - 1199.0 * 2e-6 * 750.0).abs() < 1e-9);
}

#[test]
fn ping360_messages_round_trip_and_length_checks() {
    use ping360::*;
    let samples: Vec<u8> = (0..1200u32).map(|i| (i % 251) as u8).collect();
    let p = Packet {
        src: 2,
        dst: 0,
        message: Message::AutoDeviceData {
            settings: crate::protocols::ping_settings(17, 2),
            sector: Sector {
                start_angle_grad: 350,
                stop_angle_grad: 50,
                num_steps: 1,
                delay_ms: 0,
            },
            samples: Samples::new(&samples).unwrap(),
        },
    };
    let bytes = bytes_of(|o| encode(o, &p).unwrap());
    assert_eq!(bytes.len(), 8 + 20 + 1200 + 2);
    assert_eq!(frames(decode_all::<PingDecoder>(&bytes)), vec![p]);
    let nack = Packet {
        src: 1,
        dst: 0,
        message: Message::Nack {
            nacked_id: 2601,
            text: Text::new(b"bad angle").unwrap(),
        },
    };
    let bytes = bytes_of(|o| encode(o, &nack).unwrap());
    assert_eq!(frames(decode_all::<PingDecoder>(&bytes)), vec![nack]);
    // An id we do not parse is `Other`; a known id with a wrong length is Framing.
    let other = bytes_of(|o| encode_raw(o, 1300, 1, 0, &[1, 2, 3]).unwrap());
    assert_eq!(
        frames(decode_all::<PingDecoder>(&other)),
        vec![Packet {
            src: 1,
            dst: 0,
            message: Message::Other {
                id: 1300,
                payload_len: 3
            }
        }]
    );
    let short = bytes_of(|o| encode_raw(o, id::TRANSDUCER, 0, 1, &[1, 1, 0]).unwrap());
    assert_eq!(
        decode_all::<PingDecoder>(&short),
        vec![Decoded::Rejected(Reject::Framing)]
    );
    let long = bytes_of(|o| encode_raw(o, id::GENERAL_REQUEST, 0, 1, &[1, 1, 0]).unwrap());
    assert_eq!(
        decode_all::<PingDecoder>(&long),
        vec![Decoded::Rejected(Reject::Framing)]
    );
    // device_data whose sample count field exceeds the payload.
    let mut bad = vec![1, 1, 0, 0, 32, 0, 80, 0, 0xE4, 0x02, 10, 0];
    bad.extend_from_slice(&[10, 0, 1, 2, 3]);
    let bad = bytes_of(|o| encode_raw(o, id::DEVICE_DATA, 0, 1, &bad).unwrap());
    assert_eq!(
        decode_all::<PingDecoder>(&bad),
        vec![Decoded::Rejected(Reject::Framing)]
    );
    assert_eq!(
        encode(
            &mut Vec::new(),
            &Packet {
                src: 0,
                dst: 0,
                message: Message::Other {
                    id: 9,
                    payload_len: 0
                }
            }
        ),
        Err(EncodeError::Unrepresentable)
    );
    let motor_off = bytes_of(|o| {
        encode(
            o,
            &Packet {
                src: 0,
                dst: 1,
                message: Message::MotorOff,
            },
        )
        .unwrap()
    });
    assert_eq!(&motor_off[..8], &[b'B', b'R', 0, 0, 0x57, 0x0B, 0, 1]);
}

// ---------------------------------------------------------------------------------------
// Dynamixel

#[test]
fn dynamixel_conversions() {
    use dynamixel::*;
    assert_eq!(position_to_rad(512), 0.0);
    assert_eq!(rad_to_position(0.0), 512);
    assert!((position_to_rad(1023).to_degrees() - 511.0 * 300.0 / 1023.0).abs() < 1e-9);
    assert!((position_to_rad(0).to_degrees() + 512.0 * 300.0 / 1023.0).abs() < 1e-9);
    for p in 0..=1023 {
        assert_eq!(rad_to_position(position_to_rad(p)), p);
    }
    assert_eq!(rad_to_position(10.0), 1023);
    assert_eq!(rad_to_position(-10.0), 0);
    assert_eq!(rad_to_position(f64::NAN), 512);
    // ±30° of rudder is ±102 units about the centre.
    assert_eq!(rad_to_position(30f64.to_radians()), 512 + 102);
    assert_eq!(signed_10bit(0x0123), 0x123);
    assert_eq!(signed_10bit(0x0400 | 0x0123), -0x123);
}

#[test]
fn dynamixel_instructions_round_trip() {
    use dynamixel::*;
    let entries = [1, 0x00, 0x02, 2, 0xFF, 0x03];
    let sync = InstructionPacket {
        id: BROADCAST_ID,
        instruction: Instruction::SyncWrite {
            address: GOAL_POSITION,
            data_len: 2,
            entries: Params::new(&entries).unwrap(),
        },
    };
    let bytes = bytes_of(|o| encode_instruction(o, &sync).unwrap());
    assert_eq!(bytes[3], 2 + 2 + 6);
    let got = frames(decode_all::<InstructionDecoder>(&bytes));
    assert_eq!(got, vec![sync]);
    let e: Vec<(u8, Vec<u8>)> = got[0]
        .instruction
        .sync_entries()
        .map(|(id, d)| (id, d.to_vec()))
        .collect();
    assert_eq!(e, vec![(1, vec![0x00, 0x02]), (2, vec![0xFF, 0x03])]);
    // Goal position written with torque enable in one write: both checked.
    let w = InstructionPacket {
        id: 1,
        instruction: Instruction::Write {
            address: TORQUE_ENABLE,
            data: Params::new(&[1, 0, 0, 0, 0, 0, 0xFF, 0x03]).unwrap(),
        },
    };
    let bytes = bytes_of(|o| encode_instruction(o, &w).unwrap());
    assert_eq!(frames(decode_all::<InstructionDecoder>(&bytes)), vec![w]);
    // A malformed sync write (entries not a multiple of data_len + 1) is Framing.
    let bad = InstructionPacket {
        id: BROADCAST_ID,
        instruction: Instruction::SyncWrite {
            address: GOAL_POSITION,
            data_len: 2,
            entries: Params::new(&[1, 0]).unwrap(),
        },
    };
    let bytes = bytes_of(|o| encode_instruction(o, &bad).unwrap());
    assert_eq!(
        decode_all::<InstructionDecoder>(&bytes),
        vec![Decoded::Rejected(Reject::Framing)]
    );
    // FF FF FF resynchronises; a status with 6 bytes of present position/speed/load.
    let mut input = vec![0xFF];
    let st = StatusPacket {
        id: 1,
        error: 0,
        params: Params::new(&[0x00, 0x02, 0x10, 0x04, 0x20, 0x00]).unwrap(),
    };
    encode_status(&mut input, &st).unwrap();
    let got = frames(decode_all::<StatusDecoder>(&input));
    assert_eq!(got, vec![st]);
    assert_eq!(got[0].u16_at(0), Some(512));
    assert_eq!(got[0].u16_at(2).map(signed_10bit), Some(-16));
    assert_eq!(got[0].u16_at(6), None);
    assert_eq!(encode_status(&mut Vec::new(), &st), Ok(()));
}

// ---------------------------------------------------------------------------------------
// auvbus

#[test]
fn auvbus_round_trips_and_layout_errors() {
    use auvbus::*;
    let messages = [
        Message::ThrusterCommand(ThrusterCommand {
            thrust_n: -100.0,
            seq: 65535,
        }),
        Message::ThrusterStatus(ThrusterStatus {
            thrust_n: 99.5,
            rpm: -2500.0,
            current_a: 12.0,
            faults: thruster_fault::OVERTEMPERATURE | thruster_fault::COMMAND_TIMEOUT,
            seq: 1,
        }),
        Message::ShifterCommand(ShifterCommand {
            mode: ShifterMode::Home,
            force_n: 0.0,
            seq: 2,
        }),
        Message::ShifterStatus(ShifterStatus {
            position_m: 0.2,
            velocity_mps: -1.0,
            current_a: -20.0,
            flags: shifter_flag::LIMIT_FORWARD | shifter_flag::HOMED,
            seq: 3,
        }),
        Message::HullCommand(HullCommand {
            actions: hull_action::RELEASE_DROP_WEIGHT,
            seq: 4,
        }),
        Message::HullStatus(HullStatus {
            leaks: 0b101,
            flags: hull_flag::RX_ERROR,
            internal_pressure_kpa: 400.0,
            internal_temperature_c: -20.0,
            battery_voltage_v: 0.0,
            battery_current_a: -100.0,
            seq: 5,
        }),
    ];
    let mut input = Vec::new();
    for m in &messages {
        encode(&mut input, m);
    }
    assert_eq!(
        frames(decode_all::<AuvbusDecoder>(&input)),
        messages.to_vec()
    );
    // A reserved action bit, a pressure below vacuum, a voltage past the limit: range errors.
    let reserved = bytes_of(|o| encode_raw(o, id::HULL_COMMAND, &[0x02, 0, 0]).unwrap());
    let status = |pressure: f32, voltage: f32| {
        let mut p = vec![0u8, 0];
        for v in [pressure, 25.0, voltage, 1.0] {
            p.extend_from_slice(&v.to_le_bytes());
        }
        p.extend_from_slice(&[0, 0]);
        bytes_of(|o| encode_raw(o, id::HULL_STATUS, &p).unwrap())
    };
    for bad in [reserved, status(-1.0, 14.0), status(100.0, 60.5)] {
        assert_eq!(
            decode_all::<AuvbusDecoder>(&bad),
            vec![Decoded::Rejected(Reject::Range)]
        );
    }
    let unknown = bytes_of(|o| encode_raw(o, 0x7E, &[1, 2]).unwrap());
    assert_eq!(
        decode_all::<AuvbusDecoder>(&unknown),
        vec![Decoded::Rejected(Reject::Framing)]
    );
    let short = bytes_of(|o| encode_raw(o, id::THRUSTER_COMMAND, &[0, 0, 0, 0, 1]).unwrap());
    assert_eq!(
        decode_all::<AuvbusDecoder>(&short),
        vec![Decoded::Rejected(Reject::Framing)]
    );
    assert_eq!(
        encode_raw(&mut Vec::new(), 1, &[0; 65]),
        Err(EncodeError::TooLong)
    );
    assert!(encode_raw(&mut Vec::new(), 1, &[0; 64]).is_ok());
    // The CRC covers LEN, ID and payload and is sent low byte first.
    let f = &input[..12];
    let crc = checksum::crc16_ccitt_false(&f[2..10]);
    assert_eq!(&f[10..], &crc.to_le_bytes());
}

#[test]
fn dynamixel_length_plus_one_collision_is_a_protocol_property() {
    use dynamixel::*;
    // Documented weakness of protocol 1.0: length + 1 makes the old checksum a parameter and
    // requires a checksum of 0xFF, the next packet's first byte.
    let mut write = bytes_of(|o| encode_goal_position(o, 1, 700));
    write[3] += 1;
    let ping = bytes_of(|o| {
        encode_instruction(
            o,
            &InstructionPacket {
                id: 1,
                instruction: Instruction::Ping,
            },
        )
        .unwrap()
    });
    let mut input = write.clone();
    input.extend_from_slice(&ping);
    let got = frames(decode_all::<InstructionDecoder>(&input));
    assert!(
        matches!(got.as_slice(), [InstructionPacket { instruction: Instruction::Write { data, .. }, .. }] if data.as_slice().len() == 3),
        "{got:?}"
    );
    // Status packets: without an expectation the same happens; with one it is rejected and
    // the next packet still decodes.
    let st = |p: &[u8]| {
        bytes_of(|o| {
            encode_status(
                o,
                &StatusPacket {
                    id: 1,
                    error: 0,
                    params: Params::new(p).unwrap(),
                },
            )
            .unwrap()
        })
    };
    let mut corrupted = st(&[0x00, 0x02]);
    corrupted[3] += 1;
    let good = st(&[0x10, 0x02]);
    let mut input = corrupted;
    input.extend_from_slice(&good);
    assert_eq!(frames(decode_all::<StatusDecoder>(&input)).len(), 1);
    let mut d = StatusDecoder::new();
    d.expect_params(Some(2));
    let mut out = Vec::new();
    d.feed(&input, |r| out.push(r));
    while let Some(r) = d.flush() {
        out.push(r);
    }
    let frames_only = frames(out.clone());
    assert_eq!(frames_only.len(), 1, "{out:?}");
    assert_eq!(frames_only[0].params.as_slice(), &[0x10, 0x02]);
    assert_eq!(out[0], Decoded::Rejected(Reject::Framing));
}
