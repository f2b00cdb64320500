//! Geometry queries on shapes from a user's file, guarded: parry asserts its invariants (EPA on
//! a box of 1e308 m once indexed past a polytope's end), and a panic there must become an error
//! that names the shapes, never a crash of `check` or a stage.

use std::cell::Cell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Once;

use anyhow::{Result, anyhow};

thread_local! {
    /// Guarded queries running on this thread: their panics are reported as errors, so the
    /// panic hook keeps quiet about them.
    static GUARDED: Cell<usize> = const { Cell::new(0) };
}

/// Runs `query`; a panic inside it becomes an error that says `what` was being computed.
pub fn guarded<T>(what: impl FnOnce() -> String, query: impl FnOnce() -> T) -> Result<T> {
    static QUIET_HOOK: Once = Once::new();
    QUIET_HOOK.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if GUARDED.with(Cell::get) == 0 {
                default(info);
            }
        }));
    });
    GUARDED.with(|g| g.set(g.get() + 1));
    let result = catch_unwind(AssertUnwindSafe(query));
    GUARDED.with(|g| g.set(g.get() - 1));
    result.map_err(|panic| {
        let message = panic
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "no message".into());
        anyhow!(
            "{}: the geometry library failed ({message}); check the shapes' sizes and poses",
            what()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_inside_becomes_an_error_naming_the_query_and_a_result_passes_through() {
        let err = guarded(
            || "`platform` against the part".to_string(),
            || -> u32 { panic!("index out of bounds: the len is 2 but the index is 2") },
        )
        .unwrap_err();
        let text = err.to_string();
        assert!(text.starts_with("`platform` against the part: "), "{text}");
        assert!(text.contains("the len is 2 but the index is 2"), "{text}");
        assert_eq!(guarded(|| unreachable!(), || 7).unwrap(), 7);
        assert_eq!(GUARDED.with(Cell::get), 0);
    }
}
