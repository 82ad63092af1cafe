//! End-to-end tests through the `carp` binary: synth → ingest → cache build → verify → render,
//! integrity damage detected by `carp verify`, and crash safety (kill -9 mid-build, rerun, same
//! bytes as an uninterrupted build).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn carp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_carp"))
}

fn run_ok(args: &[&str]) -> String {
    let out = carp().args(args).output().expect("spawn carp");
    assert!(
        out.status.success(),
        "carp {args:?} failed:\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Generates `logs` logs and ingests them into `dir/cache`; returns (data root, cache dir).
fn prepare(dir: &Path, logs: usize, minutes: f64) -> (PathBuf, PathBuf) {
    let synth = dir.join("synth");
    let cache = dir.join("cache");
    run_ok(&[
        "synth",
        "--out",
        synth.to_str().unwrap(),
        "--logs",
        &logs.to_string(),
        "--minutes",
        &minutes.to_string(),
        "--seed",
        "3",
    ]);
    run_ok(&[
        "ingest",
        "--data",
        synth.join("data").to_str().unwrap(),
        "--maps",
        synth.join("maps").to_str().unwrap(),
        "--out",
        cache.to_str().unwrap(),
    ]);
    (synth, cache)
}

/// blake3 of every file under `dir` except the resume records, keyed by relative path.
fn tree_hashes(dir: &Path) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
            if rel.starts_with(".progress") {
                continue;
            }
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    rel,
                    blake3::hash(&std::fs::read(&p).unwrap())
                        .to_hex()
                        .to_string(),
                );
            }
        }
    }
    out
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let t = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &t);
        } else {
            std::fs::copy(&p, &t).unwrap();
        }
    }
}

#[test]
fn pipeline_verify_detects_damage_and_render_draws() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, cache) = prepare(tmp.path(), 1, 2.0);
    let c = cache.to_str().unwrap();
    let index = cache.join("index.arrow");
    let out = run_ok(&[
        "cache",
        "build",
        "--index",
        index.to_str().unwrap(),
        "--out",
        c,
    ]);
    assert!(out.contains("cache build:"), "{out}");
    let v = run_ok(&["verify", c, "--deep", "2"]);
    assert!(v.contains("OK"), "{v}");

    let png = tmp.path().join("s.png");
    run_ok(&["render", c, "-o", png.to_str().unwrap()]);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG", "render must write a PNG");

    // Flip one byte in the middle of the first shard: verify must fail and name that shard.
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cache.join("manifest.json")).unwrap()).unwrap();
    let shard = manifest["shards"][0]["file"].as_str().unwrap().to_string();
    let path = cache.join(&shard);
    let mut b = std::fs::read(&path).unwrap();
    let mid = b.len() / 2;
    b[mid] ^= 0x40;
    std::fs::write(&path, &b).unwrap();
    let out = carp().args(["verify", c]).output().unwrap();
    assert!(!out.status.success(), "verify must fail on a flipped byte");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains(&shard) && text.contains("blake3"),
        "message must name the shard and the checksum: {text}"
    );
}

#[test]
fn kill_9_mid_build_then_rerun_gives_identical_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, cache) = prepare(tmp.path(), 4, 2.0);
    let index = cache.join("index.arrow");

    // Reference: an uninterrupted build in a copy of the ingested folder.
    let reference = tmp.path().join("reference");
    copy_dir(&cache, &reference);
    let ref_index = reference.join("index.arrow");
    run_ok(&[
        "cache",
        "build",
        "--index",
        ref_index.to_str().unwrap(),
        "--out",
        reference.to_str().unwrap(),
        "--threads",
        "1",
    ]);

    // Interrupted build: kill -9 as soon as the first log is recorded (others still pending).
    let mut child = carp()
        .args([
            "cache",
            "build",
            "--index",
            index.to_str().unwrap(),
            "--out",
            cache.to_str().unwrap(),
            "--threads",
            "1",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let progress = cache.join(".progress");
    let t0 = Instant::now();
    let mut killed_mid_build = false;
    loop {
        if let Some(_status) = child.try_wait().unwrap() {
            break; // finished before we could kill it; the rerun must still be a no-op
        }
        let done = std::fs::read_dir(&progress).map(|d| d.count()).unwrap_or(0);
        if done >= 1 {
            child.kill().unwrap(); // SIGKILL
            child.wait().unwrap();
            killed_mid_build = true;
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(300), "build hung");
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(
        killed_mid_build,
        "the build finished before it could be killed; use more logs"
    );
    assert!(
        !cache.join("manifest.json").exists() || tree_hashes(&cache) != tree_hashes(&reference),
        "a killed build must not look complete"
    );

    let out = run_ok(&[
        "cache",
        "build",
        "--index",
        index.to_str().unwrap(),
        "--out",
        cache.to_str().unwrap(),
        "--threads",
        "2",
    ]);
    assert!(out.contains("resumed"), "{out}");
    // The index paths differ between the two folders, so compare everything but the manifest's
    // index entry: shards and map packs byte for byte, and the manifests without `index`.
    let a = tree_hashes(&cache);
    let b = tree_hashes(&reference);
    let shards = |m: &BTreeMap<String, String>| {
        m.iter()
            .filter(|(k, _)| k.starts_with("shards") || k.starts_with("maps"))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect::<BTreeMap<_, _>>()
    };
    assert!(!shards(&a).is_empty());
    assert_eq!(
        shards(&a),
        shards(&b),
        "shards differ after kill -9 + rerun"
    );
    let strip = |p: &Path| {
        let mut v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(p.join("manifest.json")).unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("index");
        v
    };
    assert_eq!(strip(&cache), strip(&reference), "manifests differ");
    let v = run_ok(&["verify", cache.to_str().unwrap()]);
    assert!(v.contains("OK"), "{v}");
}
