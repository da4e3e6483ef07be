//! `krigopt serve` as a library: the JSON-RPC ask/tell server ([`server`]) and the setting up
//! of a session (a problem, a new or resumed optimizer, an output folder that is this
//! session's; [`setup`]).

pub mod server;
pub mod setup;

pub use server::{ServeError, Server, ServerOptions};
pub use setup::{prepare, PreparedSession, SessionRequest};
