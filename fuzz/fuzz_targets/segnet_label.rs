//! Fuzz target `segnet_label`: see `posebench::fuzzing::FuzzTarget::SegnetLabel`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use posebench::fuzzing::FuzzTarget;

fuzz_target!(|data: &[u8]| {
    // An error is the reader refusing the input; only a panic, a hang or an
    // oversized allocation is a finding.
    let _ = FuzzTarget::SegnetLabel.run(data);
});
