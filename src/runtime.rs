//! Process-wide settings for a run that lasts: glibc's allocator keeps an arena per thread that
//! allocates, and memory freed in one thread and allocated again in another (rerun's batcher and file
//! writer, the image-stage workers) spreads over all of them, so the resident memory of a long
//! recording creeps up by a fifth over an hour although nothing is kept. Two arenas keep it flat at
//! no measurable cost. Call it first thing in `main`.

/// Limits glibc's malloc to two arenas (a no-op elsewhere).
pub fn limit_malloc_arenas() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets a tuning value of the allocator; called before other threads start.
    unsafe {
        libc::mallopt(libc::M_ARENA_MAX, 2);
    }
}
