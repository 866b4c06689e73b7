//! The iceoryx2 service variant the bus runs on: [`BusService`].
//!
//! It is iceoryx2's `ipc::Service` with the same shared-memory, connection and monitoring
//! building blocks (so its services are the same files and ports as `ipc::Service`'s, and
//! `iox2` tools see them), with two changes:
//!
//! - iceoryx2 0.10 keeps a reference-counted handle to the publisher's state with every loaned
//!   sample, and `ipc::Service` makes that handle an `Rc::new`: one heap allocation per publish,
//!   freed when the sample is sent. [`PooledRc`] is the same single-threaded handle, but its
//!   blocks come from a per-thread free list: the first publishes of a thread allocate them,
//!   every later publish reuses one. A flight loop therefore touches the heap allocator not at
//!   all in steady state (`tests/zero_alloc.rs`).
//! - The event wakes a listener through a futex word in shared memory
//!   ([`crate::futex_event`]) instead of a Unix datagram socket.

use core::fmt::{self, Debug};
use core::marker::PhantomData;
use core::ops::Deref;
use core::ptr::NonNull;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_bb_lock_free::mpmc::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_cal::arc_sync_policy::{ArcSyncPolicy, ArcSyncPolicyCreationError, LockGuard};
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::{
    bag, dynamic_storage, hash, monitoring, reactor, resizable_shared_memory, serialize,
    shared_memory, static_storage, zero_copy_connection,
};
use std::alloc::{Layout, alloc, dealloc};
use std::cell::{Cell, RefCell};

/// `ipc::Service` with its per-sample handles taken from a per-thread pool and a futex event
/// (see the module documentation). Ports of this service, like `ipc::Service`'s, stay on the thread that made
/// them.
pub type BusService = BusServiceWith<crate::futex_event::FutexEvent>;

/// The bus's service variant with the event building block `E`: [`BusService`] with the
/// futex event; `auv-bench ipc` measures it with iceoryx2's own events, every other building
/// block the same.
pub struct BusServiceWith<E> {
    _event: PhantomData<E>,
}

impl<E> Debug for BusServiceWith<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("BusServiceWith")
    }
}

impl<E> Clone for BusServiceWith<E> {
    fn clone(&self) -> Self {
        Self {
            _event: PhantomData,
        }
    }
}

impl<E> iceoryx2::service::Service for BusServiceWith<E>
where
    E: iceoryx2_cal::event::Event<RelocatableCountingBitSet> + Send + Sync + 'static,
{
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    type Event = E;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = PooledRc<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl<E> iceoryx2::service::internal::ServiceInternal<BusServiceWith<E>> for BusServiceWith<E> where
    E: iceoryx2_cal::event::Event<RelocatableCountingBitSet> + Send + Sync + 'static
{
}

/// How many block sizes a thread's pool keeps. A publisher needs one; a process with more
/// distinct sizes than this frees the extra sizes' blocks to the allocator instead of pooling
/// them.
const POOL_SIZE_CLASSES: usize = 8;

/// Free blocks of one layout, linked through their first word.
#[derive(Clone, Copy)]
struct FreeList {
    layout: Option<Layout>,
    head: *mut u8,
}

/// A thread's free blocks, by layout. Blocks go back to the allocator when the thread ends.
struct BlockPool {
    lists: [FreeList; POOL_SIZE_CLASSES],
}

impl BlockPool {
    const fn new() -> Self {
        Self {
            lists: [FreeList {
                layout: None,
                head: core::ptr::null_mut(),
            }; POOL_SIZE_CLASSES],
        }
    }

    /// A free block of `layout`, if the pool holds one.
    fn take(&mut self, layout: Layout) -> Option<NonNull<u8>> {
        let list = self.lists.iter_mut().find(|l| l.layout == Some(layout))?;
        let block = NonNull::new(list.head)?;
        // SAFETY: every block on the list was pushed by `give`, which wrote the next pointer
        // into its first word; blocks are at least pointer-sized and pointer-aligned.
        list.head = unsafe { block.as_ptr().cast::<*mut u8>().read() };
        Some(block)
    }

    /// Keeps `block` for reuse; hands it back when no size class is free for its layout.
    fn give(&mut self, block: NonNull<u8>, layout: Layout) -> Result<(), NonNull<u8>> {
        let index = match self.lists.iter().position(|l| l.layout == Some(layout)) {
            Some(index) => index,
            None => {
                let free = self
                    .lists
                    .iter()
                    .position(|l| l.layout.is_none())
                    .ok_or(block)?;
                self.lists[free].layout = Some(layout);
                free
            }
        };
        let list = &mut self.lists[index];
        // SAFETY: the block is at least pointer-sized and pointer-aligned (`slot_layout`) and no
        // longer holds a value.
        unsafe { block.as_ptr().cast::<*mut u8>().write(list.head) };
        list.head = block.as_ptr();
        Ok(())
    }
}

impl Drop for BlockPool {
    fn drop(&mut self) {
        for list in &mut self.lists {
            let Some(layout) = list.layout else { continue };
            while let Some(block) = NonNull::new(list.head) {
                // SAFETY: as in `take`; each block was allocated with `layout`.
                unsafe {
                    list.head = block.as_ptr().cast::<*mut u8>().read();
                    dealloc(block.as_ptr(), layout);
                }
            }
        }
    }
}

thread_local! {
    static POOL: RefCell<BlockPool> = const { RefCell::new(BlockPool::new()) };
}

/// The heap block behind a [`PooledRc`]: the count and the value.
struct Slot<T> {
    strong: Cell<usize>,
    value: T,
}

fn slot_layout<T>() -> Layout {
    let layout = Layout::new::<Slot<T>>();
    // `strong` makes a slot at least one word, so a free block can hold the list's link.
    debug_assert!(layout.size() >= size_of::<*mut u8>());
    debug_assert!(layout.align() >= align_of::<*mut u8>());
    layout
}

/// A single-threaded reference-counted handle, like `Rc<T>`, whose block comes from (and goes
/// back to) the current thread's pool. Neither `Send` nor `Sync`: the count is not atomic and the
/// pool is per thread.
pub struct PooledRc<T> {
    slot: NonNull<Slot<T>>,
    _owns: PhantomData<Slot<T>>,
}

impl<T> PooledRc<T> {
    fn slot(&self) -> &Slot<T> {
        // SAFETY: the slot lives while any handle to it does.
        unsafe { self.slot.as_ref() }
    }

    /// Handles to this value, this one included.
    pub fn strong_count(&self) -> usize {
        self.slot().strong.get()
    }

    fn new_in_pool(value: T) -> Result<Self, ArcSyncPolicyCreationError> {
        let layout = slot_layout::<T>();
        let block = POOL
            .try_with(|pool| pool.borrow_mut().take(layout))
            .ok()
            .flatten()
            .or_else(|| {
                // SAFETY: the layout is non-zero-sized (it holds the count).
                NonNull::new(unsafe { alloc(layout) })
            })
            .ok_or(ArcSyncPolicyCreationError::InsufficientResources)?;
        let slot = block.cast::<Slot<T>>();
        // SAFETY: the block is fresh or free, of `Slot<T>`'s layout.
        unsafe {
            slot.as_ptr().write(Slot {
                strong: Cell::new(1),
                value,
            })
        };
        Ok(Self {
            slot,
            _owns: PhantomData,
        })
    }

    /// Returns the slot's block to the pool (or to the allocator). The value must have been
    /// dropped or abandoned already.
    unsafe fn release_block(slot: NonNull<Slot<T>>) {
        let layout = slot_layout::<T>();
        let block = slot.cast::<u8>();
        let kept = POOL
            .try_with(|pool| pool.borrow_mut().give(block, layout).is_ok())
            .unwrap_or(false);
        if !kept {
            // SAFETY: allocated with this layout, by `new_in_pool` or by the pool.
            unsafe { dealloc(block.as_ptr(), layout) };
        }
    }
}

impl<T> Clone for PooledRc<T> {
    fn clone(&self) -> Self {
        let strong = &self.slot().strong;
        strong.set(strong.get() + 1);
        Self {
            slot: self.slot,
            _owns: PhantomData,
        }
    }
}

impl<T> Drop for PooledRc<T> {
    fn drop(&mut self) {
        let strong = &self.slot().strong;
        let left = strong.get() - 1;
        strong.set(left);
        if left == 0 {
            // SAFETY: this was the last handle: drop the value, then free the block.
            unsafe {
                core::ptr::drop_in_place(&raw mut (*self.slot.as_ptr()).value);
                Self::release_block(self.slot);
            }
        }
    }
}

impl<T: Debug> Debug for PooledRc<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PooledRc")
            .field("strong", &self.strong_count())
            .field("value", &self.slot().value)
            .finish()
    }
}

impl<T: Send + Debug + Abandonable> Abandonable for PooledRc<T> {
    /// As iceoryx2's own single-threaded policy: the last handle abandons the value (and its
    /// block is not reused); any other handle is just dropped.
    unsafe fn abandon_in_place(this: NonNull<Self>) {
        // SAFETY: `this` points to a valid handle (the trait's contract).
        let handle = unsafe { this.as_ref() };
        if handle.strong_count() == 1 {
            let value = unsafe { &raw mut (*handle.slot.as_ptr()).value };
            // SAFETY: the value is valid and no other handle sees it.
            unsafe { T::abandon_in_place(NonNull::new_unchecked(value)) };
        } else {
            // SAFETY: the caller forgets `this` after abandoning it.
            unsafe { core::ptr::drop_in_place(this.as_ptr()) };
        }
    }
}

/// Access to a [`PooledRc`]'s value; there is nothing to lock on one thread.
pub struct PooledGuard<'parent, T> {
    value: &'parent T,
}

impl<T> Deref for PooledGuard<'_, T> {
    type Target = T;

    fn deref(&self) -> &T {
        self.value
    }
}

impl<'parent, T: Send + Debug + Abandonable> LockGuard<'parent, T> for PooledGuard<'parent, T> {}

impl<T: Send + Debug + Abandonable> ArcSyncPolicy<T> for PooledRc<T> {
    type LockGuard<'parent>
        = PooledGuard<'parent, T>
    where
        Self: 'parent,
        T: 'parent;

    fn new(value: T) -> Result<Self, ArcSyncPolicyCreationError> {
        Self::new_in_pool(value)
    }

    fn lock(&self) -> Self::LockGuard<'_> {
        PooledGuard {
            value: &self.slot().value,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicU32, Ordering};

    /// Counts its drops (`Send`, as the policy's values must be).
    #[derive(Debug)]
    struct Counted(Arc<AtomicU32>);

    impl Drop for Counted {
        fn drop(&mut self) {
            self.0.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn drops(counter: &Arc<AtomicU32>) -> u32 {
        counter.load(Ordering::Relaxed)
    }

    impl Abandonable for Counted {
        unsafe fn abandon_in_place(_this: NonNull<Self>) {}
    }

    #[test]
    fn the_value_is_dropped_once_when_the_last_handle_goes() {
        let counter = Arc::new(AtomicU32::new(0));
        let first = <PooledRc<Counted> as ArcSyncPolicy<_>>::new(Counted(counter.clone())).unwrap();
        let second = first.clone();
        assert_eq!(first.strong_count(), 2);
        drop(first);
        assert_eq!(drops(&counter), 0);
        assert_eq!(second.strong_count(), 1);
        assert!(Arc::ptr_eq(&second.lock().0, &counter));
        drop(second);
        assert_eq!(drops(&counter), 1);
    }

    #[test]
    fn a_freed_block_is_reused_by_the_next_handle() {
        let counter = Arc::new(AtomicU32::new(0));
        let first = <PooledRc<Counted> as ArcSyncPolicy<_>>::new(Counted(counter.clone())).unwrap();
        let first_block = first.slot.as_ptr() as usize;
        drop(first);
        let second =
            <PooledRc<Counted> as ArcSyncPolicy<_>>::new(Counted(counter.clone())).unwrap();
        assert_eq!(second.slot.as_ptr() as usize, first_block);
        // Two live handles need two blocks.
        let third = <PooledRc<Counted> as ArcSyncPolicy<_>>::new(Counted(counter.clone())).unwrap();
        assert_ne!(third.slot.as_ptr() as usize, first_block);
        drop((second, third));
        assert_eq!(drops(&counter), 3);
    }

    #[test]
    fn more_block_sizes_than_classes_go_back_to_the_allocator() {
        let mut pool = BlockPool::new();
        let layouts: Vec<Layout> = (1..=POOL_SIZE_CLASSES + 1)
            .map(|words| Layout::from_size_align(words * 8, 8).unwrap())
            .collect();
        for (index, layout) in layouts.iter().enumerate() {
            let block = NonNull::new(unsafe { alloc(*layout) }).unwrap();
            let result = pool.give(block, *layout);
            if index < POOL_SIZE_CLASSES {
                assert!(result.is_ok());
            } else {
                let returned = result.unwrap_err();
                unsafe { dealloc(returned.as_ptr(), *layout) };
            }
        }
        for layout in &layouts[..POOL_SIZE_CLASSES] {
            let block = pool.take(*layout).unwrap();
            assert!(pool.take(*layout).is_none());
            pool.give(block, *layout).unwrap();
        }
    }
}
