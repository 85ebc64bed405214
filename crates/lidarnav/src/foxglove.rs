//! `--foxglove ADDR`: the run's Foxglove topics (those of `run.mcap`: [`crate::topics`]) live,
//! over the Foxglove WebSocket protocol, for the Foxglove app's 3D panel.
use std::net::SocketAddr;

use anyhow::Context;
use lidarnav_core::HostTime;
use lidarnav_gcs::{ChannelId, FoxgloveChannel, FoxgloveConfig, FoxgloveHandle, FoxgloveServer};
use lidarnav_record::foxglove::FoxgloveMessage;

use crate::topics::Topic;

/// The Foxglove stream's options.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct FoxgloveArgs {
    /// Serve the live topics of run.mcap (/lidarnav/pose, /tf, /lidarnav/plan,
    /// /lidarnav/points, /lidarnav/map) over the Foxglove WebSocket protocol on this address,
    /// e.g. 127.0.0.1:8765; open the printed ws:// URL (with its token) in Foxglove.
    #[arg(long, value_name = "ADDR")]
    pub foxglove: Option<SocketAddr>,
    /// Allow --foxglove on an address other than loopback (the token is then all that guards
    /// it).
    #[arg(long, requires = "foxglove")]
    pub foxglove_allow_remote: bool,
    /// The Foxglove stream's token (16–128 of A–Z a–z 0–9 - _), given as `?token=` in the
    /// URL; generated and printed if not given.
    #[arg(
        long,
        value_name = "TOKEN",
        requires = "foxglove",
        env = "LIDARNAV_FOXGLOVE_TOKEN"
    )]
    pub foxglove_token: Option<String>,
}

/// A running Foxglove stream with the run's channels.
pub struct FoxgloveLive {
    handle: FoxgloveHandle,
    channels: Vec<(Topic, ChannelId)>,
    errors: u64,
}

/// Starts the stream with `topics` as its channels (JSON messages, JSON schemas: as run.mcap).
pub fn start(args: &FoxgloveArgs, topics: &[Topic]) -> anyhow::Result<Option<FoxgloveLive>> {
    let Some(addr) = args.foxglove else {
        return Ok(None);
    };
    let channels = topics
        .iter()
        .map(|t| FoxgloveChannel {
            topic: t.name().to_string(),
            encoding: lidarnav_record::JSON_ENCODING.to_string(),
            schema_name: t.schema().name().to_string(),
            schema: t.schema().schema(),
            schema_encoding: Some(lidarnav_record::JSON_SCHEMA_ENCODING.to_string()),
        })
        .collect();
    let handle = FoxgloveServer::start(FoxgloveConfig {
        addr,
        allow_remote: args.foxglove_allow_remote,
        token: args.foxglove_token.clone(),
        name: format!("lidarnav {}", env!("CARGO_PKG_VERSION")),
        channels,
    })
    .context("starting the Foxglove stream")?;
    let channels = topics
        .iter()
        .filter_map(|t| handle.channel(t.name()).map(|id| (*t, id)))
        .collect();
    // printed whatever the verbosity: the operator needs it to connect
    eprintln!("foxglove: {}", handle.url());
    Ok(Some(FoxgloveLive {
        handle,
        channels,
        errors: 0,
    }))
}

impl FoxgloveLive {
    fn id(&self, t: Topic) -> Option<ChannelId> {
        self.channels
            .iter()
            .find(|(x, _)| *x == t)
            .map(|(_, id)| *id)
    }

    /// Whether a client subscribes to the topic now.
    pub fn wanted(&self, t: Topic) -> bool {
        self.id(t).is_some_and(|id| self.handle.wanted(id))
    }

    /// Sends the message to the topic's subscribers (newest per client; never waits); not
    /// even encoded when nobody subscribes.
    pub fn publish(&mut self, t: Topic, log_time: HostTime, msg: &FoxgloveMessage) {
        let Some(id) = self.id(t).filter(|id| self.handle.wanted(*id)) else {
            return;
        };
        match msg.to_json() {
            Ok(b) => self
                .handle
                .publish(id, u64::try_from(log_time.as_nanos()).unwrap_or(0), b),
            Err(e) => {
                self.errors += 1;
                if self.errors == 1 {
                    tracing::warn!("Foxglove stream: cannot encode a {} message: {e}", t.name());
                }
            }
        }
    }

    pub fn stats(&self) -> lidarnav_gcs::FoxgloveStats {
        self.handle.stats()
    }
}
