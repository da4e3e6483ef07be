//! Microgrid FOPID frequency-control simulator (MICROGRID.md).
