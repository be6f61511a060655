//! MCAP files (plain, or the storage of a ROS 2 bag) through the `mcap`
//! crate's linear message stream: file order, chunks decompressed (lz4,
//! zstd) and their CRCs checked, the end magic required (a cut recording is
//! an error, not a silently shorter sequence).

use std::ops::ControlFlow;
use std::path::Path;

use mcap::read::{Options, RawMessageStream};

use super::{one_line, Topic, Visitor};
use crate::{Error, Result};

/// Every message in file order (`only`: of that topic), with its topic and log time.
pub(super) fn visit(path: &Path, only: Option<&str>, f: &mut Visitor<'_>) -> Result<()> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    // SAFETY: the map is read only; like any reader of a file, one that another
    // process truncates while we read it gives wrong bytes (here possibly SIGBUS).
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
    visit_bytes(path, &map, only, f)
}

/// [`visit`] on the file's bytes (`path` names it in errors).
pub(super) fn visit_bytes(path: &Path, map: &[u8], only: Option<&str>, f: &mut Visitor<'_>) -> Result<()> {
    let bad = |e: mcap::McapError| Error::file(path, format!("malformed MCAP: {}", one_line(&e)));
    let mut stream = RawMessageStream::new_with_options(map, Options::ValidateChunkCrcs.into()).map_err(bad)?;
    let mut topics: Vec<(u16, Topic)> = Vec::new();
    while let Some(message) = stream.next() {
        let message = message.map_err(bad)?;
        let id = message.header.channel_id;
        let i = match topics.iter().position(|(c, _)| *c == id) {
            Some(i) => i,
            None => {
                let channel =
                    stream.get_channel(id).ok_or_else(|| Error::file(path, format!("malformed MCAP: unknown channel {id}")))?;
                let msg_type = channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
                topics.push((id, Topic { name: channel.topic.clone(), msg_type, encoding: channel.message_encoding.clone() }));
                topics.len() - 1
            }
        };
        let topic = &topics[i].1;
        if only.is_some_and(|t| t != topic.name) {
            continue;
        }
        if let ControlFlow::Break(()) = f(topic, message.header.log_time, &message.data)? {
            return Ok(());
        }
    }
    Ok(())
}
