//! Shared inputs of the microbenchmarks.
