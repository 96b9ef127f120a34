//! The `cubecorr` binary on the robustness corpus (tests/robustness/corpus.rs): every bad input gives a
//! non-zero exit and exactly one line on stderr naming the problem, never a panic or a backtrace; through
//! `info`, `sphere` and `match` (both argument positions).
//!
//! Only indexed encodings (OBJ, OFF, PLY, glTF) must give exactly one stderr line: STL inputs also print one
//! `note:` line per repair (welded corners), which is information, not an error; for them exactly one
//! non-`note:` line is required.

#[path = "robustness/corpus.rs"]
mod corpus;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use corpus::*;
use cubecorr::mesh::io::{write_mesh, Format};

const BIN: &str = env!("CARGO_BIN_EXE_cubecorr");

/// Small match options so that a match that gets past validation stays quick.
const SMALL: &str = r#"{"levels":[16],"hks_eigenpairs":3,"bandwidth":16,"max_candidates":1}"#;

/// A fresh temporary directory for one test.
fn temp_dir(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cubecorr-cli-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(BIN).args(args).env("RUST_BACKTRACE", "1").output().expect("run cubecorr")
}

fn info(path: &Path) -> Output {
    run(&["info".as_ref(), path.as_os_str()])
}

fn matching(source: &Path, target: &Path, out: &Path) -> Output {
    run(&["match".as_ref(), source.as_os_str(), target.as_os_str(), "-o".as_ref(), out.as_os_str(), "-q".as_ref(), "--options".as_ref(), SMALL.as_ref()])
}

/// Checks a failed run: exit code 1, no panic or backtrace, exactly one non-note line on stderr (and no
/// other line at all when `strict`). Returns that line.
fn one_line_failure(out: &Output, what: &str, strict: bool) -> String {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{what}: exit {:?}, stderr:\n{err}", out.status.code());
    for bad in ["panicked", "backtrace", "RUST_BACKTRACE", "stack backtrace"] {
        assert!(!err.contains(bad), "{what}: stderr has '{bad}':\n{err}");
    }
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    let problems: Vec<&str> = lines.iter().copied().filter(|l| !l.starts_with("note: ")).collect();
    assert_eq!(problems.len(), 1, "{what}: expected one error line, got:\n{err}");
    if strict {
        assert_eq!(lines.len(), 1, "{what}: expected exactly one stderr line, got:\n{err}");
    }
    problems[0].to_string()
}

/// Writes every encoding of every corpus case; returns (case, encoding, path).
fn write_corpus(dir: &Path) -> Vec<(Case, Encoded, PathBuf)> {
    let mut out = Vec::new();
    for case in cases() {
        for enc in case.encodings() {
            let path = dir.join(enc.file_name(case.name));
            std::fs::write(&path, &enc.bytes).unwrap();
            out.push((case.clone(), enc, path));
        }
    }
    out
}

#[test]
fn info_names_the_problem_of_every_corpus_file() {
    let dir = temp_dir("info");
    for (case, enc, path) in write_corpus(&dir) {
        let what = format!("info {}", path.display());
        let out = info(&path);
        match case.expect {
            Expect::Valid => {
                let err = String::from_utf8_lossy(&out.stderr);
                assert!(out.status.success(), "{what}: {err}");
                assert!(err.lines().all(|l| l.starts_with("note: ")), "{what}: {err}");
            }
            Expect::Invalid { keyword, .. } | Expect::Unreadable { keyword, .. } => {
                let line = one_line_failure(&out, &what, enc.indexed);
                // Indices (in the keyword) survive only in indexed formats; STL renumbers vertices.
                let key = if enc.indexed { keyword } else { keyword.split(' ').next().unwrap_or(keyword) };
                assert!(line.to_lowercase().contains(&key.to_lowercase()), "{what}: '{line}' lacks '{key}'");
                if matches!(case.expect, Expect::Unreadable { .. }) {
                    assert!(line.starts_with("error: cannot read"), "{what}: {line}");
                } else {
                    assert!(line.starts_with("invalid: "), "{what}: {line}");
                }
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn info_refuses_malformed_bytes_with_one_line() {
    let dir = temp_dir("bytes");
    let mut files: Vec<(String, Vec<u8>, Option<&str>)> = Vec::new();
    for ext in ["obj", "off", "ply", "stl", "gltf", "glb", "mesh"] {
        files.push((format!("empty.{ext}"), Vec::new(), Some("cannot read")));
        files.push((format!("random.{ext}"), random_bytes(ext.len() as u64, 2000), Some("cannot read")));
    }
    for (label, format, bytes) in wrong_magic() {
        files.push((format!("magic-{label}.{}", format.extension()), bytes, None));
    }
    for h in huge_headers(u32::MAX as u64) {
        files.push((format!("huge-{}.{}", h.label, h.format.extension()), h.bytes, None));
    }
    // Truncations of the tetrahedron in every encoding at a few offsets (tests/robustness.rs does all).
    for enc in encodings(&tetrahedron()) {
        let n = enc.bytes.len();
        for cut in [1, n / 4, n / 2, n - 7] {
            files.push((format!("cut{cut}-{}", enc.file_name("tet")), enc.bytes[..cut].to_vec(), None));
        }
    }
    for (name, bytes, keyword) in &files {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        let out = info(&path);
        let what = format!("info {name}");
        if out.status.success() {
            // A text file cut at a line end may still hold a valid mesh; it can never be a binary one.
            assert!(name.starts_with("cut") && !name.contains("glb") && !name.contains("ply.ply") && !name.contains(".stl.stl"), "{what} accepted");
            continue;
        }
        let line = one_line_failure(&out, &what, !name.contains("stl"));
        assert!(line.starts_with("error: ") || line.starts_with("invalid: "), "{what}: {line}");
        if let Some(k) = keyword {
            assert!(line.contains(k), "{what}: '{line}' lacks '{k}'");
        }
    }
    // The size limit through the CLI (default 5 000 000 vertices, 10 000 000 faces).
    for label in ["off-vertices", "off-faces", "ply-vertices", "ply-faces", "ply-ascii-vertices"] {
        let name = files.iter().find(|f| f.0.starts_with(&format!("huge-{label}."))).unwrap().0.clone();
        let line = one_line_failure(&info(&dir.join(&name)), &name, true);
        assert!(line.contains("input too large") && line.contains("the limit is"), "{name}: {line}");
    }
    let missing = one_line_failure(&info(&dir.join("missing.off")), "missing file", true);
    assert!(missing.contains("missing.off"), "{missing}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sphere_and_match_refuse_every_invalid_corpus_mesh_with_one_line() {
    let dir = temp_dir("match");
    let good = dir.join("good.off");
    std::fs::write(&good, write_mesh(&tetrahedron(), Format::Off).unwrap()).unwrap();
    let out_dir = dir.join("out");
    for case in cases() {
        if case.expect == Expect::Valid {
            continue;
        }
        // One indexed encoding per case (OFF; the index-out-of-range case is written by hand there too).
        let enc = case.encodings().into_iter().find(|e| e.label == "off").unwrap();
        let bad = dir.join(enc.file_name(case.name));
        std::fs::write(&bad, &enc.bytes).unwrap();
        let (Expect::Invalid { keyword, .. } | Expect::Unreadable { keyword, .. }) = case.expect else { unreachable!() };
        let sphere = run(&["sphere".as_ref(), bad.as_os_str(), "-o".as_ref(), dir.join("s.ply").as_os_str()]);
        let line = one_line_failure(&sphere, &format!("sphere {}", case.name), true);
        assert!(line.contains(keyword), "sphere {}: '{line}' lacks '{keyword}'", case.name);
        for (src, tgt) in [(&bad, &good), (&good, &bad)] {
            let what = format!("match {} {}", src.display(), tgt.display());
            let line = one_line_failure(&matching(src, tgt, &out_dir), &what, true);
            assert!(line.contains(keyword), "{what}: '{line}' lacks '{keyword}'");
        }
    }
    // And a valid pair goes through (exit 0) with the same small options.
    let ico = dir.join("ico.ply");
    std::fs::write(&ico, write_mesh(&cubecorr::mesh::generate::icosphere(2), Format::Ply).unwrap()).unwrap();
    let ok = matching(&good, &ico, &out_dir);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert!(out_dir.join("forward.txt").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn match_names_which_mesh_is_invalid() {
    let dir = temp_dir("match-names");
    let good = dir.join("good.off");
    std::fs::write(&good, write_mesh(&tetrahedron(), Format::Off).unwrap()).unwrap();
    let out_dir = dir.join("out");
    for case in cases() {
        if case.expect == Expect::Valid {
            continue;
        }
        let enc = case.encodings().into_iter().find(|e| e.label == "off").unwrap();
        let bad = dir.join(enc.file_name(case.name));
        std::fs::write(&bad, &enc.bytes).unwrap();
        for (src, tgt, role) in [(&bad, &good, "source"), (&good, &bad, "target")] {
            let what = format!("match {} {}", src.display(), tgt.display());
            let line = one_line_failure(&matching(src, tgt, &out_dir), &what, true);
            let file = bad.file_name().unwrap().to_string_lossy().to_string();
            assert!(line.contains(role) || line.contains(&file), "{what}: '{line}' names neither '{role}' nor '{file}'");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn eval_writes_the_error_of_every_correspondence_and_leaves_out_jumping_ones() {
    let dir = temp_dir("eval-consistency");
    let mesh = cubecorr::mesh::generate::icosphere(2);
    let n = mesh.vertex_count();
    let ico = dir.join("ico.ply");
    std::fs::write(&ico, write_mesh(&mesh, Format::Ply).unwrap()).unwrap();
    let out_dir = dir.join("out");
    let ok = matching(&ico, &ico, &out_dir);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    // every vertex to itself (1-based .vts lines), but row 10 jumps to the antipode of vertex 10
    let p = mesh.positions[10];
    let antipode = (0..n).min_by(|&a, &b| p.dot(mesh.positions[a]).total_cmp(&p.dot(mesh.positions[b]))).unwrap();
    let a: String = (1..=n).map(|v| format!("{v}\n")).collect();
    let b: String = (0..n).map(|v| format!("{}\n", if v == 10 { antipode } else { v } + 1)).collect();
    let (va, vb) = (dir.join("a.vts"), dir.join("b.vts"));
    std::fs::write(&va, a).unwrap();
    std::fs::write(&vb, b).unwrap();
    let gt = format!("{}:{}", va.display(), vb.display());
    let out = run(&["eval".as_ref(), ico.as_os_str(), ico.as_os_str(), out_dir.as_os_str(), "--gt".as_ref(), gt.as_ref()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(out_dir.join("nge.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows[0], "source_vertex,truth_vertex,nge");
    assert_eq!(rows.len(), n + 1);
    assert!(rows[11].starts_with(&format!("10,{antipode},")), "{}", rows[11]);
    for row in &rows[1..] {
        let nge: f64 = row.rsplit(',').next().unwrap().parse().unwrap();
        assert!(nge.is_finite() && nge >= 0.0, "{row}");
    }
    // the jumping row alone is left out of the `consistent` figures (a property of the ground truth, whatever
    // the map: a sphere matched onto itself may come out rotated)
    assert!(stdout.contains("without the 1 ground-truth correspondences"), "{stdout}");
    let line = |label: &str| stdout.lines().find(|l| l.starts_with(label)).unwrap_or_else(|| panic!("no `{label}` line: {stdout}")).to_string();
    assert!(line("consistent").contains(&format!("n={}", n - 1)), "{stdout}");
    assert!(line("all").contains(&format!("n={n}")), "{stdout}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bench_names_missing_data_and_bad_arguments() {
    let dir = temp_dir("bench-args");
    let out_dir = dir.join("out");
    let bench = |extra: &[&str]| {
        let mut args: Vec<&std::ffi::OsStr> = vec!["bench".as_ref(), "--data".as_ref(), dir.as_os_str(), "-o".as_ref(), out_dir.as_os_str()];
        args.extend(extra.iter().map(|a| std::ffi::OsStr::new(*a)));
        run(&args)
    };
    // an empty data directory: the line names what is missing, nothing is written
    let line = one_line_failure(&bench(&[]), "bench on an empty directory", true);
    assert!(line.contains("not found") && line.contains("sumner") && line.contains("test_pairs.txt"), "{line}");
    let line = one_line_failure(&bench(&["--set", "tosca"]), "bench --set tosca on an empty directory", true);
    assert!(line.contains("test_pairs.txt") && !line.contains(&dir.join("sumner").display().to_string()), "{line}");
    assert!(!out_dir.join("results.csv").exists());
    let line = one_line_failure(&bench(&["--set", "bunnies"]), "bench --set bunnies", true);
    assert!(line.contains("set") && line.contains("bunnies"), "{line}");
    let line = one_line_failure(&bench(&["--grid", "hexagonal"]), "bench --grid hexagonal", true);
    assert!(line.contains("grid") && line.contains("hexagonal"), "{line}");
    // data present but no pair passes the filter
    std::fs::create_dir_all(dir.join("sumner")).unwrap();
    let line = one_line_failure(&bench(&["--set", "sumner", "--filter", "cat-01"]), "bench with no pair", true);
    assert!(line.contains("no pair") && line.contains("cat-01"), "{line}");
    let line = one_line_failure(&bench(&["--set", "sumner", "--filter", "cat-01:cat-05,lion-04:lion-01"]), "bench with no pair of a list", true);
    assert!(line.contains("no pair") && line.contains("lion-04:lion-01"), "{line}");
    std::fs::remove_dir_all(&dir).unwrap();
}
