//! The process-global cancel flag (its own test binary: the flag is shared by every thread).

use fracref_core::cancel::{check, is_requested, request, reset, Cancelled};

#[test]
fn request_is_seen_by_check_until_reset() {
    reset();
    assert_eq!(check(), Ok(()));
    request();
    assert!(is_requested());
    assert_eq!(check(), Err(Cancelled));
    // Seen from another thread too (the loops run on rayon's workers).
    assert!(std::thread::spawn(is_requested).join().unwrap());
    reset();
    assert!(!is_requested());
    assert_eq!(check(), Ok(()));
}
