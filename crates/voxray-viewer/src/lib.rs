//! The interactive viewer (work in progress).
