//! Pins the layout of every message on the bus.
//!
//! If one of these fails, a message's layout changed: bump the `@N` in its `#[type_name]` (so
//! old and new builds refuse to connect), then update the figures here.

use core::mem::{align_of, offset_of, size_of};
use ipc_types::*;

fn check<T: Message>(size: usize, name: &str) {
    assert_eq!(size_of::<T>(), size, "size of {name}");
    assert_eq!(align_of::<T>(), 8, "alignment of {name}");
    assert!(
        T::schema_name().starts_with("auv::") && T::schema_name().contains('@'),
        "{name} has type name {:?}: it must be `auv::Name@version`",
        T::schema_name()
    );
    // The header comes first in every message.
    let value = T::default();
    let base = &value as *const T as usize;
    assert_eq!(
        value.header() as *const Header as usize,
        base,
        "header of {name} must be at offset 0"
    );
}

#[test]
fn header_layout_is_pinned() {
    assert_eq!(size_of::<Header>(), 40);
    assert_eq!(offset_of!(Header, seq), 0);
    assert_eq!(offset_of!(Header, stamp_ns), 8);
    assert_eq!(offset_of!(Header, origin_ns), 16);
    assert_eq!(offset_of!(Header, sent_ns), 24);
    assert_eq!(offset_of!(Header, source), 32);
    assert_eq!(offset_of!(Header, status), 34);
}

#[test]
fn every_message_layout_is_pinned() {
    check::<ImuSample>(128, "ImuSample");
    check::<DvlSample>(88, "DvlSample");
    check::<GpsFix>(128, "GpsFix");
    check::<DepthSample>(64, "DepthSample");
    check::<SonarContacts>(1080, "SonarContacts");
    check::<NavState>(376, "NavState");
    check::<Setpoint>(112, "Setpoint");
    check::<MassShifterState>(80, "MassShifterState");
    check::<ActuatorState>(96, "ActuatorState");
    check::<Health>(624, "Health");
    check::<Command>(136, "Command");
    check::<Abort>(176, "Abort");
    check::<SafetyStatus>(216, "SafetyStatus");
    check::<SafetyOverride>(176, "SafetyOverride");
    check::<MissionPlan>(4144, "MissionPlan");
    check::<StackStatus>(5944, "StackStatus");
    check::<Tick>(64, "Tick");
    check::<SimTruth>(248, "SimTruth");
    check::<SimFault>(64, "SimFault");
    check::<FaultInjection>(104, "FaultInjection");
    check::<ParamTable>(2312, "ParamTable");
    check::<ParamSet>(72, "ParamSet");
}

#[test]
fn topic_table_is_consistent() {
    let mut names: Vec<&str> = topics::ALL.iter().map(|t| t.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), topics::ALL.len(), "topic names must be unique");
    for info in topics::ALL {
        assert!(
            info.qos.history <= info.qos.subscriber_buffer,
            "{}: history exceeds buffer",
            info.name
        );
        assert!(
            info.qos.max_publishers >= 1 && info.qos.max_subscribers >= 4,
            "{}",
            info.name
        );
        struct Name;
        impl topics::TopicVisitor for Name {
            type Output = (&'static str, usize);
            fn visit<T: Message>(self, topic: Topic<T>) -> Self::Output {
                (topic.name, core::mem::size_of::<T>())
            }
        }
        assert_eq!(topics::visit(info.name, Name), Some((info.name, info.size)));
    }
    assert!(topics::visit("no/such/topic", NameOnly).is_none());
    struct NameOnly;
    impl topics::TopicVisitor for NameOnly {
        type Output = ();
        fn visit<T: Message>(self, _topic: Topic<T>) {}
    }
    // The latched topics are the ones a late subscriber must see at once.
    assert_eq!(topics::ABORT.qos.history, 1);
    assert_eq!(topics::STACK_STATUS.qos.history, 1);
    assert_eq!(topics::MISSION_PLAN.qos.history, 1);
}

#[test]
fn messages_print_as_json_with_units_in_field_names() {
    let mut contacts = SonarContacts::default();
    assert!(contacts.push(SonarContact {
        range_m: 12.5,
        bearing_rad: 0.1,
        elevation_rad: 0.0,
        strength: 0.8
    }));
    let json = serde_json::to_value(contacts).unwrap();
    assert_eq!(json["count"], 1);
    assert_eq!(
        json["contacts"].as_array().unwrap().len(),
        1,
        "only the valid contacts are printed"
    );
    assert_eq!(json["contacts"][0]["range_m"], 12.5);

    let mut health = Health {
        service: Name32::new("auv-imu"),
        state: ServiceState::Degraded,
        counter_count: 1,
        ..Health::default()
    };
    health.counters[0] = Counter {
        name: Name16::new("checksum"),
        value: 3,
    };
    let json = serde_json::to_value(health).unwrap();
    assert_eq!(json["service"], "auv-imu");
    assert_eq!(json["state"], "degraded");
    assert_eq!(json["counters"][0]["name"], "checksum");
    assert_eq!(health.counter("checksum"), Some(3));
    assert!(
        json["header"].get("reserved").is_none(),
        "padding is not printed"
    );
}
