//! `seisocc serve STORE.zarr [MORE.zarr …]`: the inspection server.

use std::net::IpAddr;
use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use seisocc::serve::{ServeError, ServeOptions, Server};

use super::ingest::parse_size;

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc serve survey.zarr                       http://127.0.0.1:8080/ on this machine only
  seisocc serve a.zarr b.zarr --port 9000 --open  two surveys, the page opened in the browser
  seisocc serve survey.zarr --bind 0.0.0.0        reachable from other machines: prints a URL
                                                  with a generated token (or give --token)
  ssh -L 8080:127.0.0.1:8080 workstation          …or keep it on loopback and tunnel to it

Security: loopback only by default; any other --bind needs a token, checked on every request
(?token=, a cookie the page then holds, or Authorization: Bearer). The Host header must name
the server (against DNS rebinding; --allow-host adds names); no CORS unless --cors ORIGIN;
only the stores named here are served. A client that sends slowly, idles or stops reading is
cut off after --client-timeout; at most --max-connections are open at once.")]
pub struct ServeArgs {
    /// The stores to serve (each written by `seisocc ingest`).
    #[arg(required = true)]
    pub stores: Vec<PathBuf>,
    /// The port (0: any free one).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// The address to listen on; anything but loopback requires a token.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: String,
    /// The token every request must present (generated when binding beyond loopback).
    #[arg(long)]
    pub token: Option<String>,
    /// Memory for decoded bricks and transcoded shards, shared by all clients.
    #[arg(long, default_value = "1GiB", value_parser = parse_size)]
    pub memory: u64,
    /// Allow pages from this origin to call the API (e.g. http://localhost:3000).
    #[arg(long, value_name = "ORIGIN")]
    pub cors: Option<String>,
    /// Another name the server is reached under (the Host header), e.g. a DNS name.
    #[arg(long = "allow-host", value_name = "NAME")]
    pub allow_hosts: Vec<String>,
    /// Default tile size of slices, in voxels.
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u16).range(16..=1024))]
    pub tile: u16,
    /// Connections open at once; one more is answered 503 (Retry-After) and closed.
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub max_connections: u32,
    /// Seconds a client may take to send a request, keep an idle connection open, or leave
    /// its response unread, before its connection is closed.
    #[arg(long, default_value_t = 10, value_name = "SECONDS", value_parser = clap::value_parser!(u32).range(1..=3600))]
    pub client_timeout: u32,
    /// Open the page in the default browser.
    #[arg(long)]
    pub open: bool,
}

pub fn run(args: ServeArgs) -> Result<()> {
    for store in &args.stores {
        super::args::local_only(
            store,
            "copy it to disk, or read it with info, slice, render, spectrum or export",
        )?;
    }
    let bind: IpAddr = args
        .bind
        .parse()
        .map_err(|_| ServeError::Bind(args.bind.clone()))?;
    let mut options = ServeOptions::new(args.stores);
    options.bind = bind;
    options.port = args.port;
    options.token = args.token;
    options.memory = args.memory;
    options.cors = args.cors;
    options.allow_hosts = args.allow_hosts;
    options.tile = args.tile as usize;
    options.limits.connections = args.max_connections as usize;
    options.limits.client_timeout = std::time::Duration::from_secs(args.client_timeout.into());
    let server = Server::start(options)?;
    eprintln!(
        "seisocc serve: {} on {}",
        server.ids.join(", "),
        server.address
    );
    println!("{}", server.url);
    if args.open {
        let _ = std::process::Command::new("xdg-open")
            .arg(&server.url)
            .spawn();
    }
    eprintln!("(Ctrl-C to stop)");
    server.wait_for_interrupt();
    Ok(())
}
