//! Sensor protocol decoders (sans-IO) and serial/network input.
