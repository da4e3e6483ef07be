//! Text across the boundary: copying a message into a C buffer (truncated on a UTF-8 boundary,
//! always NUL-terminated) and the message of a caught panic.

use std::any::Any;

/// The panic message of a caught panic payload.
pub(crate) fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "panic with a non-string payload".to_owned()
    }
}

/// Copies `msg` into the C buffer `buf` of `cap` bytes: truncated on a UTF-8 character
/// boundary to at most `cap - 1` bytes, always NUL-terminated. Does nothing when `buf` is NULL
/// or `cap <= 0`. Returns the number of bytes needed for the whole message including the NUL.
///
/// # Safety
/// `buf` must be NULL or valid for writes of `cap` bytes.
pub unsafe fn write_c_str(buf: *mut std::ffi::c_char, cap: i64, msg: &str) -> i64 {
    let needed = msg.len() as i64 + 1;
    if buf.is_null() || cap <= 0 {
        return needed;
    }
    let room = usize::try_from(cap - 1).unwrap_or(usize::MAX);
    let mut n = msg.len().min(room);
    while !msg.is_char_boundary(n) {
        n -= 1;
    }
    // SAFETY: n + 1 <= cap bytes, which the caller guarantees are writable; the source is a
    // distinct Rust string, so the ranges do not overlap.
    unsafe {
        std::ptr::copy_nonoverlapping(msg.as_ptr(), buf.cast::<u8>(), n);
        *buf.add(n) = 0;
    }
    needed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_c_str_truncates_on_char_boundary_and_terminates() {
        let mut buf = [0x55u8; 6];
        // "aé" is 3 bytes, "aéé" 5; with cap 5 only 4 bytes fit: "aé" + the first byte of é
        // would split a character, so the copy stops at 3.
        let needed = unsafe { write_c_str(buf.as_mut_ptr().cast(), 5, "aééz") };
        assert_eq!(needed, 7);
        assert_eq!(&buf[..4], b"a\xc3\xa9\0");
        assert_eq!(buf[5], 0x55, "wrote past cap");
        let needed = unsafe { write_c_str(buf.as_mut_ptr().cast(), 1, "abc") };
        assert_eq!(needed, 4);
        assert_eq!(buf[0], 0);
        assert_eq!(unsafe { write_c_str(std::ptr::null_mut(), 10, "abc") }, 4);
    }
}
