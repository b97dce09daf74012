//! Embeds the browser viewer (`web/`) into the binary, so `sitetwin serve` needs no files beside it
//! and nothing is fetched at run time. Every file under `web/` is listed, with its path relative to
//! `web/`; the server maps the extension to a content type.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).expect("read web/").map(|e| e.expect("web/ entry").path()).collect();
    entries.sort();
    for p in entries {
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        // Editor droppings, test output and front-end tooling never ship.
        if name.starts_with('.') || name == "node_modules" || name.ends_with('~') {
            continue;
        }
        if p.is_dir() {
            walk(&p, out);
        } else {
            out.push(p);
        }
    }
}

fn main() {
    // Read at run time: `env!` would bake in the checkout the build script was compiled in, and a
    // target directory shared by several worktrees then embeds another worktree's `web/`.
    let root = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR")).join("web");
    println!("cargo:rerun-if-changed=web");
    let mut files = Vec::new();
    walk(&root, &mut files);
    let mut code = String::from("/// Every file of `web/`: (path relative to `web/`, bytes).\npub static WEB_FILES: &[(&str, &[u8])] = &[\n");
    for f in &files {
        let rel = f.strip_prefix(&root).expect("under web/").to_string_lossy().replace('\\', "/");
        writeln!(code, "    ({rel:?}, include_bytes!({:?})),", f.to_string_lossy()).unwrap();
    }
    code.push_str("];\n");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR")).join("web_files.rs");
    std::fs::write(out, code).expect("write web_files.rs");
}
