//! Sensor wire formats written by the fake devices, computed independently
//! of reckon's decoders.

/// CRC-8, polynomial 0x07, init 0, no reflection (Water Linked).
pub fn crc8_07(bytes: &[u8]) -> u8 {
    let mut crc = 0u8;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x07
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// A Water Linked `wrz` velocity report (protocol 3).
pub fn wrz(v_frd_m_s: [f64; 3], valid: bool, altitude_m: f64, unix_us: u64) -> String {
    let body = format!(
        "wrz,{:.4},{:.4},{:.4},{},{:.2},{:.4},1e-05;0;0;0;1e-05;0;0;0;1e-05,{},{},200.00,0",
        v_frd_m_s[0],
        v_frd_m_s[1],
        v_frd_m_s[2],
        if valid { "y" } else { "n" },
        altitude_m,
        if valid { 0.005 } else { 10.0 },
        unix_us,
        unix_us + 2000,
    );
    format!("{body}*{:02x}\n", crc8_07(body.as_bytes()))
}

/// NMEA `$HEHDT` true heading.
pub fn hehdt(heading_deg: f64) -> String {
    let body = format!("HEHDT,{heading_deg:.2},T");
    let cs = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{cs:02X}\r\n")
}
