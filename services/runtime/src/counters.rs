//! A service's health counters declared on a type, so that each name is written once, every
//! counter is registered at start, and a set that does not fit in a health report is a
//! compile error instead of counters dropped at run time.
//!
//! ```ignore
//! auv_runtime::counters! {
//!     /// The actuators' counters.
//!     pub enum ActuatorCounter {
//!         SetpointStale = "setpoint_stale",
//!         Rejected = "rejected",
//!     }
//! }
//! let counters = service.counters::<ActuatorCounter>();
//! cycle.status.count(counters[ActuatorCounter::Rejected]);
//! ```

use crate::service::CounterId;
use std::marker::PhantomData;

/// Counters the runtime registers itself in a service's report (`heap_allocs`, `prewakes`,
/// `prewake_missed`): a declared set leaves room for them.
pub const RUNTIME_COUNTERS: usize = 3;

/// The most counters a service may declare: what a `Health` report holds, less the runtime's.
pub const MAX_DECLARED: usize = ipc_types::Health::MAX_COUNTERS - RUNTIME_COUNTERS;

/// A set of counters, one per variant of an enum ([`counters!`](crate::counters)).
pub trait CounterSet: Copy + 'static {
    /// Each variant's name in the health report, in declaration order.
    const NAMES: &'static [&'static str];
    /// The variant's place in [`Self::NAMES`].
    fn index(self) -> usize;
}

/// The registered ids of a [`CounterSet`]: `counters[Variant]` is its [`CounterId`].
#[derive(Debug, Clone, Copy)]
pub struct Counters<C: CounterSet> {
    ids: [CounterId; MAX_DECLARED],
    _set: PhantomData<C>,
}

impl<C: CounterSet> Counters<C> {
    pub(crate) fn new(ids: [CounterId; MAX_DECLARED]) -> Self {
        Self {
            ids,
            _set: PhantomData,
        }
    }
}

impl<C: CounterSet> std::ops::Index<C> for Counters<C> {
    type Output = CounterId;

    fn index(&self, counter: C) -> &CounterId {
        &self.ids[counter.index()]
    }
}

/// Declares an enum of counters and its [`CounterSet`]; more than [`MAX_DECLARED`] variants
/// do not compile.
#[macro_export]
macro_rules! counters {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident = $label:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        $vis enum $name {
            $( $(#[$vmeta])* $variant ),+
        }

        impl $crate::counters::CounterSet for $name {
            const NAMES: &'static [&'static str] = &[$($label),+];
            fn index(self) -> usize {
                self as usize
            }
        }

        const _: () = assert!(
            <$name as $crate::counters::CounterSet>::NAMES.len()
                <= $crate::counters::MAX_DECLARED,
            "more counters than a health report holds beside the runtime's"
        );
    };
}
