//! MAVLink link: inbound decoding, outbound encoders, the project dialect.
