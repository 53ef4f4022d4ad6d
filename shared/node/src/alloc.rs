//! A counting global allocator. Services install it so a test can check
//! that their loops allocate nothing per cycle once started: an allocation
//! in a control loop is a latency spike waiting to happen.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

/// The system allocator, counting every allocation and reallocation.
pub struct CountingAllocator;

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

static IN_IPC: AtomicU64 = AtomicU64::new(0);

/// Allocations so far in this process (0 unless [`CountingAllocator`] is
/// the global allocator).
pub fn allocations() -> u64 {
    ALLOCATIONS.load(Ordering::Relaxed)
}

/// Runs `f` (an iceoryx2 publish or notify) and books what it allocates apart:
/// iceoryx2 0.10 allocates a small shared state per published sample
/// (`shared/msgs/tests/no_allocation.rs`), which the loops cannot avoid
/// and the audit reports separately from their own.
pub fn in_ipc<T>(f: impl FnOnce() -> T) -> T {
    let before = allocations();
    let out = f();
    IN_IPC.fetch_add(allocations() - before, Ordering::Relaxed);
    out
}

/// Allocations made inside [`in_ipc`] so far.
pub fn ipc_allocations() -> u64 {
    IN_IPC.load(Ordering::Relaxed)
}

/// Counts what a loop allocates inside its cycles after the first
/// `warmup` ones: its own allocations, and iceoryx2's apart (see
/// [`in_ipc`]). A wait that ends without a cycle (the board silent) is not
/// a cycle. Logs the totals when the loop ends.
#[derive(Debug, Clone, Default)]
pub struct AllocationAudit {
    warmup: u64,
    cycles: u64,
    begun: Option<(u64, u64)>,
    result: AuditResult,
}

impl AllocationAudit {
    pub fn new(warmup_cycles: u64) -> Self {
        Self {
            warmup: warmup_cycles,
            ..Self::default()
        }
    }

    /// A cycle may start here.
    pub fn begin(&mut self) {
        self.begun = Some((allocations(), ipc_allocations()));
    }

    /// The cycle begun last ended, having published `published` samples.
    pub fn end(&mut self, published: u64) {
        let Some((total, ipc)) = self.begun.take() else {
            return;
        };
        self.cycles += 1;
        if self.cycles <= self.warmup {
            return;
        }
        let ipc = ipc_allocations() - ipc;
        let r = &mut self.result;
        r.steady_cycles += 1;
        r.ipc += ipc;
        r.own += allocations() - total - ipc;
        r.published += published;
    }

    /// The pass begun last ran no cycle (its wait timed out): not counted.
    pub fn cancel(&mut self) {
        self.begun = None;
    }

    pub fn result(&self) -> AuditResult {
        self.result
    }

    /// Logs `allocation audit steady_cycles=N own=K ipc=I published=P`,
    /// when the process counts its allocations at all.
    pub fn log(&self) {
        if allocations() == 0 {
            return; // no `CountingAllocator`: nothing was counted
        }
        let r = self.result;
        tracing::info!(
            steady_cycles = r.steady_cycles,
            own = r.own,
            ipc = r.ipc,
            published = r.published,
            "allocation audit"
        );
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AuditResult {
    pub steady_cycles: u64,
    pub own: u64,
    pub ipc: u64,
    pub published: u64,
}
