//! The `inertial-platform` command.
