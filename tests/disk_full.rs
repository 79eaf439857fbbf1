//! Disks that fill up. Every writing command writes onto a small tmpfs (a real file system that
//! runs out of space: `ENOSPC`) sized to fill up early, midway and late in its output (10%,
//! 50% and 90% of what it needs), and must exit 1 with a message naming
//! the file and the cause, leave no half-written output (no output file, no temporary file, no
//! staging volume) and the store's older volumes as they were; once the disk has room (the tmpfs
//! remounted larger), `--resume` (ingest, import) or the same command again writes the bytes of
//! a run that had room from the start.
//!
//! Mounting needs root (CAP_SYS_ADMIN), as in CI; elsewhere the test says it is skipped, and
//! fails under SEISOCC_REQUIRE_ORACLES.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::volume_files;

/// A tmpfs mounted for the test, unmounted when dropped.
struct Tmpfs {
    _dir: tempfile::TempDir,
    path: PathBuf,
}

impl Tmpfs {
    fn mount(kib: u64) -> Option<Tmpfs> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("disk");
        std::fs::create_dir(&path).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs"])
            .arg(&path)
            .output()
            .is_ok_and(|o| o.status.success());
        ok.then_some(Tmpfs { _dir: dir, path })
    }

    fn grow(&self, kib: u64) {
        let o = Command::new("mount")
            .args(["-o", &format!("remount,size={kib}k")])
            .arg(&self.path)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.path).output();
    }
}

/// A tmpfs of `kib`, or `None` (the test skipped) where this machine cannot mount one.
fn tmpfs(test: &str, kib: u64) -> Option<Tmpfs> {
    let t = Tmpfs::mount(kib);
    if t.is_none() {
        if common::required("SEISOCC_REQUIRE_ORACLES") {
            panic!("{test}: cannot mount a tmpfs (needs root); SEISOCC_REQUIRE_ORACLES is set");
        }
        eprintln!("SKIPPED {test}: cannot mount a tmpfs here (needs root)");
    }
    t
}

fn seisocc(args: &[&std::ffi::OsStr]) -> std::process::Output {
    common::seisocc().args(args).output().unwrap()
}

/// Bytes of every file under `dir`.
fn kib_of(dir: &Path) -> u64 {
    common::files_below(dir)
        .iter()
        .map(|p| std::fs::metadata(p).map_or(0, |m| m.len()).div_ceil(4096) * 4)
        .sum()
}

/// The run failed for want of space: exit 1, the cause and a path on the full disk named.
fn assert_full(o: &std::process::Output, disk: &Path) {
    let msg = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{msg}");
    assert!(msg.contains("No space left on device"), "{msg}");
    assert!(
        msg.contains(&disk.display().to_string()),
        "names no file: {msg}"
    );
    assert_eq!(msg.lines().count(), 1, "one line: {msg}");
}

/// No temporary file under `dir`.
fn assert_no_partials(dir: &Path) {
    let left: Vec<PathBuf> = common::files_below(dir)
        .into_iter()
        .filter(|p| p.to_string_lossy().contains(".partial-"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");
}

fn os(s: &str) -> &std::ffi::OsStr {
    std::ffi::OsStr::new(s)
}

struct Fixture {
    dir: tempfile::TempDir,
    segy: PathBuf,
    store: PathBuf,
}

/// A 64³ channel survey and its store (amplitude and occlusion r = 2, 16³ bricks).
fn fixture() -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let segy = dir.path().join("c.sgy");
    let store = dir.path().join("c.zarr");
    common::synth_store("channel", "64,64,64", &segy, &store, "16");
    common::seisocc_ok(&[os("occlusion"), store.as_os_str(), os("--radius"), os("2")]);
    Fixture { dir, segy, store }
}

#[test]
fn an_ingest_or_import_onto_a_full_disk_fails_cleanly_and_resumes() {
    let f = fixture();
    let whole = volume_files(&f.store, "amplitude");
    let raw = f.dir.path().join("c.raw");
    common::seisocc_ok(&[
        os("export"),
        f.store.as_os_str(),
        os("--format"),
        os("raw"),
        os("-o"),
        raw.as_os_str(),
    ]);
    let reference = f.dir.path().join("r.zarr");
    common::seisocc_ok(&[
        os("import-raw"),
        raw.as_os_str(),
        os("-o"),
        reference.as_os_str(),
        os("--brick"),
        os("16"),
    ]);
    let imported = volume_files(&reference, "amplitude");
    // What an ingest writes: the store without its occlusion volume.
    let need = kib_of(&f.store) - kib_of(&f.store.join("occlusion"));
    let cases = [("ingest", &f.segy), ("import-raw", &raw)];
    for ((command, input), tenths) in cases.into_iter().flat_map(|c| [1, 5, 9].map(|t| (c, t))) {
        let Some(disk) = tmpfs("disk_full", need * tenths / 10) else {
            return;
        };
        let out = disk.path.join("s.zarr");
        let args = |resume: bool| {
            let mut a = vec![
                os(command),
                input.as_os_str(),
                os("-o"),
                out.as_os_str(),
                os("--brick"),
                os("16"),
            ];
            if resume {
                a.push(os("--resume"));
            }
            a
        };
        assert_full(&seisocc(&args(false)), &disk.path);
        // Readers refuse the unfinished store, saying how to go on (unless it never appeared).
        if out.exists() {
            let info = seisocc(&[os("info"), out.as_os_str()]);
            let msg = String::from_utf8_lossy(&info.stderr);
            assert_eq!(info.status.code(), Some(2), "{msg}");
            assert!(msg.contains("--resume"), "{msg}");
        }
        disk.grow(need * 3);
        common::seisocc_ok(&args(true));
        assert_no_partials(&disk.path);
        let want = if command == "ingest" {
            &whole
        } else {
            &imported
        };
        assert!(
            &volume_files(&out, "amplitude") == want,
            "{command}: the resumed store differs from one written with room"
        );
    }
}

#[test]
fn a_derived_volume_on_a_full_disk_leaves_the_store_as_it_was() {
    let f = fixture();
    let before = volume_files(&f.store, "");
    let store_kib = kib_of(&f.store);
    let occlusion_kib = kib_of(&f.store.join("occlusion"));
    // The reference outputs, written with room.
    let roomy = f.dir.path().join("roomy.zarr");
    common::copy_tree(&f.store, &roomy);
    let occ = [os("--radius"), os("3"), os("--name"), os("occ3")];
    let mut a = vec![os("occlusion"), roomy.as_os_str()];
    a.extend(occ);
    common::seisocc_ok(&a);
    common::seisocc_ok(&[os("attribute"), roomy.as_os_str(), os("envelope")]);
    let cases = [
        ("occ3", {
            let mut v = vec![os("occlusion")];
            v.push(os("STORE"));
            v.extend(occ);
            v
        }),
        (
            "envelope",
            vec![os("attribute"), os("STORE"), os("envelope")],
        ),
    ];
    for ((name, args), tenths) in cases.iter().flat_map(|c| [1, 5, 9].map(|t| (c, t))) {
        let Some(disk) = tmpfs("disk_full", store_kib + occlusion_kib * tenths / 10) else {
            return;
        };
        let store = disk.path.join("c.zarr");
        common::copy_tree(&f.store, &store);
        let args: Vec<&std::ffi::OsStr> = args
            .iter()
            .map(|a| if *a == "STORE" { store.as_os_str() } else { a })
            .collect();
        assert_full(&seisocc(&args), &disk.path);
        assert!(
            volume_files(&store, "") == before,
            "{name}: the store changed"
        );
        let name = *name;
        assert!(!store.join(format!("{name}.staging")).exists());
        assert_no_partials(&disk.path);
        // Still readable.
        let png = f.dir.path().join("slice.png");
        common::seisocc_ok(&[
            os("slice"),
            store.as_os_str(),
            os("--time"),
            os("40"),
            os("--array"),
            os("occlusion"),
            os("-o"),
            png.as_os_str(),
        ]);
        disk.grow((store_kib + occlusion_kib) * 3);
        common::seisocc_ok(&args);
        assert!(
            volume_files(&store, name) == volume_files(&roomy, name),
            "{name}: the rerun differs from a run with room"
        );
    }
}

#[test]
fn an_export_onto_a_full_disk_leaves_no_file() {
    let f = fixture();
    for (format, tenths) in ["raw", "vdb", "segy"]
        .into_iter()
        .flat_map(|f| [1, 5, 9].map(|t| (f, t)))
    {
        let reference = f.dir.path().join(format!("ref.{format}"));
        common::seisocc_ok(&[
            os("export"),
            f.store.as_os_str(),
            os("--format"),
            os(format),
            os("--overwrite"),
            os("-o"),
            reference.as_os_str(),
        ]);
        let kib = std::fs::metadata(&reference).unwrap().len() / 1024;
        let Some(disk) = tmpfs("disk_full", kib * tenths / 10) else {
            return;
        };
        let out = disk.path.join(format!("out.{format}"));
        let args = [
            os("export"),
            f.store.as_os_str(),
            os("--format"),
            os(format),
            os("-o"),
            out.as_os_str(),
        ];
        assert_full(&seisocc(&args), &disk.path);
        assert!(
            common::files_below(&disk.path).is_empty(),
            "{format}: files left: {:?}",
            common::files_below(&disk.path)
        );
        disk.grow(kib * 3);
        common::seisocc_ok(&args);
        assert_eq!(
            std::fs::read(&out).unwrap(),
            std::fs::read(&reference).unwrap(),
            "{format}"
        );
    }
}
