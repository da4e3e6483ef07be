//! Plugin glue for the krigopt C ABI (PLUGIN_ABI.md).
//!
//! TODO: implement the `krigopt-plugin` SDK trait and export macro once `plugins/sdk` offers
//! them.
