//! Replays every input kept in `fuzz/corpus/TARGET/` (seeds, and each crash found by
//! `cargo fuzz run TARGET`, kept as a regression input) through the fuzz targets' bodies
//! (`tgpo_tests::fuzz`) on stable Rust: none may panic.

use std::path::Path;

#[test]
fn every_kept_fuzz_input_is_handled_without_a_panic() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus");
    let mut counts = Vec::new();
    for (name, target) in tgpo_tests::fuzz::TARGETS {
        let dir = root.join(name);
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e} (every target keeps a corpus)", dir.display()))
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        assert!(!files.is_empty(), "{}: no inputs", dir.display());
        for f in &files {
            let data = std::fs::read(f).unwrap();
            let r = std::panic::catch_unwind(|| target(&data));
            assert!(r.is_ok(), "fuzz target {name} panicked on {}", f.display());
        }
        counts.push(format!("{name} {}", files.len()));
    }
    eprintln!("fuzz corpus replayed: {}", counts.join(", "));
}
