//! `poke echo TOPIC`: the decoded messages of a topic, one per line.

use crate::json_message::JsonMessage;
use crate::topic::{dispatch, exists, Opener, Topic, TopicHandler};
use anyhow::{anyhow, Context};
use iceoryx2::node::Node;
use iceoryx2::prelude::ZeroCopySend;
use poke_contract::services::{self, Ipc};
use poke_contract::Domain;
use std::io::Write;
use std::time::Duration;

/// `poke echo`: print a topic's messages as they arrive.
#[derive(Debug, Clone, clap::Args)]
pub struct EchoArgs {
    /// The topic: a service name (`poke/hw/joint_state`) or its last part
    /// (`joint_state`, `status`, `object_pose`, `image`, ...).
    pub topic: String,
    /// One JSON object per line (the recorder's JSON), instead of text.
    #[arg(long)]
    pub json: bool,
    /// Stop after N messages (default: until Ctrl-C).
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
    /// iceoryx2 domain of the set.
    #[arg(long, default_value = "default", value_parser = crate::parse_domain)]
    pub domain: Domain,
}

/// Prints the messages of `args.topic` to stdout until `--count` or a
/// termination signal (install the handler first, `poke_runtime::process`).
pub fn run(args: EchoArgs) -> anyhow::Result<()> {
    let topic = Topic::parse(&args.topic)?;
    let node = services::create_node(&args.domain, "tools.echo").context("cannot create the echo node")?;
    if !exists(&node, topic.name()) {
        return Err(anyhow!("topic {} does not exist in domain {} (is the set running?)", topic.name(), args.domain));
    }
    let mut echo = Echo { node: &node, json: args.json, count: args.count, out: std::io::stdout().lock() };
    dispatch(topic, &mut echo)
}

struct Echo<'a, W: Write> {
    node: &'a Node<Ipc>,
    json: bool,
    count: Option<u64>,
    out: W,
}

/// Poll period: the smallest subscriber buffer (joint commands, 4) lasts 4 ms.
const POLL: Duration = Duration::from_millis(1);

impl<W: Write> Echo<'_, W> {
    /// Writes one line; false when done (count reached, or stdout closed).
    fn line(&mut self, text: &str, printed: &mut u64) -> bool {
        if writeln!(self.out, "{text}").is_err() {
            return false; // a closed pipe (`| head`) ends the echo
        }
        *printed += 1;
        self.count.is_none_or(|c| *printed < c)
    }
    fn go_on(&mut self) -> bool {
        let _ = self.out.flush();
        std::thread::sleep(POLL);
        !poke_runtime::process::termination_requested()
    }
}

impl<W: Write> TopicHandler for Echo<'_, W> {
    type Output = anyhow::Result<()>;

    fn message<M>(&mut self, topic: Topic, open: Opener<M>) -> anyhow::Result<()>
    where
        M: JsonMessage + core::fmt::Debug + ZeroCopySend + 'static,
    {
        let sub = open(self.node)?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow!("cannot subscribe to {}: {e:?}", topic.name()))?;
        let mut printed = 0;
        if self.count == Some(0) {
            return Ok(());
        }
        loop {
            while let Ok(Some(s)) = sub.receive() {
                let m = *s.payload();
                let text = if self.json { m.to_json().to_string() } else { m.to_text() };
                if !self.line(&text, &mut printed) {
                    return Ok(());
                }
            }
            if !self.go_on() {
                return Ok(());
            }
        }
    }

    fn image(&mut self, topic: Topic) -> anyhow::Result<()> {
        let sub = services::camera_image(self.node)?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow!("cannot subscribe to {}: {e:?}", topic.name()))?;
        let mut printed = 0;
        if self.count == Some(0) {
            return Ok(());
        }
        loop {
            while let Ok(Some(s)) = sub.receive() {
                let h = *s.user_header();
                let bytes = s.payload().len();
                let text = if self.json {
                    let mut v = h.to_json();
                    v["bytes"] = serde_json::json!(bytes);
                    v.to_string()
                } else {
                    format!("{} bytes={bytes}", h.to_text())
                };
                if !self.line(&text, &mut printed) {
                    return Ok(());
                }
            }
            if !self.go_on() {
                return Ok(());
            }
        }
    }
}
