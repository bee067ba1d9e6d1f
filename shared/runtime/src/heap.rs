//! Keep freed heap memory in the process (glibc malloc). By default glibc hands memory back to
//! the kernel when the top of the heap grows past 128 kB free and serves blocks of 128 kB or more
//! by mmap, so a stage whose per-sample work allocates and frees (tract does) pays page faults and
//! munmap calls on some samples: measured here, the shipped model's single-sample p99 in tract went
//! from about 95 µs to about 42 µs with this setting (bench/onnx/run.sh). The stages' heaps are
//! small (a few MB), so keeping them costs nothing.

/// Never trim the heap and never serve an allocation by mmap below 64 MiB. Process-wide; call it
/// once at start. Returns whether glibc accepted both settings (other C libraries: false).
pub fn retain_freed_memory() -> bool {
    const LIMIT: libc::c_int = 64 << 20;
    // SAFETY: mallopt only changes malloc tunables; no memory is touched.
    #[cfg(target_env = "gnu")]
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, LIMIT) == 1
            && libc::mallopt(libc::M_MMAP_THRESHOLD, LIMIT) == 1
            && libc::mallopt(libc::M_TOP_PAD, 16 << 20) == 1
    }
    #[cfg(not(target_env = "gnu"))]
    {
        let _ = LIMIT;
        false
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn glibc_accepts_the_settings() {
        assert!(super::retain_freed_memory());
    }
}
