//! Analytic test functions as a krigopt plugin.
