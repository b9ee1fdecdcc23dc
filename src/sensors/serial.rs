//! Serial input (tokio-serial).
