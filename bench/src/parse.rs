//! `auv-bench parse`: throughput (MB/s) and per-frame parse time of every wire decoder of
//! `auv-wire`, over a buffer of realistic encoded frames (varied values, the sizes the devices
//! send). Run it from a release build; nothing is asserted on time.
//!
//! - Throughput: the whole buffer pushed byte by byte through one decoder, every result
//!   drained; the best of `passes` passes (the least disturbed by the rest of the machine), and
//!   the median.
//! - Per-frame time: each frame pushed on its own between two clock reads, into an
//!   hdrhistogram; the clock's own cost (two reads, measured in the same run) is printed with
//!   them, not subtracted.

use crate::report;
use auv_wire::{Decoded, DecoderExt};
use serde::Serialize;
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

/// One protocol's figures.
#[derive(Debug, Clone, Serialize)]
pub struct ParseRow {
    pub case: String,
    /// Mean encoded frame size, bytes.
    pub frame_bytes: f64,
    /// Bytes pushed per throughput pass.
    pub buffer_bytes: usize,
    /// Frames decoded per pass (a check that the buffer decodes).
    pub frames_per_pass: u64,
    pub best_mb_per_s: f64,
    pub median_mb_per_s: f64,
    /// Frames timed one by one.
    pub timed_frames: u64,
    pub p50_ns: u64,
    pub p99_ns: u64,
    pub max_ns: u64,
}

/// A small deterministic generator (xorshift64*), so every run encodes the same frames.
struct Values(u64);

impl Values {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in [lo, hi).
    fn f64(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn f32(&mut self, lo: f64, hi: f64) -> f32 {
        self.f64(lo, hi) as f32
    }
}

const VARIANTS: usize = 64;

fn nmea_frames(v: &mut Values) -> Vec<Vec<u8>> {
    use auv_wire::nmea::*;
    (0..VARIANTS)
        .map(|i| {
            let mut out = Vec::new();
            let t = 10_800.0 + i as f64 * 0.2;
            let (lat, lon) = (35.1 + v.f64(-0.01, 0.01), 129.1 + v.f64(-0.01, 0.01));
            match i % 3 {
                0 => encode_gga(
                    &mut out,
                    &Gga {
                        talker: Talker::GN,
                        time_s: Some(t),
                        latitude_deg: Some(lat),
                        longitude_deg: Some(lon),
                        fix_quality: 1,
                        satellites: Some(9),
                        hdop: Some(v.f64(0.6, 1.5)),
                        altitude_m: Some(v.f64(-1.0, 1.0)),
                        geoid_separation_m: Some(25.0),
                        dgps_age_s: None,
                        dgps_station: None,
                    },
                    &NmeaFormat::PRECISE,
                ),
                1 => encode_rmc(
                    &mut out,
                    &Rmc {
                        talker: Talker::GN,
                        time_s: Some(t),
                        valid: true,
                        latitude_deg: Some(lat),
                        longitude_deg: Some(lon),
                        speed_knots: Some(v.f64(0.0, 4.0)),
                        course_true_deg: Some(v.f64(0.0, 359.9)),
                        date: Some(NmeaDate {
                            day: 15,
                            month: 6,
                            year_yy: 26,
                        }),
                        magnetic_variation_deg: Some(-8.0),
                        mode: Some(b'A'),
                        nav_status: None,
                    },
                    &NmeaFormat::PRECISE,
                ),
                _ => encode_vtg(
                    &mut out,
                    &Vtg {
                        talker: Talker::GN,
                        course_true_deg: Some(v.f64(0.0, 359.9)),
                        course_magnetic_deg: Some(v.f64(0.0, 359.9)),
                        speed_knots: Some(v.f64(0.0, 4.0)),
                        speed_kmh: Some(v.f64(0.0, 7.0)),
                        mode: Some(b'A'),
                    },
                    &NmeaFormat::PRECISE,
                ),
            }
            out
        })
        .collect()
}

fn mtdata2(v: &mut Values, i: usize) -> auv_wire::xsens::MtData2 {
    auv_wire::xsens::MtData2 {
        packet_counter: Some(i as u16),
        sample_time_fine: Some(i as u32 * 100),
        acceleration_mps2: Some([v.f32(-1.0, 1.0), v.f32(-1.0, 1.0), v.f32(-10.5, -9.0)]),
        rate_of_turn_radps: Some([v.f32(-0.5, 0.5), v.f32(-0.5, 0.5), v.f32(-0.5, 0.5)]),
        magnetic_field_au: Some([v.f32(-1.0, 1.0), v.f32(-1.0, 1.0), v.f32(-1.0, 1.0)]),
        ..Default::default()
    }
}

fn xsens_frames(v: &mut Values) -> Vec<Vec<u8>> {
    (0..VARIANTS)
        .map(|i| {
            let mut out = Vec::new();
            auv_wire::xsens::encode_mtdata2(&mut out, &mtdata2(v, i));
            out
        })
        .collect()
}

fn pd0_frames(v: &mut Values) -> Vec<Vec<u8>> {
    use auv_wire::pd0::*;
    (0..VARIANTS)
        .map(|i| {
            let mut out = Vec::new();
            let range = v.f32(5.0, 50.0);
            encode_ensemble(
                &mut out,
                &EnsembleSpec {
                    ensemble_number: i as u32,
                    time: RtcTime::at(2026, 6, 15, 3, (i % 60) as u8, 0),
                    coordinates: Coordinates::Ship,
                    speed_of_sound_mps: 1500,
                    bottom_track: BottomTrack {
                        range_m: [
                            Some(range),
                            Some(range + 0.1),
                            Some(range - 0.1),
                            Some(range),
                        ],
                        velocity_mps: [
                            Some(v.f32(-0.3, 0.3)),
                            Some(v.f32(-2.0, 0.0)),
                            Some(v.f32(-0.1, 0.1)),
                            Some(0.003),
                        ],
                        correlation: [120; 4],
                        eval_amplitude: [90; 4],
                        percent_good: [100; 4],
                    },
                },
            );
            out
        })
        .collect()
}

fn a50_frames(v: &mut Values) -> Vec<Vec<u8>> {
    (0..VARIANTS)
        .map(|i| {
            let mut out = Vec::new();
            auv_wire::a50::encode_velocity_report(
                &mut out,
                &auv_wire::a50::VelocityReport {
                    vx_mps: v.f64(0.0, 2.0),
                    vy_mps: v.f64(-0.3, 0.3),
                    vz_mps: v.f64(-0.1, 0.1),
                    valid: true,
                    altitude_m: v.f64(1.0, 50.0),
                    fom_mps: v.f64(0.001, 0.01),
                    covariance: [
                        v.f64(1e-7, 1e-5),
                        0.0,
                        0.0,
                        0.0,
                        v.f64(1e-7, 1e-5),
                        0.0,
                        0.0,
                        0.0,
                        v.f64(1e-7, 1e-5),
                    ],
                    time_of_validity_us: 1_780_000_000_000_000 + i as u64 * 200_000,
                    time_of_transmission_us: 1_780_000_000_010_000 + i as u64 * 200_000,
                    time_since_last_ms: 200.0,
                    status: 0,
                },
            );
            out
        })
        .collect()
}

fn keller_replies(v: &mut Values) -> Vec<Vec<u8>> {
    (0..VARIANTS)
        .map(|_| {
            let mut out = Vec::new();
            auv_wire::keller::encode_channel_reply(&mut out, 1, v.f32(1.0, 3.0), 0);
            out
        })
        .collect()
}

fn keller_requests(_v: &mut Values) -> Vec<Vec<u8>> {
    (0..VARIANTS)
        .map(|i| {
            let mut out = Vec::new();
            let channel = if i % 20 == 0 {
                auv_wire::keller::T
            } else {
                auv_wire::keller::P1
            };
            auv_wire::keller::encode_read_channel_request(&mut out, 1, channel);
            out
        })
        .collect()
}

fn ping_frames(v: &mut Values) -> Vec<Vec<u8>> {
    use auv_wire::ping360::*;
    (0..VARIANTS)
        .map(|i| {
            let samples: Vec<u8> = (0..1200).map(|_| (v.next() >> 58) as u8 * 4).collect();
            let mut out = Vec::new();
            let packet = Packet {
                src: 2,
                dst: 0,
                message: Message::DeviceData {
                    settings: PingSettings {
                        mode: 1,
                        gain_setting: 1,
                        angle_grad: (333 + 2 * i as u16) % 400,
                        transmit_duration_us: 267,
                        sample_period_ticks: 2222,
                        transmit_frequency_khz: 750,
                        number_of_samples: 1200,
                    },
                    samples: Samples::new(&samples).expect("1200 samples fit"),
                },
            };
            encode(&mut out, &packet).expect("device_data encodes");
            out
        })
        .collect()
}

fn dynamixel_status(v: &mut Values) -> Vec<Vec<u8>> {
    use auv_wire::dynamixel::*;
    (0..VARIANTS)
        .map(|_| {
            let mut params = [0u8; 6];
            for p in &mut params {
                *p = (v.next() >> 56) as u8 & 0x03;
            }
            let mut out = Vec::new();
            encode_status(
                &mut out,
                &StatusPacket {
                    id: 1,
                    error: 0,
                    params: Params::new(&params).expect("6 bytes fit"),
                },
            )
            .expect("status encodes");
            out
        })
        .collect()
}

fn dynamixel_instructions(v: &mut Values) -> Vec<Vec<u8>> {
    (0..VARIANTS)
        .map(|_| {
            let mut out = Vec::new();
            auv_wire::dynamixel::encode_goal_position(&mut out, 1, 412 + (v.next() >> 57) as u16);
            out
        })
        .collect()
}

fn auvbus_frames(v: &mut Values) -> Vec<Vec<u8>> {
    use auv_wire::auvbus::*;
    (0..VARIANTS)
        .map(|i| {
            let mut out = Vec::new();
            encode(
                &mut out,
                &Message::ThrusterStatus(ThrusterStatus {
                    thrust_n: v.f32(0.0, 20.0),
                    rpm: v.f32(0.0, 2000.0),
                    current_a: v.f32(0.0, 5.0),
                    faults: 0,
                    seq: i as u16,
                }),
            );
            out
        })
        .collect()
}

/// Measures one decoder: `make` builds it, `consume` is what the driver does with a frame
/// (nothing, or a payload parse) and returns something to keep the work alive.
fn measure<D: DecoderExt>(
    case: &str,
    mut make: impl FnMut() -> D,
    frames: &[Vec<u8>],
    buffer_bytes: usize,
    passes: u32,
    timed_frames: u64,
    mut consume: impl FnMut(D::Frame) -> u64,
) -> ParseRow {
    let mut buffer = Vec::with_capacity(buffer_bytes + 4096);
    while buffer.len() < buffer_bytes {
        for f in frames {
            buffer.extend_from_slice(f);
        }
    }
    let mut rates = Vec::new();
    let mut frames_per_pass = 0;
    for _ in 0..passes.max(1) {
        let mut decoder = make();
        let mut count = 0u64;
        let mut sink = 0u64;
        let start = Instant::now();
        for &byte in black_box(buffer.as_slice()) {
            if let Some(result) = decoder.push(byte) {
                let mut result = Some(result);
                while let Some(r) = result {
                    if let Decoded::Frame(f) = r {
                        count += 1;
                        sink = sink.wrapping_add(consume(f));
                    }
                    result = decoder.poll();
                }
            }
        }
        let seconds = start.elapsed().as_secs_f64();
        black_box(sink);
        frames_per_pass = count;
        rates.push(buffer.len() as f64 / seconds / 1e6);
    }
    rates.sort_by(f64::total_cmp);
    let mut h = report::histogram();
    let mut decoder = make();
    let mut sink = 0u64;
    for k in 0..timed_frames {
        let frame = &frames[k as usize % frames.len()];
        let start = Instant::now();
        for &byte in black_box(frame.as_slice()) {
            if let Some(result) = decoder.push(byte) {
                let mut result = Some(result);
                while let Some(r) = result {
                    if let Decoded::Frame(f) = r {
                        sink = sink.wrapping_add(consume(f));
                    }
                    result = decoder.poll();
                }
            }
        }
        let ns = start.elapsed().as_nanos() as u64;
        h.saturating_record(ns.max(1));
    }
    black_box(sink);
    ParseRow {
        case: case.to_owned(),
        frame_bytes: frames.iter().map(Vec::len).sum::<usize>() as f64 / frames.len() as f64,
        buffer_bytes: buffer.len(),
        frames_per_pass,
        best_mb_per_s: rates.last().copied().unwrap_or(0.0),
        median_mb_per_s: rates[rates.len() / 2],
        timed_frames,
        p50_ns: h.value_at_quantile(0.5),
        p99_ns: h.value_at_quantile(0.99),
        max_ns: h.max(),
    }
}

/// The cost of the two clock reads around each timed frame.
fn clock_overhead(samples: u64) -> ParseRow {
    let mut h = report::histogram();
    for _ in 0..samples {
        let start = Instant::now();
        let ns = black_box(start).elapsed().as_nanos() as u64;
        h.saturating_record(ns.max(1));
    }
    ParseRow {
        case: "(clock: two reads, no work)".to_owned(),
        frame_bytes: 0.0,
        buffer_bytes: 0,
        frames_per_pass: 0,
        best_mb_per_s: 0.0,
        median_mb_per_s: 0.0,
        timed_frames: samples,
        p50_ns: h.value_at_quantile(0.5),
        p99_ns: h.value_at_quantile(0.99),
        max_ns: h.max(),
    }
}

fn print_row(r: &ParseRow) {
    if r.buffer_bytes == 0 {
        println!(
            "{:<40} {:>7} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9}",
            r.case, "-", "-", "-", "-", r.p50_ns, r.p99_ns, r.max_ns
        );
        return;
    }
    println!(
        "{:<40} {:>7.0} {:>9} {:>9.1} {:>9.1} {:>8} {:>8} {:>9}",
        r.case,
        r.frame_bytes,
        r.frames_per_pass,
        r.best_mb_per_s,
        r.median_mb_per_s,
        r.p50_ns,
        r.p99_ns,
        r.max_ns
    );
}

/// Runs every case; prints a table; writes the rows as JSON to `json` if given.
pub fn run(
    buffer_bytes: usize,
    passes: u32,
    timed_frames: u64,
    json: Option<&Path>,
) -> anyhow::Result<()> {
    if cfg!(debug_assertions) {
        println!(
            "# WARNING: a debug build; parse figures mean something only from `cargo run --release`"
        );
    }
    println!(
        "# auv-bench parse: {buffer_bytes} bytes per protocol, best and median of {passes} passes; {timed_frames} frames timed one by one"
    );
    println!("# {}", report::machine_load());
    println!(
        "{:<40} {:>7} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9}",
        "decoder", "B/frame", "frames", "best MB/s", "med MB/s", "p50 ns", "p99 ns", "max ns"
    );
    let mut v = Values(0x9E37_79B9_7F4A_7C15);
    let mut rows = Vec::new();
    let mut add = |row: ParseRow| {
        print_row(&row);
        rows.push(row);
    };
    add(clock_overhead(timed_frames));
    use auv_wire::*;
    let f = nmea_frames(&mut v);
    add(measure(
        "nmea (GGA/RMC/VTG)",
        nmea::NmeaDecoder::new,
        &f,
        buffer_bytes,
        passes,
        timed_frames,
        |_| 1,
    ));
    let f = xsens_frames(&mut v);
    add(measure(
        "xsens (MTData2 frame)",
        xsens::XsensDecoder::new,
        &f,
        buffer_bytes,
        passes,
        timed_frames,
        |m| u64::from(m.mid()),
    ));
    add(measure(
        "xsens + MtData2::parse",
        xsens::XsensDecoder::new,
        &f,
        buffer_bytes,
        passes,
        timed_frames,
        |m| {
            xsens::MtData2::parse(m.payload())
                .map_or(0, |d| u64::from(d.packet_counter.unwrap_or(0)))
        },
    ));
    let f = pd0_frames(&mut v);
    add(measure(
        "pd0 (bottom-track ensemble)",
        pd0::Pd0Decoder::new,
        &f,
        buffer_bytes,
        passes,
        timed_frames,
        |e| u64::from(e.ensemble_number.unwrap_or(0)),
    ));
    let f = a50_frames(&mut v);
    add(measure(
        "a50 (wrz velocity report)",
        a50::A50Decoder::new,
        &f,
        buffer_bytes,
        passes,
        timed_frames,
        |_| 1,
    ));
    let f = keller_replies(&mut v);
    add(measure(
        "keller reply (channel value)",
        keller::ReplyDecoder::new,
        &f,
        buffer_bytes,
        passes,
        timed_frames,
        |r| u64::from(r.address),
    ));
    let f = keller_requests(&mut v);
    add(measure(
        "keller request (read channel)",
        keller::RequestDecoder::new,
        &f,
        buffer_bytes,
        passes,
        timed_frames,
        |_| 1,
    ));
    let f = ping_frames(&mut v);
    add(measure(
        "ping360 (device_data, 1200 samples)",
        ping360::PingDecoder::new,
        &f,
        buffer_bytes,
        passes,
        timed_frames,
        |p| u64::from(p.src),
    ));
    let f = dynamixel_status(&mut v);
    add(measure(
        "dynamixel status (6 params)",
        dynamixel::StatusDecoder::new,
        &f,
        buffer_bytes,
        passes,
        timed_frames,
        |s| u64::from(s.id),
    ));
    let f = dynamixel_instructions(&mut v);
    add(measure(
        "dynamixel instruction (goal position)",
        dynamixel::InstructionDecoder::new,
        &f,
        buffer_bytes,
        passes,
        timed_frames,
        |i| u64::from(i.id),
    ));
    let f = auvbus_frames(&mut v);
    add(measure(
        "auvbus (thruster status)",
        auvbus::AuvbusDecoder::new,
        &f,
        buffer_bytes,
        passes,
        timed_frames,
        |_| 1,
    ));
    if let Some(path) = json {
        std::fs::write(path, serde_json::to_string_pretty(&rows)?)?;
        println!("# rows written to {}", path.display());
    }
    Ok(())
}
