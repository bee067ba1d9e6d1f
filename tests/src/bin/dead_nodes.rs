//! Leaves dead iceoryx2 nodes behind, as crashed processes do: creates `--nodes` nodes with
//! `--services` publish-subscribe services each (a publisher and a subscriber on every one) under
//! the isolation of CLEARANCE_IOX_PREFIX / CLEARANCE_IOX_ROOT, prints `ready`, then kills itself
//! with SIGKILL, so that nothing of it is removed. The supervisor's janitor has them to remove
//! (tests/tests/supervision.rs).

use std::io::Write;

use anyhow::{anyhow, Result};
use clap::Parser;
use clearance_supervisor::iox::Isolation;
use iceoryx2::prelude::*;

#[derive(Parser)]
struct Args {
    #[arg(long)]
    nodes: usize,
    #[arg(long)]
    services: usize,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let cfg = Isolation {
        prefix: std::env::var("CLEARANCE_IOX_PREFIX").ok(),
        root: std::env::var("CLEARANCE_IOX_ROOT").ok(),
    }
    .iceoryx_config()?;
    let mut nodes = Vec::new();
    let mut ports = Vec::new();
    for n in 0..args.nodes {
        let node = NodeBuilder::new()
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| anyhow!("node {n}: {e:?}"))?;
        for s in 0..args.services {
            let name = ServiceName::new(&format!("e2e/dead_nodes/{}/{n}/{s}", std::process::id()))
                .map_err(|e| anyhow!("{e:?}"))?;
            let service = node
                .service_builder(&name)
                .publish_subscribe::<u64>()
                .create()
                .map_err(|e| anyhow!("service {n}/{s}: {e:?}"))?;
            let publisher = service
                .publisher_builder()
                .create()
                .map_err(|e| anyhow!("publisher {n}/{s}: {e:?}"))?;
            let subscriber = service
                .subscriber_builder()
                .create()
                .map_err(|e| anyhow!("subscriber {n}/{s}: {e:?}"))?;
            ports.push((service, publisher, subscriber));
        }
        nodes.push(node);
    }
    println!("ready");
    std::io::stdout().flush()?;
    // SAFETY: plain syscall on ourselves; nothing is dropped, so nothing is removed.
    unsafe { libc::raise(libc::SIGKILL) };
    unreachable!("SIGKILL returned")
}
