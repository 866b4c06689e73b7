//! Every check vector of `shared/reference/wire-protocols.md`, plus public samples found while
//! verifying it (each named with its source).

use crate::common::{decode_all, frames};
use auv_wire::*;

/// Bytes from whitespace-separated hex.
pub fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

fn approx(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

// ---------------------------------------------------------------------------------------
// Checksums

#[test]
fn crc_check_values() {
    assert_eq!(checksum::crc8(b"123456789"), 0xF4);
    assert_eq!(checksum::crc16_modbus(b"123456789"), 0x4B37);
    assert_eq!(checksum::crc16_ccitt_false(b"123456789"), 0x29B1);
}

// ---------------------------------------------------------------------------------------
// NMEA

pub const NMEA_VECTORS: [&str; 3] = [
    "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47",
    "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A",
    "$GPVTG,054.7,T,034.4,M,005.5,N,010.2,K*48",
];

fn nmea_vector_frames() -> (nmea::Gga, nmea::Rmc, nmea::Vtg) {
    let lat = 48.0 + 7.038 / 60.0;
    let lon = 11.0 + 31.0 / 60.0;
    let time = 12.0 * 3600.0 + 35.0 * 60.0 + 19.0;
    (
        nmea::Gga {
            talker: nmea::Talker::GP,
            time_s: Some(time),
            latitude_deg: Some(lat),
            longitude_deg: Some(lon),
            fix_quality: 1,
            satellites: Some(8),
            hdop: Some(0.9),
            altitude_m: Some(545.4),
            geoid_separation_m: Some(46.9),
            dgps_age_s: None,
            dgps_station: None,
        },
        nmea::Rmc {
            talker: nmea::Talker::GP,
            time_s: Some(time),
            valid: true,
            latitude_deg: Some(lat),
            longitude_deg: Some(lon),
            speed_knots: Some(22.4),
            course_true_deg: Some(84.4),
            date: Some(nmea::NmeaDate {
                day: 23,
                month: 3,
                year_yy: 94,
            }),
            magnetic_variation_deg: Some(-3.1),
            mode: None,
            nav_status: None,
        },
        nmea::Vtg {
            talker: nmea::Talker::GP,
            course_true_deg: Some(54.7),
            course_magnetic_deg: Some(34.4),
            speed_knots: Some(5.5),
            speed_kmh: Some(10.2),
            mode: None,
        },
    )
}

#[test]
fn nmea_encoders_reproduce_the_check_vectors() {
    let (gga, rmc, vtg) = nmea_vector_frames();
    let f = nmea::NmeaFormat::REFERENCE;
    let mut out = Vec::new();
    nmea::encode_gga(&mut out, &gga, &f);
    assert_eq!(
        String::from_utf8(out.clone()).unwrap(),
        format!("{}\r\n", NMEA_VECTORS[0])
    );
    out.clear();
    nmea::encode_rmc(&mut out, &rmc, &f);
    assert_eq!(
        String::from_utf8(out.clone()).unwrap(),
        format!("{}\r\n", NMEA_VECTORS[1])
    );
    out.clear();
    nmea::encode_vtg(&mut out, &vtg, &f);
    assert_eq!(
        String::from_utf8(out).unwrap(),
        format!("{}\r\n", NMEA_VECTORS[2])
    );
}

#[test]
fn nmea_decoders_yield_the_check_vector_values() {
    let (gga, rmc, vtg) = nmea_vector_frames();
    let input: String = NMEA_VECTORS.iter().map(|s| format!("{s}\r\n")).collect();
    let got = frames(decode_all::<nmea::NmeaDecoder>(input.as_bytes()));
    let [
        nmea::Sentence::Gga(g),
        nmea::Sentence::Rmc(r),
        nmea::Sentence::Vtg(v),
    ] = got.as_slice()
    else {
        panic!("{got:?}")
    };
    assert!(approx(
        g.latitude_deg.unwrap(),
        gga.latitude_deg.unwrap(),
        1e-12
    ));
    assert!(approx(
        g.longitude_deg.unwrap(),
        gga.longitude_deg.unwrap(),
        1e-12
    ));
    assert!(approx(g.latitude_deg.unwrap(), 48.1173, 1e-12));
    assert_eq!(g.time_s, Some(45319.0));
    assert_eq!(
        (g.fix_quality, g.satellites, g.hdop),
        (1, Some(8), Some(0.9))
    );
    assert_eq!(
        (g.altitude_m, g.geoid_separation_m),
        (Some(545.4), Some(46.9))
    );
    assert_eq!((g.dgps_age_s, g.dgps_station), (None, None));
    assert!(r.valid);
    assert_eq!(r.speed_knots, Some(22.4));
    assert!(approx(
        r.speed_mps().unwrap(),
        22.4 * 1852.0 / 3600.0,
        1e-12
    ));
    assert_eq!(r.course_true_deg, Some(84.4));
    assert_eq!(r.date, rmc.date);
    assert_eq!(r.magnetic_variation_deg, Some(-3.1));
    assert_eq!(*v, vtg);
    assert!(approx(v.speed_mps().unwrap(), 5.5 * 1852.0 / 3600.0, 1e-12));
}

#[test]
fn nmea_accepts_other_talkers_and_a_bad_checksum_is_rejected() {
    let gn = NMEA_VECTORS[0].replace("$GP", "$GN");
    // Fix the checksum: GP → GN changes one byte by 'P' ^ 'N'.
    let cs = 0x47 ^ b'P' ^ b'N';
    let gn = format!("{}{cs:02X}\r\n", &gn[..gn.len() - 2]);
    let got = decode_all::<nmea::NmeaDecoder>(gn.as_bytes());
    assert!(
        matches!(got.as_slice(), [Decoded::Frame(nmea::Sentence::Gga(g))] if g.talker == nmea::Talker::GN)
    );
    let bad = NMEA_VECTORS[0].replace("*47", "*46");
    assert_eq!(
        decode_all::<nmea::NmeaDecoder>(format!("{bad}\r\n").as_bytes()),
        vec![Decoded::Rejected(Reject::Checksum)]
    );
}

// ---------------------------------------------------------------------------------------
// Xsens

/// "Packet Example 6" of a public MTi-300 capture (MT Manager decode: PacketCounter 18050,
/// SampleTimeFine 29686846, Quaternion|Float|ENU (0.94455600, -0.32308814, 0.01374718,
/// -0.05691256), StatusWord 0x00400003): the MTData2 payload.
pub const XSENS_GOLDEN_6: &str = "10 20 02 46 82 10 60 04 01 C4 FC 3E 20 10 10 3F 71 CE 6C BE A5 6B CF 3C 61 3B D8 BD 69 1D 25 E0 20 04 00 40 00 03";

/// "Packet Example 1" of the same capture: also DeltaV (0x4010), FreeAcceleration (0x4030),
/// DeltaQ (0x8030) and BaroPressure (0x3010), which this crate skips.
const XSENS_GOLDEN_1: &str = "10 20 02 A6 55 10 60 04 00 57 47 2E 20 10 10 3F 7F 7D C4 BC 10 10 7D 3B A1 57 70 BD 7E C6 56 40 20 0C BD A2 1A F8 BE 2A 8E 96 41 1D 27 A2 40 10 0C B9 4F C8 00 B9 DA 24 00 3C C9 28 80 40 30 0C 3C 02 C8 9C 3C 35 F6 C8 3C DB 0C 00 80 20 0C BB B1 7D 81 BB 96 32 00 3C 01 E8 41 80 30 10 3F 80 00 00 B6 E3 30 01 B6 C0 40 00 37 26 48 00 C0 20 0C BE 99 9C 24 3F B6 1B 56 3F 16 6A EB 30 10 04 00 01 86 DE E0 20 04 00 40 00 03";

/// SetOutputConfiguration (MID 0xC0) written to the same device, checksum 0x99.
const XSENS_SET_OUTPUT: &str = "FA FF C0 30 10 20 FF FF 10 60 FF FF 20 10 01 90 40 20 01 90 40 10 01 90 40 30 01 90 80 20 01 90 80 30 01 90 C0 20 00 64 08 10 00 0A 30 10 00 32 E0 20 FF FF 99";

/// The device's OutputConfiguration ack (MID 0xC1), checksum 0x9C.
const XSENS_OUTPUT_ACK: &str = "FA FF C1 08 10 20 FF FF 10 60 FF FF 9C";

#[test]
fn xsens_go_to_config_and_measurement_vectors() {
    let mut out = Vec::new();
    xsens::encode_go_to_config(&mut out);
    assert_eq!(out, [0xFA, 0xFF, 0x30, 0x00, 0xD1]);
    out.clear();
    xsens::encode_go_to_measurement(&mut out);
    assert_eq!(out, [0xFA, 0xFF, 0x10, 0x00, 0xF1]);
    out.clear();
    xsens::encode_ack(&mut out, xsens::mid::GO_TO_CONFIG, &[]).unwrap();
    assert_eq!(out, [0xFA, 0xFF, 0x31, 0x00, 0xD0]);
    let got = frames(decode_all::<xsens::XsensDecoder>(&[
        0xFA, 0xFF, 0x30, 0x00, 0xD1, 0xFA, 0xFF, 0x10, 0x00, 0xF1,
    ]));
    let mids: Vec<u8> = got.iter().map(|m| m.mid()).collect();
    assert_eq!(
        mids,
        [xsens::mid::GO_TO_CONFIG, xsens::mid::GO_TO_MEASUREMENT]
    );
    assert!(got.iter().all(|m| m.payload().is_empty()));
}

#[test]
fn xsens_output_configuration_round_trips_the_public_capture() {
    let set = hex(XSENS_SET_OUTPUT);
    let got = frames(decode_all::<xsens::XsensDecoder>(&set));
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].mid(), xsens::mid::SET_OUTPUT_CONFIGURATION);
    let config = xsens::OutputConfiguration::parse(got[0].payload()).unwrap();
    assert_eq!(config.entries().len(), 12);
    assert_eq!(
        config.entries()[0],
        xsens::OutputEntry {
            data_id: 0x1020,
            frequency_hz: 0xFFFF
        }
    );
    assert_eq!(
        config.entries()[2],
        xsens::OutputEntry {
            data_id: 0x2010,
            frequency_hz: 400
        }
    );
    let mut out = Vec::new();
    xsens::encode_set_output_configuration(&mut out, config.entries()).unwrap();
    assert_eq!(out, set);

    let ack = hex(XSENS_OUTPUT_ACK);
    let got = frames(decode_all::<xsens::XsensDecoder>(&ack));
    assert_eq!(got[0].mid(), xsens::mid::OUTPUT_CONFIGURATION);
    let applied = xsens::OutputConfiguration::parse(got[0].payload()).unwrap();
    let mut payload = Vec::new();
    applied.encode_payload(&mut payload);
    out.clear();
    xsens::encode_ack(&mut out, xsens::mid::SET_OUTPUT_CONFIGURATION, &payload).unwrap();
    assert_eq!(out, ack);
}

#[test]
fn xsens_mtdata2_golden_packets_parse_to_the_decoded_values() {
    let d = xsens::MtData2::parse(&hex(XSENS_GOLDEN_6)).unwrap();
    assert_eq!(d.packet_counter, Some(18050));
    assert_eq!(d.sample_time_fine, Some(29_686_846));
    let q = d.quaternion.unwrap();
    assert_eq!(q.frame, xsens::CoordFrame::Enu);
    for (a, b) in q
        .wxyz
        .iter()
        .zip([0.944_556_f32, -0.323_088_14, 0.013_747_18, -0.056_912_56])
    {
        assert!((a - b).abs() < 1e-7, "{:?}", q.wxyz);
    }
    assert_eq!(d.status_word, Some(0x0040_0003));
    assert_eq!(
        (
            d.euler,
            d.acceleration_mps2,
            d.rate_of_turn_radps,
            d.magnetic_field_au
        ),
        (None, None, None, None)
    );
    // The encoder writes the same items in the same order.
    let mut out = Vec::new();
    d.encode_payload(&mut out);
    assert_eq!(out, hex(XSENS_GOLDEN_6));

    let d = xsens::MtData2::parse(&hex(XSENS_GOLDEN_1)).unwrap();
    assert_eq!(d.packet_counter, Some(42581));
    assert_eq!(d.sample_time_fine, Some(5_719_854));
    let close = |v: [f32; 3], w: [f32; 3]| v.iter().zip(w).all(|(a, b)| (a - b).abs() < 1e-6);
    assert!(close(
        d.acceleration_mps2.unwrap(),
        [-0.079_153, -0.166_559_55, 9.822_176]
    ));
    assert!(close(
        d.rate_of_turn_radps.unwrap(),
        [-0.005_416_57, -0.004_583_6, 0.007_928_91]
    ));
    assert!(close(
        d.magnetic_field_au.unwrap(),
        [-0.300_019_38, 1.422_709_2, 0.587_568_94]
    ));
    assert_eq!(d.status_word, Some(0x0040_0003));
}

// ---------------------------------------------------------------------------------------
// PD0

/// `SAMPLE_RAW_DATA1` of ooici `marine-integrations`
/// (`mi/instrument/teledyne/workhorse_monitor_150_khz/test/test_data.py`): a WorkHorse
/// ensemble of 754 bytes, byte count 752, 6 data types, offsets [18, 77, 142, 384, 506, 628],
/// checksum 0x6E4F; no bottom track.
const OOICI_ENSEMBLE: [&str; 24] = [
    "7f 7f f0 02 00 06 12 00 4d 00 8e 00 80 01 fa 01 74 02 00 00 32 28 c9 41 00 0d 04 1e 0a 00 20 03",
    "00 00 01 ff 09 00 0f 27 00 00 00 1f 00 00 00 00 7d 3d 71 03 61 03 05 06 32 00 62 00 28 00 00 06",
    "fe d0 fc 09 01 00 f0 00 a1 48 00 00 14 80 00 01 00 0d 05 16 12 0c 35 5c 00 00 00 00 06 09 00 a7",
    "14 c5 ee 93 ee 28 00 24 09 00 00 00 00 00 00 41 4a 53 4a 4a 52 82 9f 80 81 00 88 a3 be 28 02 00",
    "00 9c 06 00 00 00 14 0d 05 16 12 0c 35 5c 00 01 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80",
    "00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80",
    "00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80",
    "00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80",
    "00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80",
    "00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80",
    "00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80",
    "00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80 00 80",
    "00 02 2e 5a 38 4d 10 0b 0b 0e 0c 0d 0b 0e 0d 0e 0d 0c 0c 0a 0b 0d 0c 0c 0c 0d 0d 0d 0d 0b 0d 0c",
    "0e 0d 0c 0c 0b 0d 11 0a 12 0a 0c 0f 0c 0c 0e 0e 0d 0c 0b 00 00 0d 0d 00 00 0e 0d 00 00 0a 0e 00",
    "00 0b 0c 00 00 0d 0e 00 00 0b 0e 00 00 0f 0c 00 00 0e 0f 00 00 0b 0e 00 00 0c 0b 00 00 0e 0b 00",
    "00 09 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 03 16 17 22 16",
    "0b 09 0d 0b 0b 08 0c 0a 0b 09 0c 0a 0b 09 0c 0a 0b 08 0c 0a 0b 09 0c 0a 0b 09 0c 0a 0b 09 0d 0a",
    "0b 09 0c 0a 0b 09 0c 0a 0b 09 0c 0a 0b 09 0c 0a 0b 09 0c 0a 0b 08 0c 0a 0b 09 0c 0a 0b 09 0c 0a",
    "0b 09 0c 0a 0b 09 0c 0a 0b 09 0c 0a 0b 09 0c 0a 0b 08 0c 0a 0b 09 0c 0a 0b 09 0c 0a 0b 08 0c 0a",
    "0b 08 0c 0a 0b 09 0c 0a 0b 09 0d 0a 0b 08 0c 0a 0b 09 0c 0a 00 04 00 00 64 00 00 00 64 00 00 00",
    "64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00",
    "64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00",
    "64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00 64 00 00 00",
    "64 00 00 00 64 00 00 00 64 00 00 00 64 00 98 25 4f 6e",
];

pub fn ooici_ensemble() -> Vec<u8> {
    hex(&OOICI_ENSEMBLE.join(" "))
}

#[test]
fn pd0_public_sample_ensemble() {
    let e = ooici_ensemble();
    assert_eq!(e.len(), 754);
    assert_eq!(u16::from_le_bytes([e[2], e[3]]), 752);
    assert_eq!(e[5], 6);
    let offsets: Vec<u16> = (0..6)
        .map(|k| u16::from_le_bytes([e[6 + 2 * k], e[7 + 2 * k]]))
        .collect();
    assert_eq!(offsets, [18, 77, 142, 384, 506, 628]);
    assert_eq!(checksum::sum16(&e[..752]), 0x6E4F);
    assert_eq!(u16::from_le_bytes([e[752], e[753]]), 0x6E4F);

    let got = frames(decode_all::<pd0::Pd0Decoder>(&e));
    assert_eq!(
        got,
        vec![pd0::Ensemble {
            ensemble_number: Some(1),
            time: Some(pd0::RtcTime {
                year: 2013,
                month: 5,
                day: 22,
                hour: 18,
                minute: 12,
                second: 53,
                hundredths: 92,
            }),
            coordinates: Some(pd0::Coordinates::Earth),
            beams: Some(4),
            bottom_track: None,
            data_types: 6,
        }]
    );
}

// ---------------------------------------------------------------------------------------
// Water Linked DVL-A50

pub const A50_WRU: &str = "wru,0,0.070,1.10,-40,-95*9c";
pub const A50_WRP: &str = "wrp,49056.809,0.41,0.15,1.23,0.4,53.9,13.0,19.3,0*de";
/// The `wrz` example of Water Linked's serial-protocol documentation.
const A50_WRZ_DOCS: &str =
    "wrz,0.120,-0.400,2.000,y,1.30,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1*50";

#[test]
fn a50_check_vectors_decode_and_the_encoders_reproduce_them() {
    let input = format!("{A50_WRU}\r\n{A50_WRP}\n{A50_WRZ_DOCS}\r");
    let got = frames(decode_all::<a50::A50Decoder>(input.as_bytes()));
    let [
        a50::Report::Transducer(u),
        a50::Report::DeadReckoning(p),
        a50::Report::Velocity(z),
    ] = got.as_slice()
    else {
        panic!("{got:?}")
    };
    assert_eq!(
        *u,
        a50::TransducerReport {
            id: 0,
            velocity_mps: 0.07,
            distance_m: 1.1,
            rssi_dbm: -40.0,
            nsd_dbm: -95.0
        }
    );
    assert_eq!(
        *p,
        a50::DeadReckoningReport {
            time_stamp_s: 49056.809,
            x_m: 0.41,
            y_m: 0.15,
            z_m: 1.23,
            pos_std_m: 0.4,
            roll_deg: 53.9,
            pitch_deg: 13.0,
            yaw_deg: 19.3,
            status: 0,
        }
    );
    assert_eq!(
        (z.vx_mps, z.vy_mps, z.vz_mps, z.valid),
        (0.12, -0.4, 2.0, true)
    );
    assert_eq!((z.altitude_m, z.fom_mps), (1.3, 1.855));
    assert_eq!(z.covariance, [1e-7, 0.0, 1.4, 0.0, 1.2, 0.0, 0.2, 0.0, 1e9]);
    assert_eq!((z.time_of_validity_us, z.time_of_transmission_us), (7, 14));
    assert_eq!((z.time_since_last_ms, z.status), (123.0, 1));

    let mut out = Vec::new();
    a50::encode_transducer_report(&mut out, u);
    assert_eq!(
        String::from_utf8(out.clone()).unwrap(),
        format!("{A50_WRU}\r\n")
    );
    out.clear();
    a50::encode_dead_reckoning_report(&mut out, p);
    assert_eq!(String::from_utf8(out).unwrap(), format!("{A50_WRP}\r\n"));
}

// ---------------------------------------------------------------------------------------
// Keller

#[test]
fn keller_frames_put_the_modbus_crc_high_byte_first() {
    // CRC-16/MODBUS of 01 49 01 is 0x50D6 (computed independently); Keller sends 50 then D6.
    let mut out = Vec::new();
    keller::encode_read_channel_request(&mut out, 1, keller::P1);
    assert_eq!(out, [0x01, 0x49, 0x01, 0x50, 0xD6]);
    out.clear();
    keller::encode_initialise_request(&mut out, 1);
    assert_eq!(out, [0x01, 0x30, 0x34, 0x00]);
    // Reply: 1.01325 bar = 3F 81 B2 2D, status 0, CRC 0xD784.
    out.clear();
    keller::encode_channel_reply(&mut out, 1, 1.013_25, 0);
    assert_eq!(out, [0x01, 0x49, 0x3F, 0x81, 0xB2, 0x2D, 0x00, 0xD7, 0x84]);
    let got = frames(decode_all::<keller::ReplyDecoder>(&out));
    let [
        keller::Reply {
            address: 1,
            body: keller::ReplyBody::ChannelValue(v),
        },
    ] = got.as_slice()
    else {
        panic!("{got:?}")
    };
    assert_eq!(v.value, 1.013_25);
    assert!(approx(v.pressure_pa().unwrap(), 101_325.0, 0.01));
}

// ---------------------------------------------------------------------------------------
// Ping

pub const PING_GENERAL_REQUEST: [u8; 12] = [
    0x42, 0x52, 0x02, 0x00, 0x06, 0x00, 0x00, 0x00, 0xBB, 0x04, 0x5B, 0x01,
];

#[test]
fn ping_general_request_vector() {
    let p = ping360::Packet {
        src: 0,
        dst: 0,
        message: ping360::Message::GeneralRequest { requested_id: 1211 },
    };
    let mut out = Vec::new();
    ping360::encode(&mut out, &p).unwrap();
    assert_eq!(out, PING_GENERAL_REQUEST);
    assert_eq!(
        frames(decode_all::<ping360::PingDecoder>(&PING_GENERAL_REQUEST)),
        vec![p]
    );
}

// ---------------------------------------------------------------------------------------
// Dynamixel

#[test]
fn dynamixel_classic_examples() {
    use dynamixel::*;
    // Ping id 1; read 1 byte at 0x2B (temperature) from id 1; status id 1 with one param.
    let ping = [0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB];
    let read = [0xFF, 0xFF, 0x01, 0x04, 0x02, 0x2B, 0x01, 0xCC];
    let stat = [0xFF, 0xFF, 0x01, 0x03, 0x00, 0x20, 0xDB];
    let mut out = Vec::new();
    encode_instruction(
        &mut out,
        &InstructionPacket {
            id: 1,
            instruction: Instruction::Ping,
        },
    )
    .unwrap();
    assert_eq!(out, ping);
    out.clear();
    encode_instruction(
        &mut out,
        &InstructionPacket {
            id: 1,
            instruction: Instruction::Read {
                address: 0x2B,
                length: 1,
            },
        },
    )
    .unwrap();
    assert_eq!(out, read);
    let got = frames(decode_all::<StatusDecoder>(&stat));
    assert_eq!(got.len(), 1);
    assert_eq!(
        (got[0].id, got[0].error, got[0].params.as_slice()),
        (1, 0, &[0x20][..])
    );
    out.clear();
    encode_status(&mut out, &got[0]).unwrap();
    assert_eq!(out, stat);
}

// ---------------------------------------------------------------------------------------
// auvbus (the worked examples of docs/protocols.md)

#[test]
fn auvbus_worked_examples() {
    use auvbus::*;
    let mut out = Vec::new();
    encode(
        &mut out,
        &Message::ThrusterCommand(ThrusterCommand {
            thrust_n: 12.5,
            seq: 7,
        }),
    );
    assert_eq!(out, hex("A5 5A 06 10 00 00 48 41 07 00 DB DE"));
    out.clear();
    encode(
        &mut out,
        &Message::ShifterCommand(ShifterCommand {
            mode: ShifterMode::Run,
            force_n: -20.0,
            seq: 300,
        }),
    );
    assert_eq!(out, hex("A5 5A 07 20 01 00 00 A0 C1 2C 01 CB C2"));
    out.clear();
    encode(
        &mut out,
        &Message::HullCommand(HullCommand {
            actions: hull_action::RELEASE_DROP_WEIGHT,
            seq: 9,
        }),
    );
    assert_eq!(out, hex("A5 5A 03 30 01 09 00 9F 5E"));
    out.clear();
    encode(
        &mut out,
        &Message::HullStatus(HullStatus {
            leaks: 0b10,
            flags: hull_flag::DROP_WEIGHT_RELEASED,
            internal_pressure_kpa: 101.5,
            internal_temperature_c: 31.25,
            battery_voltage_v: 14.75,
            battery_current_a: 3.5,
            seq: 9,
        }),
    );
    assert_eq!(
        out,
        hex("A5 5A 14 31 02 01 00 00 CB 42 00 00 FA 41 00 00 6C 41 00 00 60 40 09 00 A1 D4")
    );
}
