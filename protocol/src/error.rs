//! Why a byte stream was refused. Every decoder returns one of these instead of
//! panicking or allocating what a hostile length asks for.

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("truncated: {what} needs {need} more bytes")]
    Truncated { what: &'static str, need: usize },
    #[error("{what} of {len} bytes is over the limit of {limit}")]
    TooLong { what: &'static str, len: u64, limit: u64 },
    #[error("negative {what}: {value}")]
    Negative { what: &'static str, value: i64 },
    #[error("lists nested deeper than {limit}")]
    TooDeep { limit: usize },
    #[error("unknown {what} tag {tag:#x}")]
    UnknownTag { what: &'static str, tag: i32 },
    #[error("{what} is not valid UTF-8")]
    NotUtf8 { what: &'static str },
    #[error("bad {what}: {detail}")]
    Malformed { what: &'static str, detail: String },
    #[error("{0}")]
    Io(String),
}

impl From<std::io::Error> for WireError {
    fn from(e: std::io::Error) -> Self {
        WireError::Io(e.to_string())
    }
}

pub type Result<T> = std::result::Result<T, WireError>;
