//! Rust mirror of `plugins/include/krigopt_plugin.h`.
