//! glibc malloc settings for the trainer's allocation pattern, set once at start-up.
//!
//! A training step allocates and frees thousands of tensors of a few KiB to tens of MiB. With
//! glibc's defaults every block above the (dynamic) mmap threshold is a fresh `mmap` that the
//! kernel zeroes and faults in page by page, then `munmap`s with a TLB shootdown to the other
//! core, and the top of the heap is trimmed back to the kernel after each step: at the small
//! model size that was ~30 % of the process's CPU time as system time (`docs/trainer-speed.md`).
//! Serving every block from the heap, never trimming it and growing it in large steps keeps
//! the pages mapped across steps; one arena per core bounds the memory that keeping costs.

/// The settings: (mallopt parameter, value, name), applied in this order.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn settings() -> Vec<(libc::c_int, libc::c_int, &'static str)> {
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    vec![
        // Blocks up to 1 GiB from the heap (glibc before 2.35 caps this at 32 MiB: retried there).
        (libc::M_MMAP_THRESHOLD, 1 << 30, "M_MMAP_THRESHOLD"),
        // Never hand the heap's top back between steps (the next step needs it again).
        (libc::M_TRIM_THRESHOLD, libc::c_int::MAX, "M_TRIM_THRESHOLD"),
        // Grow the heap 256 MiB at a time (fewer brk calls and fresh-page faults).
        (libc::M_TOP_PAD, 256 << 20, "M_TOP_PAD"),
        // One arena per core: the lanes' threads each keep their own, no more.
        (
            libc::M_ARENA_MAX,
            cores.max(2) as libc::c_int,
            "M_ARENA_MAX",
        ),
    ]
}

/// True when the user tunes malloc through the environment (then carp leaves it alone).
fn user_tuned(vars: impl Iterator<Item = String>) -> bool {
    vars.into_iter()
        .any(|k| k.starts_with("MALLOC_") || k == "GLIBC_TUNABLES")
}

/// Applies [`settings`] unless the environment already tunes malloc; returns the names of the
/// settings glibc accepted (empty where it was left alone or off glibc).
pub fn tune() -> Vec<&'static str> {
    if user_tuned(std::env::vars().map(|(k, _)| k)) {
        return vec![];
    }
    apply()
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn apply() -> Vec<&'static str> {
    let mut ok = vec![];
    for (param, value, name) in settings() {
        // SAFETY: mallopt only updates glibc's allocator parameters; any value is accepted or
        // refused (returns 0), and it is called before the program starts its worker threads.
        let mut accepted = unsafe { libc::mallopt(param, value) } == 1;
        if !accepted && param == libc::M_MMAP_THRESHOLD {
            accepted = unsafe { libc::mallopt(param, 32 << 20) } == 1;
        }
        if accepted {
            ok.push(name);
        } else {
            tracing::warn!("glibc refused mallopt({name}, {value}); keeping its default");
        }
    }
    ok
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn apply() -> Vec<&'static str> {
    vec![]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_environment_overrides() {
        let vars = |v: &[&str]| {
            v.iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .into_iter()
        };
        assert!(user_tuned(vars(&["PATH", "MALLOC_ARENA_MAX"])));
        assert!(user_tuned(vars(&["GLIBC_TUNABLES"])));
        assert!(!user_tuned(vars(&["PATH", "HOME", "CARP_MALLOC"])));
    }

    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    fn glibc_accepts_every_setting() {
        // Every setting must take effect here (CI's glibc), or the trainer runs on defaults.
        let names: Vec<_> = settings().iter().map(|s| s.2).collect();
        assert_eq!(apply(), names);
        // A block far above the default 128 KiB threshold now comes from the heap: glibc marks
        // mmapped chunks with bit 1 (IS_MMAPPED) of the size word just before the block.
        let v: Vec<u8> = Vec::with_capacity(8 << 20);
        let size_word = unsafe { *(v.as_ptr() as *const usize).sub(1) };
        assert_eq!(size_word & 2, 0, "an 8 MiB block was mmapped");
    }
}
