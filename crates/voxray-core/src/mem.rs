//! Large buffers for voxels. A 256³ volume is 4096 pages of 4 KiB: faulting
//! them in one by one costs as much as reading the file from the page cache.
//! Like numpy, voxray asks Linux for transparent huge pages on buffers of
//! 4 MiB and more before they are first written; elsewhere this is a no-op.

/// Buffers at least this large get the huge-page hint.
#[cfg(target_os = "linux")]
const HUGE: usize = 4 << 20;

/// Hints that `v`'s allocation (not yet written) should use huge pages.
pub(crate) fn advise_huge<T>(v: &mut Vec<T>) {
    #[cfg(target_os = "linux")]
    {
        let bytes = v.capacity().saturating_mul(std::mem::size_of::<T>());
        if bytes < HUGE {
            return;
        }
        const PAGE: usize = 4096;
        let start = v.as_mut_ptr() as usize;
        let first = start.div_ceil(PAGE) * PAGE;
        let end = (start + bytes) / PAGE * PAGE;
        if end > first {
            // SAFETY: madvise with MADV_HUGEPAGE changes no contents and no
            // permissions; the range is page-aligned and inside `v`'s
            // allocation. A refusal (EINVAL where THP is off) is harmless.
            unsafe {
                libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = v;
}

/// An empty `Vec<u8>` with room for `n` bytes, hinted for huge pages.
pub(crate) fn byte_buffer(n: usize) -> Vec<u8> {
    let mut v = Vec::with_capacity(n);
    advise_huge(&mut v);
    v
}

/// `n` zeroed values (calloc'd, so untouched), hinted for huge pages.
pub(crate) fn zeroed_vec<T: bytemuck::Zeroable + Clone>(n: usize) -> Vec<T> {
    let mut v = vec![T::zeroed(); n];
    advise_huge(&mut v);
    v
}
