//! Occlusion jobs started through the API: the volume a job writes is the one `seisocc
//! occlusion` writes with the same parameters, byte for byte; a second job on the store is
//! refused while one runs; a cancelled job leaves the store as it was (the older volume whole,
//! nothing staged) and the job can be started again; bad requests name their field, and
//! writes from another origin or without a JSON body are refused.

mod common;
#[path = "common/http.rs"]
mod http;
#[path = "common/render.rs"]
mod render_common;

use std::net::SocketAddr;

use common::{os, seisocc_ok, volume_files};
use http::{get, request, Reply};
use render_common::channel_store;
use seisocc::serve::{ServeOptions, Server};
use serde_json::Value;

/// A painted mapping, as the page sends it.
const MAPPING: &str = "points:0,0;0.45,1;0.7,0.3;1,0";

fn post(addr: SocketAddr, target: &str, body: &str) -> Reply {
    request(
        addr,
        "POST",
        target,
        &[("Content-Type", "application/json")],
        body.as_bytes(),
    )
}

/// Follows a job's events to its end: the `end` event's snapshot, and how many progress
/// events came before it.
fn follow(addr: SocketAddr, events: &str) -> (Value, usize) {
    let r = get(addr, events);
    assert_eq!(r.status, 200);
    assert_eq!(r.header("content-type"), Some("text/event-stream"));
    let text = String::from_utf8(r.body).unwrap();
    let (mut progress, mut end) = (0, None);
    for block in text.split("\n\n") {
        let kind = block.lines().find_map(|l| l.strip_prefix("event: "));
        let data = block.lines().find_map(|l| l.strip_prefix("data: "));
        match (kind, data) {
            (Some("progress"), Some(_)) => progress += 1,
            (Some("end"), Some(d)) => end = Some(serde_json::from_str(d).unwrap()),
            _ => {}
        }
    }
    (end.expect("an end event"), progress)
}

#[test]
fn jobs_write_what_the_cli_writes_take_turns_and_cancel_cleanly() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let served = channel_store(a.path(), "48,40,64", "16");
    let by_cli = channel_store(b.path(), "48,40,64", "16");
    seisocc_ok(&[
        os("occlusion"),
        by_cli.as_os_str(),
        os("--radius"),
        os("2"),
        os("--mask"),
        os("ellipsoid"),
        os("--mapping"),
        os(MAPPING),
        os("--boundary"),
        os("normalized"),
    ]);
    let mut options = ServeOptions::new(vec![served.clone()]);
    options.port = 0;
    let server = Server::start(options).expect("server starts");
    let addr = server.address;

    let job = r#"{"radius": 2, "mask": "ellipsoid", "mapping": "points:0,0;0.45,1;0.7,0.3;1,0",
                  "boundary": "normalized", "device": "cpu"}"#;
    let r = post(addr, "/api/stores/c/occlusion", job);
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let (end, _) = follow(addr, r.json()["events"].as_str().unwrap());
    assert_eq!(end["state"], "complete", "{end}");
    assert_eq!(end["done"], end["total"]);
    assert_eq!(end["summary"]["mapping"], MAPPING);
    let cli = volume_files(&by_cli, "occlusion");
    assert!(cli.len() > 4, "{:?}", cli.keys());
    let first = volume_files(&served, "occlusion");
    assert!(
        first == cli,
        "the job's volume differs from seisocc occlusion's: {:?}",
        first
            .iter()
            .filter(|(k, v)| cli.get(*k) != Some(*v))
            .map(|(k, _)| k)
            .collect::<Vec<_>>()
    );
    // The server serves the new volume: listed, with its spectrum.
    let info = get(addr, "/api/stores/c").json();
    let names: Vec<&str> = info["volumes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["name"].as_str().unwrap())
        .collect();
    assert!(names.contains(&"occlusion"), "{names:?}");
    assert_eq!(get(addr, "/api/stores/c/spectrum?bins=32").status, 200);

    // A slow job (the f64 reference kernel), then a second while it runs, then cancelled. A
    // small memory budget makes it many tiles, so that the cancel (seen between tiles) lands
    // however fast the job starts.
    let slow = r#"{"radius": 10, "algorithm": "brute", "overwrite": true, "device": "cpu", "memory": 4000000}"#;
    let r = post(addr, "/api/stores/c/occlusion", slow);
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let started = r.json();
    let second = post(addr, "/api/stores/c/occlusion", slow);
    assert_eq!(
        second.status,
        409,
        "{}",
        String::from_utf8_lossy(&second.body)
    );
    assert_eq!(second.json()["field"], "store");
    let status = started["status"].as_str().unwrap();
    let r = request(addr, "DELETE", status, &[], b"");
    assert_eq!(r.status, 202);
    let (end, _) = follow(addr, started["events"].as_str().unwrap());
    assert_eq!(end["state"], "cancelled", "{end}");
    assert_eq!(get(addr, status).json()["state"], "cancelled");
    assert!(
        volume_files(&served, "occlusion") == first,
        "a cancelled job changed the volume it was to replace"
    );
    assert!(!served.join("occlusion.staging").exists());
    seisocc_ok(&[os("info"), served.as_os_str()]);
    // Started again, it runs to the end.
    let again = r#"{"radius": 1, "overwrite": true, "device": "cpu"}"#;
    let r = post(addr, "/api/stores/c/occlusion", again);
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let (end, _) = follow(addr, r.json()["events"].as_str().unwrap());
    assert_eq!(end["state"], "complete", "{end}");
    assert_eq!(
        get(addr, "/api/stores/c/jobs").json()["job"]["state"],
        "complete"
    );

    // Bad requests, each naming its field.
    for (body, field) in [
        ("{}", "radius"),
        ("[1]", "body"),
        ("{\"radius\": \"x\"}", "radius"),
        ("{\"radius\": 2, \"bogus\": 1}", "bogus"),
        ("{\"radius\": 2, \"mask\": \"cone\"}", "mask"),
        (
            "{\"radius\": 2, \"mapping\": \"lut:/etc/passwd\"}",
            "mapping",
        ),
        (
            "{\"radius\": 2, \"mapping\": \"points:0,0;2,1\"}",
            "mapping",
        ),
        ("{\"radius\": 2, \"mapping\": \"nope\"}", "mapping"),
        ("{\"radius\": 2, \"level\": 9}", "level"),
        ("{\"radius\": 2, \"range\": [5, 1]}", "range"),
        ("{\"radius\": 2, \"name\": \"../x\"}", "name"),
        ("{\"radius\": 2, \"input\": \"nothing\"}", "array"),
        ("{\"radius\": 2}", "name"),
    ] {
        let r = post(addr, "/api/stores/c/occlusion", body);
        assert!(
            (400..500).contains(&r.status),
            "{body}: {}",
            String::from_utf8_lossy(&r.body)
        );
        assert_eq!(r.json()["field"], field, "{body}: {}", r.json());
    }
    // Writes only from this server's page: a JSON body, this origin.
    let form = request(
        addr,
        "POST",
        "/api/stores/c/occlusion",
        &[("Content-Type", "text/plain")],
        b"{\"radius\": 1}",
    );
    assert_eq!(form.status, 403);
    assert_eq!(form.json()["field"], "content-type");
    let other = request(
        addr,
        "POST",
        "/api/stores/c/occlusion",
        &[
            ("Content-Type", "application/json"),
            ("Origin", "http://evil.example"),
        ],
        b"{\"radius\": 1}",
    );
    assert_eq!(other.status, 403);
    assert_eq!(other.json()["field"], "origin");
    assert_eq!(
        get(addr, "/api/stores/c/jobs/occlusion-99").json()["field"],
        "job"
    );
    // A server that stops with a job running cancels it: nothing staged is left behind.
    let before = volume_files(&served, "occlusion");
    let r = post(addr, "/api/stores/c/occlusion", slow);
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    drop(server);
    assert!(!served.join("occlusion.staging").exists());
    assert!(volume_files(&served, "occlusion") == before);
}
