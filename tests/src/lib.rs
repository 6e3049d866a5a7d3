//! End-to-end tests of the `spectramap` CLI on simulated data live in `tests/tests/`; this
//! library holds their shared helpers.
