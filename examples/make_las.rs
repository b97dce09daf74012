//! Writes a large uncompressed LAS 1.2 file (point format 3: xyz, intensity, GPS time, RGB) for the
//! upload benchmark: `cargo run --release --example make_las -- OUT.las SIZE_BYTES`.
//! Points lie on a gently undulating 500 × 500 m terrain in UTM-like coordinates, in file order of a
//! scan (rows), so the file compresses like real data.

use std::io::{BufWriter, Write};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        eprintln!("usage: make_las OUT.las SIZE_BYTES");
        std::process::exit(2);
    }
    let size: u64 = match args[2].parse() {
        Ok(n) => n,
        Err(_) => {
            eprintln!("make_las: SIZE_BYTES must be a whole number");
            std::process::exit(2);
        }
    };
    const HEADER: u64 = 227;
    const RECORD: u64 = 34;
    let n = (size.saturating_sub(HEADER) / RECORD).min(u32::MAX as u64);
    let (scale, offset) = (0.001, [500_000.0, 4_100_000.0, 0.0]);
    let side = (n as f64).sqrt().ceil() as u64;
    let step = 500.0 / side as f64;
    let z_at = |x: f64, y: f64| 40.0 + 3.0 * (x / 37.0).sin() * (y / 53.0).cos() + 0.01 * x;

    let mut h = vec![0u8; HEADER as usize];
    h[0..4].copy_from_slice(b"LASF");
    h[24] = 1;
    h[25] = 2;
    h[26..58].copy_from_slice(&pad(b"sitetwin make_las"));
    h[58..90].copy_from_slice(&pad(b"sitetwin"));
    h[94..96].copy_from_slice(&(HEADER as u16).to_le_bytes());
    h[96..100].copy_from_slice(&(HEADER as u32).to_le_bytes());
    h[104] = 3;
    h[105..107].copy_from_slice(&(RECORD as u16).to_le_bytes());
    h[107..111].copy_from_slice(&(n as u32).to_le_bytes());
    h[111..115].copy_from_slice(&(n as u32).to_le_bytes());
    let scales_offsets: [f64; 6] = [scale, scale, scale, offset[0], offset[1], offset[2]];
    for (k, v) in scales_offsets.iter().enumerate() {
        h[131 + 8 * k..139 + 8 * k].copy_from_slice(&v.to_le_bytes());
    }
    let rows = n.div_ceil(side);
    let (max_x, max_y) = (offset[0] + step * (side - 1) as f64, offset[1] + step * (rows.max(1) - 1) as f64);
    let bounds: [f64; 6] = [max_x, offset[0], max_y, offset[1], 50.0, 30.0];
    for (k, v) in bounds.iter().enumerate() {
        h[179 + 8 * k..187 + 8 * k].copy_from_slice(&v.to_le_bytes());
    }
    let file = std::fs::File::create(&args[1]).unwrap_or_else(|e| {
        eprintln!("make_las: cannot create {}: {e}", args[1]);
        std::process::exit(2);
    });
    let mut out = BufWriter::with_capacity(8 << 20, file);
    let mut rec = [0u8; RECORD as usize];
    let write = |out: &mut BufWriter<std::fs::File>, b: &[u8]| {
        if let Err(e) = out.write_all(b) {
            eprintln!("make_las: write failed: {e}");
            std::process::exit(1);
        }
    };
    write(&mut out, &h);
    for i in 0..n {
        let (col, row) = (i % side, i / side);
        let (dx, dy) = (step * col as f64, step * row as f64);
        let z = z_at(dx, dy).clamp(30.0, 50.0);
        let q = |v: f64, o: f64| (((v - o) / scale).round() as i32).to_le_bytes();
        rec[0..4].copy_from_slice(&q(offset[0] + dx, offset[0]));
        rec[4..8].copy_from_slice(&q(offset[1] + dy, offset[1]));
        rec[8..12].copy_from_slice(&q(z, offset[2]));
        rec[12..14].copy_from_slice(&((z * 1000.0) as u16).to_le_bytes());
        rec[14] = 0b0000_1001;
        rec[20..28].copy_from_slice(&(i as f64 * 1e-5).to_le_bytes());
        let shade = (z * 5.0) as u16 * 256;
        rec[28..30].copy_from_slice(&shade.to_le_bytes());
        rec[30..32].copy_from_slice(&shade.to_le_bytes());
        rec[32..34].copy_from_slice(&(shade / 2).to_le_bytes());
        write(&mut out, &rec);
    }
    if let Err(e) = out.flush() {
        eprintln!("make_las: write failed: {e}");
        std::process::exit(1);
    }
    println!("{n}");
}

fn pad(s: &[u8]) -> [u8; 32] {
    let mut a = [0u8; 32];
    a[..s.len()].copy_from_slice(s);
    a
}
