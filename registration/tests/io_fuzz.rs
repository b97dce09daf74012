//! Fuzzing the readers with proptest: mutated real files and generated fixtures of every format
//! must give `Ok` or `Err`, never a panic (or an abort). Plus the regressions the long-running
//! `examples/fuzz_readers.rs` found, rebuilt here from the real files.

mod io_common;

use std::sync::OnceLock;

use io_common::mutate::{Rng, mutate};
use io_common::{shared_data, synthetic, tmp_dir};
use proptest::prelude::*;
use sitetwin_registration::IoError;
use sitetwin_registration::io::{ScanLimits, read_file, scan_file, write_las};

fn seeds() -> &'static Vec<(String, Vec<u8>)> {
    static SEEDS: OnceLock<Vec<(String, Vec<u8>)>> = OnceLock::new();
    SEEDS.get_or_init(|| {
        let dir = tmp_dir("fuzz-seeds");
        let mut cloud = synthetic(600);
        cloud.normals = None;
        io_common::seeds::seeds(shared_data().as_deref(), &cloud, &dir, 300 * 1024)
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 5_000, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_files_never_panic(which in 0usize..10_000, seed in any::<u64>()) {
        let seeds = seeds();
        let (_, base) = &seeds[which % seeds.len()];
        let mut bytes = base.clone();
        mutate(&mut bytes, &mut Rng::new(seed));
        let dir = std::env::temp_dir().join(format!("sitetwin-io-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("case-{which}-{seed}"));
        std::fs::write(&path, &bytes).unwrap();
        let a = scan_file(&path, &ScanLimits::default(), &mut |_, _| {});
        let b = read_file(&path);
        let _ = std::fs::remove_file(&path);
        if let (Ok(s), Ok((c, _))) = (&a, &b) {
            prop_assert_eq!(s.points, c.len() as u64);
        }
        if let Err(e) = &a {
            prop_assert!(e.is_bad_input(), "an I/O error on a readable temp file: {}", e);
        }
    }
}

/// Offsets of the first layered chunk's layer-size words in a LAS 1.4 LAZ file.
fn first_chunk_layers(b: &[u8]) -> (usize, usize) {
    let off = u32::from_le_bytes(b[96..100].try_into().unwrap()) as usize;
    let rl = u16::from_le_bytes(b[105..107].try_into().unwrap()) as usize;
    let sizes_at = off + 8 + rl + 4;
    (off, sizes_at)
}

/// Found by fuzz_readers: a 6 KB LAZ whose layer sizes claim 4 GB made `laz` zero-fill 6 GB before
/// reading (22 s). The sizes are now checked against the file first.
#[test]
fn regression_laz_layer_sizes_larger_than_the_file() {
    let dir = tmp_dir("fuzz-reg1");
    let p = dir.join("a.laz");
    write_las(&p, &synthetic(2000), None, true).unwrap();
    let mut b = std::fs::read(&p).unwrap();
    let (_, sizes_at) = first_chunk_layers(&b);
    b[sizes_at + 4..sizes_at + 8].copy_from_slice(&0xEAEA_EAEAu32.to_le_bytes());
    std::fs::write(&p, &b).unwrap();
    for e in [scan_file(&p, &ScanLimits::default(), &mut |_, _| {}).unwrap_err(), read_file(&p).unwrap_err()] {
        assert!(matches!(e, IoError::Truncated { .. }), "{e}");
        assert!(e.to_string().contains("layers"), "{e}");
    }
}

/// Found by fuzz_readers (a mutation of serc target.laz): `laz`'s GPS-time decoder for point format
/// 6–10 recursed until the stack overflowed and the process aborted. Rebuilt here by filling the
/// first chunk's GPS layer with 0xFF. The scan skips that layer (selective decompression) and
/// succeeds; a full read decodes it on the 2 GiB decoder stack and reports the corruption.
#[test]
fn regression_laz_corrupt_gps_layer_does_not_abort() {
    let Some(root) = shared_data() else { return };
    let mut b = std::fs::read(root.join("registration/serc_als_to_uls/target.laz")).unwrap();
    assert_eq!(b[104] & 0x3f, 8, "this file is point format 8 (RGB + NIR, 11 layers)");
    let (_, sizes_at) = first_chunk_layers(&b);
    let size = |k: usize| u32::from_le_bytes(b[sizes_at + 4 * k..sizes_at + 4 * k + 4].try_into().unwrap()) as usize;
    let layers_at = sizes_at + 4 * 11;
    let gps_at = layers_at + (0..8).map(size).sum::<usize>();
    let gps_len = size(8);
    assert!(gps_len > 1000);
    b[gps_at + 4..gps_at + gps_len].fill(0xff);
    let dir = tmp_dir("fuzz-reg2");
    let p = dir.join("gps.laz");
    std::fs::write(&p, &b).unwrap();
    let s = scan_file(&p, &ScanLimits::default(), &mut |_, _| {}).unwrap();
    assert_eq!(s.points, 64_810);
    let e = read_file(&p).unwrap_err();
    assert!(matches!(e, IoError::CountMismatch { .. } | IoError::Corrupt { .. }), "{e}");
}
