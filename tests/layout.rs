//! The layout's rules, checked on the source: no module cycles in any crate, and stages that
//! use each other only through their roots (`scripts/module_graph.py`, standard-library
//! Python, which states the rules).

mod common;

use std::process::Command;

#[test]
fn no_module_cycles_and_stages_meet_only_at_their_roots() {
    let script = common::repo_root().join("scripts/module_graph.py");
    let out = Command::new("python3")
        .arg(&script)
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 {}: {e}", script.display()));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("no cycles"), "{text}");
}

#[test]
fn the_checker_names_a_cycle_and_a_stage_reaching_into_another() {
    let dir = tempfile::tempdir().unwrap();
    let write = |path: &str, text: &str| {
        let p = dir.path().join(path);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    };
    write("bricks/src/lib.rs", "pub mod a;\npub mod b;\n");
    write("bricks/src/a.rs", "use crate::b::B;\npub struct A;\n");
    // A doc link counts: it is a dependency too.
    write(
        "bricks/src/b.rs",
        "//! Made from [`crate::a::A`].\npub struct B;\n",
    );
    write("src/lib.rs", "pub mod occlusion;\npub mod render;\n");
    write(
        "src/occlusion/mod.rs",
        "mod sweep;\npub use sweep::Sweep;\n",
    );
    write(
        "src/occlusion/sweep.rs",
        "pub struct Sweep;\n#[cfg(test)]\nmod tests { use crate::render::Frame; }\n",
    );
    write(
        "src/render/mod.rs",
        "use crate::occlusion::sweep::Sweep;\npub struct Frame;\n",
    );
    write("src/main.rs", "mod cli;\nfn main() {}\n");
    write("src/cli/mod.rs", "");
    let out = Command::new("python3")
        .arg(common::repo_root().join("scripts/module_graph.py"))
        .args(["--root".as_ref(), dir.path().as_os_str()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(
        text.contains("cycle in bricks: bricks/src/a.rs <-> bricks/src/b.rs"),
        "{text}"
    );
    assert!(
        text.contains(
            "src/render/mod.rs uses src/occlusion/sweep.rs, a file of the stage `occlusion`"
        ),
        "{text}"
    );
    // A test module's use is not a dependency: no cycle between occlusion and render.
    assert!(!text.contains("top-level"), "{text}");
}
