//! Software prefetch: asking for a cache line ahead of its use, so that rays marched in turns
//! ([`super::batch`]) wait for their cache misses together rather than one after another.
//!
//! A hint only: it reads nothing into the program, cannot fault and changes no value; on targets
//! without an instruction for it, it does nothing.

/// Bytes per cache line on the CPUs we run on.
const LINE: usize = 64;

/// Prefetches every cache line `item` covers.
#[inline(always)]
pub(crate) fn prefetch<T>(item: &T) {
    let start = (item as *const T).cast::<u8>();
    let size = std::mem::size_of::<T>().max(1);
    let first = start as usize / LINE;
    let last = (start as usize + size - 1) / LINE;
    for line in first..=last {
        line_at(start.wrapping_add(line * LINE - first * LINE));
    }
}

/// Prefetches the cache line holding `at`.
#[inline(always)]
fn line_at(at: *const u8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `_mm_prefetch` needs SSE, which every x86-64 CPU has, and it never dereferences its
    // pointer in the program's sense: an address that is not mapped is ignored, not a fault.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(at.cast())
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = at;
}
