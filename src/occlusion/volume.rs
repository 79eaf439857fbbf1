//! (driver: in progress)
