//! The committed C header must declare every `extern "C"` export of `ffi.rs`.

use std::fs;
use std::path::PathBuf;

#[test]
fn header_declares_every_export() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let ffi = fs::read_to_string(root.join("src/ffi.rs")).unwrap();
    let header = fs::read_to_string(root.join("include/delaycomp.h")).unwrap();
    let mut n = 0;
    for line in ffi.lines() {
        let line = line.trim();
        if let Some(rest) = line.split("extern \"C\" fn ").nth(1) {
            let name = rest.split('(').next().unwrap().trim();
            n += 1;
            assert!(header.contains(&format!("{name}(")), "include/delaycomp.h lacks {name}");
        }
    }
    assert!(n >= 10, "found only {n} exports");
}
