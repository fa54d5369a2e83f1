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

/// Gives the heap's free pages back to the system (glibc's `malloc_trim`; a no-op elsewhere). For the
/// moment a large structure was dropped: glibc keeps freed memory inside its arenas, so a long-running
/// process that swaps one large structure for another (a simulated conveyor's next stretch of scene)
/// would otherwise keep the old one's pages.
pub fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only returns free pages to the system; it is thread-safe.
    unsafe {
        libc::malloc_trim(0);
    }
}
