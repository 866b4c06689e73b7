//! A declared counter set: registered at once in its order, each variant counting its own
//! counter under its own name.

use auv_runtime::{CommonArgs, Service};

auv_runtime::counters! {
    /// A test's counters.
    enum TestCounter {
        First = "first",
        Second = "second",
        Third = "third",
    }
}

#[test]
fn a_declared_set_registers_every_name_and_counts_by_variant() {
    let domain = format!("counters{}", std::process::id());
    let args = CommonArgs::for_domain("counters", &domain);
    let mut service = Service::start("counters", &args).unwrap();
    let counters = service.counters::<TestCounter>();
    // Registering a name again gives its id: each variant holds its own name's counter.
    assert_eq!(service.counter("second"), counters[TestCounter::Second]);
    assert_eq!(service.counter("third"), counters[TestCounter::Third]);
    assert_ne!(counters[TestCounter::First], counters[TestCounter::Second]);
    let status = service.status_mut();
    status.count(counters[TestCounter::Second]);
    status.count(counters[TestCounter::Second]);
    status.count(counters[TestCounter::Third]);
    assert_eq!(
        [
            status.get(counters[TestCounter::First]),
            status.get(counters[TestCounter::Second]),
            status.get(counters[TestCounter::Third]),
        ],
        [0, 2, 1]
    );
}
