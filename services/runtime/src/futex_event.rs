//! The bus's wake-up: an iceoryx2 event building block whose trigger is a futex word in the
//! listener's shared memory ([`FutexEvent`]).
//!
//! iceoryx2 0.10 ships two inter-process triggers. Its default wakes a listener through a Unix
//! datagram socket: every notification is a `sendto` (a socket buffer allocated in the
//! kernel), and the woken side polls the socket and drains it with `recvfrom` until it is empty.
//! Its semaphore trigger is a futex underneath, but it waits with a time-out by polling (spin,
//! yield, then sleep in steps), which a loop that must also wake for its deadline cannot use.
//! This trigger keeps iceoryx2's event management (the listener's shared state, the counting
//! bit set of event ids, the notification state) and replaces only the wake itself:
//!
//! - a notifier adds one to the word and, only if the listener is asleep or about to sleep,
//!   calls `FUTEX_WAKE` (one system call, nothing allocated);
//! - the listener sleeps in `FUTEX_WAIT` on the word with a relative time-out on the monotonic
//!   clock, and returns when the word moved since it last looked.
//!
//! The word and the sleeping flag are sequentially consistent atomics: either the notifier sees
//! the flag and wakes, or the listener sees the new count before it sleeps, so no wake-up is
//! lost. `FUTEX_WAIT` returns early if the word already moved.
//!
//! A termination signal cuts the wait short (`EINTR`: the runtime's handlers have no
//! `SA_RESTART`), reported as [`ListenerWaitError::InterruptSignal`]; helper threads block the
//! termination signals (`shutdown::spawn_helper`), so a signal sent to the process reaches the
//! loop's thread. If it lands between a loop's shutdown check and its wait, the wait lasts until
//! its time-out: the loops bound it by their deadline and the health period.
//!
//! The listener has no file descriptor, so it cannot be polled with other descriptors (iceoryx2's
//! `WaitSet` cannot attach it either): a process that waits on several sources waits on one and
//! looks at the others each turn, as the launcher does.
//!
//! `auv-bench ipc` measures it against the bare futex and pipe wakes and against iceoryx2's two
//! own triggers, in the same run.

use core::mem::MaybeUninit;
use core::ptr::NonNull;
use core::sync::atomic::{AtomicU32, Ordering};
use core::time::Duration;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_bb_lock_free::mpmc::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_cal::dynamic_storage::posix_shared_memory;
use iceoryx2_cal::event::FileName;
use iceoryx2_cal::event::Path;
use iceoryx2_cal::event::common::EventImpl;
use iceoryx2_cal::event::trigger::{Configuration, HandlerInterface, State, WaiterInterface};
use iceoryx2_cal::event::{
    ListenerCreateError, ListenerWaitError, NotifierNotifyError, NotifierOpenError,
};
use iceoryx2_cal::named_concept::{NamedConceptPathHintRemoveError, NamedConceptRemoveError};

/// The trigger's state in the listener's shared memory.
#[derive(Debug)]
#[repr(C)]
pub struct FutexMgmt {
    /// Moves by one with every notification that reaches the trigger.
    word: AtomicU32,
    /// Non-zero while the listener sleeps or is about to: only then does a notifier wake it.
    sleeping: AtomicU32,
}

// SAFETY: two plain 32-bit atomics, the same layout in every process; no pointers.
unsafe impl ZeroCopySend for FutexMgmt {}

type EventState = RelocatableCountingBitSet;
type Storage = posix_shared_memory::Storage<State<EventState, FutexMgmt>>;

/// The bus's event concept (`BusService::Event`): iceoryx2's event management with the futex
/// trigger of this module.
pub type FutexEvent = EventImpl<EventState, FutexMgmt, Storage, FutexNotifier, FutexWaiter>;

/// The futex word of a trigger, mapped in this process.
fn mgmt<'a>(pointer: *const FutexMgmt) -> &'a FutexMgmt {
    // SAFETY: the pointer is into the trigger's shared memory, which the event port that owns
    // this handle keeps mapped for as long as the handle lives (iceoryx2 keeps storage and
    // handle together, as with its semaphore trigger).
    unsafe { &*pointer }
}

/// The notifying side of one listener's trigger.
#[derive(Debug)]
pub struct FutexNotifier {
    mgmt: *const FutexMgmt,
}

// SAFETY: the handle only reaches shared atomics through the pointer.
unsafe impl Send for FutexNotifier {}
// SAFETY: as above; every access is atomic.
unsafe impl Sync for FutexNotifier {}

impl Abandonable for FutexNotifier {
    unsafe fn abandon_in_place(_this: NonNull<Self>) {}
}

impl HandlerInterface<EventState, FutexMgmt, Storage> for FutexNotifier {
    fn open(
        _name: &FileName,
        _config: &Configuration,
        mgmt: &FutexMgmt,
    ) -> Result<Self, NotifierOpenError> {
        Ok(Self { mgmt })
    }

    fn notify(&self) -> Result<(), NotifierNotifyError> {
        let mgmt = mgmt(self.mgmt);
        mgmt.word.fetch_add(1, Ordering::SeqCst);
        if mgmt.sleeping.load(Ordering::SeqCst) != 0 {
            futex_wake(&mgmt.word);
        }
        Ok(())
    }
}

/// The listening side: the trigger's owner.
#[derive(Debug)]
pub struct FutexWaiter {
    mgmt: *const FutexMgmt,
    /// The word's value when this listener last took its notifications.
    seen: AtomicU32,
}

// SAFETY: the waiter only reaches shared atomics through the pointer.
unsafe impl Send for FutexWaiter {}
// SAFETY: as above; every access is atomic.
unsafe impl Sync for FutexWaiter {}

impl Abandonable for FutexWaiter {
    unsafe fn abandon_in_place(_this: NonNull<Self>) {}
}

impl FutexWaiter {
    /// Sleeps until the word moves past `seen` or `timeout` passes (`None`: no time-out).
    fn wait(&self, timeout: Option<Duration>) -> Result<(), ListenerWaitError> {
        let mgmt = mgmt(self.mgmt);
        let seen = self.seen.load(Ordering::Relaxed);
        mgmt.sleeping.store(1, Ordering::SeqCst);
        let result = if mgmt.word.load(Ordering::SeqCst) != seen {
            Ok(())
        } else {
            futex_wait(&mgmt.word, seen, timeout)
        };
        mgmt.sleeping.store(0, Ordering::SeqCst);
        result
    }
}

impl WaiterInterface<EventState, FutexMgmt, Storage> for FutexWaiter {
    const IS_FILE_DESCRIPTOR_BASED: bool = false;

    /// Nothing outside the listener's shared memory, which iceoryx2 removes itself.
    unsafe fn remove(
        _name: &FileName,
        _config: &Configuration,
    ) -> Result<bool, NamedConceptRemoveError> {
        Ok(true)
    }

    fn remove_path_hint(_value: &Path) -> Result<(), NamedConceptPathHintRemoveError> {
        Ok(())
    }

    fn create(
        _name: &FileName,
        _config: &Configuration,
        mgmt: &mut MaybeUninit<FutexMgmt>,
    ) -> Result<Self, ListenerCreateError> {
        let mgmt = mgmt.write(FutexMgmt {
            word: AtomicU32::new(0),
            sleeping: AtomicU32::new(0),
        });
        Ok(Self {
            mgmt,
            seen: AtomicU32::new(0),
        })
    }

    fn try_wait(&self) -> Result<(), ListenerWaitError> {
        Ok(())
    }

    fn timed_wait(&self, timeout: Duration) -> Result<(), ListenerWaitError> {
        self.wait(Some(timeout))
    }

    fn blocking_wait(&self) -> Result<(), ListenerWaitError> {
        self.wait(None)
    }

    /// Takes every notification so far: the next wait sleeps until a new one.
    fn empty_buffer(&self) -> Result<(), ListenerWaitError> {
        let word = mgmt(self.mgmt).word.load(Ordering::SeqCst);
        self.seen.store(word, Ordering::Relaxed);
        Ok(())
    }
}

/// `FUTEX_WAIT` while `word` holds `value` (not private: the word is shared between
/// processes), for at most `timeout`. A wake, a time-out and a word that had already moved are
/// all a normal return; a signal is [`ListenerWaitError::InterruptSignal`].
fn futex_wait(
    word: &AtomicU32,
    value: u32,
    timeout: Option<Duration>,
) -> Result<(), ListenerWaitError> {
    let relative = timeout.map(|t| libc::timespec {
        tv_sec: t.as_secs().min(libc::time_t::MAX as u64) as libc::time_t,
        tv_nsec: t.subsec_nanos() as libc::c_long,
    });
    let timeout_ptr = relative
        .as_ref()
        .map_or(core::ptr::null(), |t| t as *const libc::timespec);
    // SAFETY: a futex wait on a valid, aligned u32 with a valid (or null) relative timespec.
    let rc = unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAIT,
            value,
            timeout_ptr,
        )
    };
    if rc == 0 {
        return Ok(());
    }
    match std::io::Error::last_os_error().raw_os_error() {
        Some(libc::EAGAIN) | Some(libc::ETIMEDOUT) => Ok(()),
        Some(libc::EINTR) => Err(ListenerWaitError::InterruptSignal),
        _ => Err(ListenerWaitError::InternalFailure),
    }
}

/// `FUTEX_WAKE` of the (one) listener sleeping on `word`.
fn futex_wake(word: &AtomicU32) {
    // SAFETY: a futex wake on a valid, aligned u32; waking nobody is harmless.
    unsafe { libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAKE, 1) };
}
