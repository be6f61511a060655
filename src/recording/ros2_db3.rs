//! ROS 2 bags' sqlite3 storage (`.db3`) through `rusqlite` (SQLite built in):
//! the `topics` and `messages` tables, messages by receive timestamp, then
//! row id, as `ros2 bag play` orders them. Opened read only, so the input is
//! never written (no journal, no WAL files left beside it).

use std::ops::ControlFlow;
use std::path::Path;

use rusqlite::{Connection, OpenFlags};

use super::{one_line, Topic, Visitor};
use crate::{Error, Result};

/// Every message (`only`: of that topic), by timestamp, with its topic and receive time.
pub(super) fn visit(path: &Path, only: Option<&str>, f: &mut Visitor<'_>) -> Result<()> {
    visit_as(path, path, only, f)
}

/// [`visit`] on the database at `db_path`, named `path` in errors (a decompressed copy).
pub(super) fn visit_as(db_path: &Path, path: &Path, only: Option<&str>, f: &mut Visitor<'_>) -> Result<()> {
    // SQLite opens a missing file read-only with a vague message, and a pipe
    // blocks its open: name the cause first (a decompressed copy is a file).
    if db_path == path {
        crate::io::limits::open_regular(path, super::NEEDS_A_FILE)?;
    }
    std::fs::metadata(db_path).map_err(|e| Error::io(path, e))?;
    let bad = |e: rusqlite::Error| Error::file(path, format!("not a readable ROS 2 sqlite3 bag: {}", one_line(&e)));
    let db =
        Connection::open_with_flags(db_path, OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX).map_err(bad)?;
    let mut topics: Vec<(i64, Topic)> = Vec::new();
    {
        let mut q = db.prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id").map_err(bad)?;
        let rows = q
            .query_map([], |r| {
                let topic = Topic { name: r.get(1)?, msg_type: r.get(2)?, encoding: r.get(3)? };
                Ok((r.get::<_, i64>(0)?, topic))
            })
            .map_err(bad)?;
        for row in rows {
            topics.push(row.map_err(bad)?);
        }
    }
    // Only the wanted topic's rows are read (integer ids from the table itself, so formatting them in is safe).
    let filter = match only {
        Some(t) => {
            let ids: Vec<String> = topics.iter().filter(|(_, x)| x.name == t).map(|(id, _)| id.to_string()).collect();
            format!("WHERE topic_id IN ({})", ids.join(", "))
        }
        None => String::new(),
    };
    let sql = format!("SELECT topic_id, timestamp, data FROM messages {filter} ORDER BY timestamp, id");
    let mut q = db.prepare(&sql).map_err(bad)?;
    let mut rows = q.query([]).map_err(bad)?;
    while let Some(row) = rows.next().map_err(bad)? {
        let topic_id: i64 = row.get(0).map_err(bad)?;
        let Some((_, topic)) = topics.iter().find(|(id, _)| *id == topic_id) else {
            return Err(Error::file(path, format!("malformed ROS 2 bag: a message on unknown topic id {topic_id}")));
        };
        let time: i64 = row.get(1).map_err(bad)?;
        let data = row.get_ref(2).map_err(bad)?.as_blob().map_err(|e| bad(e.into()))?;
        if let ControlFlow::Break(()) = f(topic, time.max(0) as u64, data)? {
            return Ok(());
        }
    }
    Ok(())
}
