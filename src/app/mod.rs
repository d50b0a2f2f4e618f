//! The application on top of every other layer: the command line ([`cli`]), the commands
//! that are not a study of their own ([`commands`]) and the desktop viewer ([`view`]).

pub mod cli;
pub mod commands;
pub mod view;
