//! What can go wrong: a file that is not a readable dataset, or bad input to the writer.

use thiserror::Error;

use crate::FORMAT_VERSION;

/// Why bytes are not a readable pst dataset. The message says what is wrong, for a person.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ReadError {
    #[error("not an MCAP file (no MCAP magic at its start)")]
    NotMcap,
    #[error("truncated file ({0})")]
    Truncated(String),
    #[error("corrupt file ({0})")]
    Corrupt(String),
    #[error("not a pst dataset ({0})")]
    NotDataset(String),
    #[error(
        "dataset format version {0} is newer than this pst reads ({FORMAT_VERSION}); upgrade pst"
    )]
    Newer(u32),
    /// A readable MCAP whose pst content is wrong: a garbled or missing message or record.
    #[error("{0}")]
    Content(String),
}

impl From<mcap::McapError> for ReadError {
    fn from(error: mcap::McapError) -> Self {
        use mcap::McapError as E;
        match error {
            E::BadMagic => ReadError::NotMcap,
            E::UnexpectedEof => {
                ReadError::Truncated("it ends inside a record, before the MCAP footer".into())
            }
            // The reader's record length limit is the file's size.
            E::RecordTooLarge { .. } | E::ChunkTooLarge(_) => {
                ReadError::Truncated("a record is longer than the rest of the file".into())
            }
            E::BadChunkCrc { .. } => ReadError::Corrupt("chunk CRC mismatch".into()),
            E::BadDataCrc { .. } => ReadError::Corrupt("data section CRC mismatch".into()),
            E::BadSummaryCrc { .. } => ReadError::Corrupt("summary section CRC mismatch".into()),
            E::BytesAfterEndMagic => ReadError::Corrupt("bytes after the MCAP end magic".into()),
            other => ReadError::Corrupt(format!("unreadable MCAP: {other}")),
        }
    }
}

/// Input the writer refuses, naming the argument and what was expected.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{0}")]
pub struct WriteError(pub String);
