//! Dynamic model of the SRC-Bot.
