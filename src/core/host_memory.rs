//! Host allocator tuning for the CPU backend's per-op output buffers.
//!
//! Every CPU op allocates its output. glibc serves large blocks with fresh `mmap`s and returns
//! them with `munmap` on free, so each inference page-faults (and the kernel zeroes) every output
//! page again, and the unmaps interrupt the other threads to flush their TLBs: about an eighth of
//! the CPU grasp net's time. [`keep_freed_memory`] makes glibc keep freed memory for reuse instead.

/// Raises glibc's mmap threshold to its maximum (32 MiB) and turns off heap trimming, so that
/// freed op buffers are reused rather than handed back to the kernel. Does nothing with other C
/// libraries. Call once at start-up, before the threads start; the cost is that the process keeps
/// its peak heap.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn mallopt(param: i32, value: i32) -> i32;
        }
        const M_TRIM_THRESHOLD: i32 = -1;
        const M_MMAP_THRESHOLD: i32 = -3;
        // SAFETY: mallopt only changes allocator parameters; both values are in range.
        unsafe {
            mallopt(M_MMAP_THRESHOLD, 32 << 20);
            mallopt(M_TRIM_THRESHOLD, i32::MAX);
        }
    }
}
