//! The depth sensor as a Keller pressure transmitter on the Keller bus (RS-485, polled).
//!
//! It speaks only when asked, at its `address` (default 1), also answering the transparent
//! address 250; broadcast (0) requests are acted on without reply. Replies go out in the cycle
//! after the request's last byte (under 2 ms; a real transmitter takes a few ms).
//! - Function 48 (initialise) → class, group, firmware year and week, buffer size, and state
//!   (1 at the first initialise after power-up, 0 after).
//! - Function 73 (read channel) → channel 1 (P1): absolute pressure in bar (the model's
//!   `±0.15 % FS` reading, clipped to full scale); channels 3 (T) and 4 (TOB1): temperature in
//!   °C; status byte 0. Other channels → exception 2 (incorrect parameter). Before the first
//!   function 48 (when `require_initialise`, the default) → exception 32 (not initialised).
//! - Any other function whose request carries a valid CRC (framed by the line going idle for
//!   3 ms, as on RS-485) → exception 1 (function not implemented).
//!
//! Faults: `stuck` repeats the last values; `nan` sends NaN inside a well-formed reply.

use super::{Context, Emulator};
use crate::link::Tx;
use crate::sensors::{DepthModel, DepthReading, DepthSpec, Noise};
use auv_wire::keller::{self, DeviceInfo, Request, RequestDecoder};
use auv_wire::{Decoded, Decoder, DecoderExt, checksum};
use ipc_types::{SimDevice, SimFaultKind};
use serde::Deserialize;

/// `[depth]` in the simulator's config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthConfig {
    /// Bus address, 1..=249.
    pub address: u8,
    /// Answer reads only after a function 48.
    pub require_initialise: bool,
    /// What function 48 reports: class, group, firmware year and week, buffer size.
    pub class: u8,
    pub group: u8,
    pub firmware_year: u8,
    pub firmware_week: u8,
    pub buffer: u8,
    /// The pressure model.
    pub spec: DepthSpec,
}

impl Default for DepthConfig {
    fn default() -> Self {
        Self {
            address: 1,
            require_initialise: true,
            class: 5,
            group: 20,
            firmware_year: 18,
            firmware_week: 40,
            buffer: 10,
            spec: DepthSpec::default(),
        }
    }
}

/// How long the line must stay quiet to end a request of unknown length (s).
const IDLE_GAP_S: f64 = 0.003;
/// Longest request kept for the unknown-function check.
const BURST_MAX: usize = 32;

/// The emulated transmitter.
pub struct DepthEmulator {
    decoder: RequestDecoder,
    core: Core,
}

struct Core {
    config: DepthConfig,
    model: DepthModel,
    initialised: bool,
    powered_up: bool,
    held: Option<DepthReading>,
    burst: [u8; BURST_MAX],
    burst_len: usize,
    last_rx_s: f64,
    rejected: u64,
}

impl DepthEmulator {
    pub fn new(config: DepthConfig, noise: Noise) -> Self {
        Self {
            decoder: RequestDecoder::new(),
            core: Core {
                model: DepthModel::new(config.spec.clone(), noise),
                initialised: !config.require_initialise,
                config,
                powered_up: true,
                held: None,
                burst: [0; BURST_MAX],
                burst_len: 0,
                last_rx_s: 0.0,
                rejected: 0,
            },
        }
    }

    /// Requests that failed their CRC.
    pub fn rejected(&self) -> u64 {
        self.core.rejected
    }
}

impl Emulator for DepthEmulator {
    fn device(&self) -> SimDevice {
        SimDevice::Depth
    }

    fn receive(&mut self, bytes: &[u8], cx: &mut Context<'_>, tx: &mut Tx<'_>) {
        if bytes.is_empty() {
            return;
        }
        self.core.last_rx_s = cx.time_s;
        for &byte in bytes {
            if self.core.burst_len < BURST_MAX {
                self.core.burst[self.core.burst_len] = byte;
                self.core.burst_len += 1;
            }
            let mut next = self.decoder.push(byte);
            while let Some(result) = next {
                self.core.handle(result, cx, tx);
                next = self.decoder.poll();
            }
        }
    }

    fn tick(&mut self, cx: &mut Context<'_>, tx: &mut Tx<'_>) {
        let core = &mut self.core;
        if core.burst_len == 0 || cx.time_s - core.last_rx_s < IDLE_GAP_S {
            return;
        }
        // The line went idle: a partial request is abandoned, and bytes no request consumed
        // may be a request for a function this device does not implement.
        while let Some(result) = self.decoder.flush() {
            core.handle(result, cx, tx);
        }
        let burst = &core.burst[..core.burst_len];
        if let [address, function, .., hi, lo] = *burst
            && core.answers(address)
            && checksum::crc16_modbus(&burst[..burst.len() - 2]) == u16::from_be_bytes([hi, lo])
            && address != 0
        {
            tx.frame(|out| {
                keller::encode_exception_reply(out, address, function, keller::EXC_FUNCTION)
            });
        }
        core.burst_len = 0;
    }
}

impl Core {
    fn answers(&self, address: u8) -> bool {
        address == self.config.address || address == keller::TRANSPARENT_ADDRESS || address == 0
    }

    fn handle(&mut self, result: Decoded<Request>, cx: &Context<'_>, tx: &mut Tx<'_>) {
        let request = match result {
            Decoded::Frame(r) => r,
            Decoded::Rejected(_) => {
                self.rejected += 1;
                return;
            }
        };
        // The request consumed the bytes kept so far: what follows is a new request.
        self.burst_len = 0;
        let address = match request {
            Request::Initialise { address } | Request::ReadChannel { address, .. } => address,
        };
        if !self.answers(address) {
            return;
        }
        // Replies carry the device's own address.
        let own = self.config.address;
        let reply = address != 0;
        match request {
            Request::Initialise { .. } => {
                self.initialised = true;
                let info = DeviceInfo {
                    class: self.config.class,
                    group: self.config.group,
                    year: self.config.firmware_year,
                    week: self.config.firmware_week,
                    buffer: self.config.buffer,
                    state: u8::from(self.powered_up),
                };
                self.powered_up = false;
                if reply {
                    tx.frame(|out| keller::encode_initialise_reply(out, own, &info));
                }
            }
            Request::ReadChannel { channel, .. } => {
                if !reply {
                    return;
                }
                if !self.initialised {
                    tx.frame(|out| {
                        keller::encode_exception_reply(
                            out,
                            own,
                            keller::FN_READ_CHANNEL,
                            keller::EXC_NOT_INITIALISED,
                        )
                    });
                    return;
                }
                let mut reading = self.model.measure(cx.truth);
                if cx.faults.is(SimFaultKind::Stuck) {
                    reading = *self.held.get_or_insert(reading);
                } else {
                    self.held = Some(reading);
                }
                let value = match channel {
                    keller::P1 => (reading.pressure_pa / keller::PA_PER_BAR) as f32,
                    keller::T | keller::TOB1 => reading.temperature_c as f32,
                    _ => {
                        tx.frame(|out| {
                            keller::encode_exception_reply(
                                out,
                                own,
                                keller::FN_READ_CHANNEL,
                                keller::EXC_PARAMETER,
                            )
                        });
                        return;
                    }
                };
                let value = if cx.faults.is(SimFaultKind::Nan) {
                    f32::NAN
                } else {
                    value
                };
                tx.frame(|out| keller::encode_channel_reply(out, own, value, 0));
            }
        }
    }
}
