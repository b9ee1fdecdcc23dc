//! gps_filter
