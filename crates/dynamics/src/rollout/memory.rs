//! Output buffers of rollouts.
//!
//! A stored batch trajectory is large (B = 8192, N = 1000: 787 MB) and written once. Fresh
//! memory is mapped lazily by the kernel, one 4 KiB page fault at a time, and those faults
//! (page zeroing plus a lock that the threads share) cost more than the integration itself. On
//! Linux, buffers of 4 MiB or more are therefore advised to be backed by transparent huge pages
//! (`madvise(MADV_HUGEPAGE)`, honoured when THP is `always` or `madvise`), which cuts the faults
//! 512-fold. Elsewhere, or when the advice is refused, this is a plain zeroed `Vec`.

use crate::error::{Error, Result};

/// A zeroed buffer of `batch * samples * 12` doubles, or an error naming `steps` when that size
/// overflows or cannot be allocated (instead of aborting the process).
pub fn zeroed(batch: usize, samples: usize) -> Result<Vec<f64>> {
    let too_big = |what: String| {
        Error::invalid(
            "steps",
            "a rollout whose output fits in memory (keep fewer samples with record_every or record='final')",
            what,
        )
    };
    let len = batch
        .checked_mul(samples)
        .and_then(|x| x.checked_mul(12))
        .ok_or_else(|| too_big(format!("{batch} x {samples} samples of 12 doubles")))?;
    if len == 0 {
        return Ok(Vec::new());
    }
    let layout =
        std::alloc::Layout::array::<f64>(len).map_err(|_| too_big(format!("{len} doubles")))?;
    // SAFETY: `layout` has a non-zero size. `alloc_zeroed` returns either null or memory valid
    // for `len` doubles, all bits zero (which is 0.0), allocated by the global allocator with
    // exactly the layout `Vec<f64>` uses for capacity `len`. Zeroed memory from the allocator
    // stays untouched (lazily mapped), which keeps the huge-page advice below effective.
    let v = unsafe {
        let ptr = std::alloc::alloc_zeroed(layout) as *mut f64;
        if ptr.is_null() {
            return Err(too_big(format!("{} bytes (allocation failed)", len * 8)));
        }
        Vec::from_raw_parts(ptr, len, len)
    };
    #[cfg(target_os = "linux")]
    advise_huge_pages(&v);
    Ok(v)
}

#[cfg(target_os = "linux")]
fn advise_huge_pages(v: &[f64]) {
    const HUGE: usize = 2 << 20;
    let bytes = std::mem::size_of_val(v);
    if bytes < 2 * HUGE {
        return;
    }
    let start = v.as_ptr() as usize;
    let first = start.next_multiple_of(HUGE);
    let end = (start + bytes) / HUGE * HUGE;
    if end > first {
        // SAFETY: [first, end) lies inside `v`'s allocation; MADV_HUGEPAGE only changes how the
        // kernel backs the pages (their contents stay zero), and a failure is harmless.
        unsafe {
            libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE);
        }
    }
}
