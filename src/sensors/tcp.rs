//! Water Linked TCP JSON input.
