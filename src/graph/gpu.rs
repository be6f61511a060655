//! GPU executor (next).
