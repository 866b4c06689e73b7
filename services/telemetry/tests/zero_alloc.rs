//! The ground link's steady traffic allocates nothing on the heap: a connected ground station's
//! signed heartbeats and joystick input read out of datagrams and handled, and the telemetry
//! the loop sends every cycle built and framed, counted with the stack's counting allocator
//! (one test in this binary, so that nothing else allocates while it counts).

use auv_telemetry::config::MissionDefaults;
use auv_telemetry::frames::{self, FrameReader};
use auv_telemetry::inbound::{Action, GroundLink};
use auv_telemetry::outbound::VehicleView;
use auv_telemetry::signing::{ReplayState, SignatureCheck};
use ipc_types::geo::Origin;
use ipc_types::{ActuatorState, MassShifterState, NavState};
use mavlink::dialects::common::*;
use mavlink::{MavHeader, SigningConfig, SigningData};

#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

fn allocations() -> u64 {
    auv_runtime::alloc::allocations().unwrap_or(0)
}

const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

const VEHICLE: MavHeader = MavHeader {
    system_id: 1,
    component_id: 1,
    sequence: 0,
};

/// One cycle of the loop's ground-station work: a datagram of the station's heartbeat and
/// joystick input in, its frames handled; the cycle's telemetry out. Returns the commands.
struct Cycle {
    link: GroundLink,
    reader: FrameReader,
    vehicle_key: SigningData,
    vehicle_check: SignatureCheck,
    station_key: SigningData,
    view: VehicleView,
    origin: Origin,
    datagram: Vec<u8>,
    outgoing: Vec<u8>,
    arrived: Vec<frames::Received>,
    handled: Vec<Action>,
}

impl Cycle {
    fn run(&mut self, now_ns: u64) -> usize {
        self.datagram.clear();
        let stick = MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
            x: 500,
            y: 0,
            z: -200,
            r: 300,
            buttons: 0,
            target: 1,
            ..Default::default()
        });
        let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        for message in [&heartbeat, &stick] {
            assert!(frames::encode(
                &mut self.datagram,
                GCS,
                message,
                Some(&self.station_key)
            ));
        }
        assert_eq!(self.reader.push(&self.datagram), 0);
        let undecodable =
            self.reader
                .read_into(Some(&mut self.vehicle_check), &mut self.arrived, usize::MAX);
        assert_eq!(undecodable, 0);
        let mut commands = 0;
        for frame in self.arrived.drain(..) {
            assert!(frame.signed, "{frame:?}");
            self.link.handle(
                &frame.header,
                &frame.message,
                frame.signed,
                now_ns,
                &mut self.handled,
            );
            for action in self.handled.drain(..) {
                match action {
                    Action::Command(_) => commands += 1,
                    other => panic!("{other:?}"),
                }
            }
        }
        // What the loop sends: every stream at once here.
        let view = &self.view;
        let outgoing = [
            Some(view.heartbeat()),
            view.attitude(),
            view.local_position(),
            view.global_position(&self.origin),
            view.vfr_hud(36.3),
        ];
        for message in outgoing.into_iter().chain(view.named_values()).flatten() {
            self.outgoing.clear();
            assert!(frames::encode(
                &mut self.outgoing,
                VEHICLE,
                &message,
                Some(&self.vehicle_key)
            ));
        }
        commands
    }
}

#[test]
fn a_ground_station_heartbeat_and_joystick_and_the_telemetry_out_allocate_nothing() {
    let key = [5u8; 32];
    let origin = Origin {
        latitude_deg: 35.1,
        longitude_deg: 129.1,
        altitude_m: 0.0,
    };
    let mut link = GroundLink::new(1, 1, 255, origin, MissionDefaults::default());
    link.require_signature = true;
    link.control_running = true;
    let view = VehicleView {
        nav: Some(NavState::default()),
        actuators: Some(ActuatorState::default()),
        mass: Some(MassShifterState::default()),
        ..VehicleView::default()
    };
    let mut cycle = Cycle {
        link,
        reader: FrameReader::default(),
        vehicle_key: SigningData::from_config(SigningConfig::new(key, 0, true, false)),
        vehicle_check: SignatureCheck::new(key, ReplayState::default(), 0.0, None),
        station_key: SigningData::from_config(SigningConfig::new(key, 1, true, false)),
        view,
        origin,
        datagram: Vec::with_capacity(1024),
        outgoing: Vec::with_capacity(300),
        arrived: Vec::with_capacity(16),
        handled: Vec::with_capacity(16),
    };
    // Warm-up: the signing streams' first frames, the buffers' first use.
    for n in 0..50 {
        assert_eq!(cycle.run(n * 20_000_000), 1);
    }
    let before = allocations();
    let mut commands = 0;
    for n in 50..2050 {
        commands += cycle.run(n * 20_000_000);
    }
    let allocated = allocations() - before;
    assert_eq!(commands, 2000, "one manual command per joystick frame");
    assert_eq!(allocated, 0, "{allocated} allocations in 2000 cycles");
}
