//! Errors of the BVH reader: every one names the line (1-based) where it was found.

/// What went wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BvhErrorKind {
    #[error("expected {expected}, found end of file")]
    UnexpectedEof { expected: &'static str },
    #[error("expected {expected}, found `{found}`")]
    Expected {
        expected: &'static str,
        found: String,
    },
    #[error("unknown channel `{0}` (expected X/Y/Z position or rotation)")]
    UnknownChannel(String),
    #[error("channel `{0}` listed twice for one joint")]
    DuplicateChannel(String),
    #[error("a joint has {0} channels; at most 6 are possible")]
    TooManyChannels(usize),
    #[error("`{0}` is not a number")]
    NotANumber(String),
    #[error("value `{0}` is not finite")]
    NotFinite(String),
    #[error("frame has {found} values, the hierarchy declares {expected} channels")]
    ChannelCount { expected: usize, found: usize },
    #[error("motion block truncated: header says {expected} frames, file has {found}")]
    TruncatedMotion { expected: usize, found: usize },
    #[error("more frames than the {expected} the header declares")]
    ExtraFrames { expected: usize },
    #[error("the file declares zero frames")]
    ZeroFrames,
    #[error("frame time must be positive and finite, found `{0}`")]
    BadFrameTime(String),
    #[error("joint name `{0}` used twice")]
    DuplicateJoint(String),
    #[error("a second ROOT: only one skeleton per file is supported")]
    MultipleRoots,
    #[error("joint with an empty name")]
    EmptyName,
    #[error("hierarchy nested deeper than {0} joints")]
    TooDeep(usize),
    #[error("more than {0} joints")]
    TooManyJoints(usize),
    #[error("not valid UTF-8 text")]
    NotText,
    #[error("gzip data could not be inflated: {0}")]
    Gzip(String),
}

/// A BVH format error at a line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}: {kind}")]
pub struct BvhError {
    /// 1-based line number (0 when the error is about the whole file, such as bad gzip data).
    pub line: usize,
    pub kind: BvhErrorKind,
}

impl BvhError {
    pub(crate) fn new(line: usize, kind: BvhErrorKind) -> Self {
        Self { line, kind }
    }
}
