//! Integration tests of softfinger live in `tests/`; this library is empty on purpose.
