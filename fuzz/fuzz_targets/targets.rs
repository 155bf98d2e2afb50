//! Fuzz target `targets`: see `posebench::fuzzing::FuzzTarget::Targets`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use posebench::fuzzing::FuzzTarget;

fuzz_target!(|data: &[u8]| {
    // An error is the reader refusing the input; only a panic, a hang or an
    // oversized allocation is a finding.
    let _ = FuzzTarget::Targets.run(data);
});
