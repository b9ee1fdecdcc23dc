//! Bytes → samples for the fast run: the one place where the simulator's
//! wire output is turned back into navigator [`Input`]s.
//!
//! [`PortDecoder`] runs the real sans-IO parsers of [`crate::sensors`]
//! (`build_decoder(format).push(bytes, receive_time_us)`), so a fast run
//! exercises exactly the code that reads the devices at sea.
//! [`ReferenceDecoder`] is a small independent decoder of the formats the
//! simulator emits (every checksum checked); tests use it to cross-check the
//! emitters and the real parsers against each other.

use super::scenario::{DvlFormat, Scenario};
use super::simulator::Port;
use super::wire::{crc8_wl, nmea_checksum};
use crate::sample::{DvlSample, GpsSample, HeadingSample, Input};
use crate::sensors::{build_decoder, Decoded, Decoder, DecoderOptions, Format};

/// The wire format the simulator speaks on a port.
pub fn port_format(scenario: &Scenario, port: Port) -> Format {
    match port {
        Port::Dvl => match scenario.dvl.format {
            DvlFormat::Wrz => Format::WlSerial,
            DvlFormat::Pd6 => Format::Pd6,
        },
        Port::Heading | Port::Gnss => Format::Nmea,
    }
}

/// The real decoder for one simulated serial port.
pub struct PortDecoder {
    port: Port,
    inner: Box<dyn Decoder>,
    items: Vec<Decoded>,
}

impl PortDecoder {
    pub fn new(scenario: &Scenario, port: Port) -> PortDecoder {
        PortDecoder {
            port,
            inner: build_decoder(port_format(scenario, port), &DecoderOptions::default()),
            items: Vec::new(),
        }
    }

    pub fn port(&self) -> Port {
        self.port
    }

    /// Lines or frames the parser rejected so far.
    pub fn rejected(&self) -> u64 {
        self.inner.rejects().total()
    }

    /// Feed bytes received at `receive_time_us`; returns the completed samples.
    pub fn push(&mut self, bytes: &[u8], receive_time_us: u64) -> Vec<Input> {
        let mut out = Vec::new();
        self.push_into(bytes, receive_time_us, &mut out);
        out
    }

    /// [`Self::push`], appending the samples to `out`.
    pub fn push_into(&mut self, bytes: &[u8], receive_time_us: u64, out: &mut Vec<Input>) {
        self.items.clear();
        self.inner
            .push_into(bytes, receive_time_us, &mut self.items);
        out.extend(self.items.drain(..).filter_map(|d| match d {
            Decoded::Dvl(s) => Some(Input::Dvl(s)),
            Decoded::Heading(s) => Some(Input::Heading(s)),
            Decoded::Gps(s) => Some(Input::Gps(s)),
            Decoded::Other(_) => None,
        }));
    }
}

/// An independent minimal decoder of what the simulator emits.
pub struct ReferenceDecoder {
    port: Port,
    line: Vec<u8>,
    pd6_bs: Option<DvlSample>,
    /// Lines rejected (bad checksum, malformed).
    pub rejected: u64,
}

impl ReferenceDecoder {
    pub fn new(port: Port) -> ReferenceDecoder {
        ReferenceDecoder {
            port,
            line: Vec::new(),
            pd6_bs: None,
            rejected: 0,
        }
    }

    pub fn port(&self) -> Port {
        self.port
    }

    /// Feed bytes received at `receive_time_us`; returns the completed samples.
    pub fn push(&mut self, bytes: &[u8], receive_time_us: u64) -> Vec<Input> {
        let mut out = Vec::new();
        for &b in bytes {
            if b == b'\n' || b == b'\r' {
                if !self.line.is_empty() {
                    let line = std::mem::take(&mut self.line);
                    match std::str::from_utf8(&line) {
                        Ok(l) => {
                            if let Some(i) = self.parse(l, receive_time_us) {
                                out.push(i);
                            }
                        }
                        Err(_) => self.rejected += 1,
                    }
                }
            } else if self.line.len() < 512 {
                self.line.push(b);
            } else {
                self.line.clear();
                self.rejected += 1;
            }
        }
        out
    }

    fn parse(&mut self, l: &str, t: u64) -> Option<Input> {
        // Outer None: rejected line; inner None: accepted, no sample.
        let r = if l.starts_with("wr") {
            self.wl(l, t).map(Some)
        } else if l.starts_with(':') {
            self.pd6(l, t)
        } else if l.starts_with('$') {
            self.nmea(l, t)
        } else {
            None
        };
        if r.is_none() {
            self.rejected += 1;
        }
        r.flatten()
    }

    fn wl(&mut self, l: &str, t: u64) -> Option<Input> {
        let (body, cs) = l.rsplit_once('*')?;
        if u8::from_str_radix(cs, 16).ok()? != crc8_wl(body.as_bytes()) {
            return None;
        }
        let f: Vec<&str> = body.split(',').collect();
        if f[0] != "wrz" || f.len() != 12 {
            return None;
        }
        let n = |i: usize| f[i].parse::<f64>().ok();
        let cov: Vec<f64> = f[7].split(';').filter_map(|x| x.parse().ok()).collect();
        Some(Input::Dvl(DvlSample {
            time_us: t,
            velocity_frd_m_s: [n(1)?, n(2)?, n(3)?],
            valid: f[4] == "y",
            fom_m_s: n(6),
            covariance_frd: (cov.len() == 9).then(|| {
                let mut c = [0.0; 9];
                c.copy_from_slice(&cov);
                c
            }),
            altitude_m: n(5),
            device_time_of_validity_us: f[8].parse().ok(),
        }))
    }

    fn pd6(&mut self, l: &str, t: u64) -> Option<Option<Input>> {
        let f: Vec<&str> = l.split(',').map(str::trim).collect();
        match f[0] {
            ":BS" if f.len() == 5 => {
                let n = |i: usize| f[i].parse::<f64>().ok();
                let (tr, lo, no) = (n(1)?, n(2)?, n(3)?);
                let valid = f[4] == "A" && tr > -32768.0 && lo > -32768.0;
                self.pd6_bs = Some(DvlSample {
                    time_us: t,
                    velocity_frd_m_s: if valid {
                        [lo / 1000.0, tr / 1000.0, -no / 1000.0]
                    } else {
                        [0.0; 3]
                    },
                    valid,
                    fom_m_s: None,
                    covariance_frd: None,
                    altitude_m: None,
                    device_time_of_validity_us: None,
                });
                Some(None)
            }
            ":BD" if f.len() == 6 => {
                let mut s = self.pd6_bs.take()?;
                let range: f64 = f[4].parse().ok()?;
                s.altitude_m = (range > 0.0).then_some(range);
                s.time_us = t;
                Some(Some(Input::Dvl(s)))
            }
            ":SA" | ":TS" | ":BI" => Some(None),
            _ => None,
        }
    }

    fn nmea(&mut self, l: &str, t: u64) -> Option<Option<Input>> {
        let (body, cs) = l[1..].rsplit_once('*')?;
        if u8::from_str_radix(cs, 16).ok()? != nmea_checksum(body.as_bytes()) {
            return None;
        }
        let f: Vec<&str> = body.split(',').collect();
        if f[0].len() != 5 {
            return None;
        }
        match &f[0][2..] {
            "HDT" | "THS" if f.len() >= 3 => {
                let h: f64 = f[1].parse().ok()?;
                let valid = &f[0][2..] == "HDT" || f[2] != "V";
                Some(Some(Input::Heading(HeadingSample {
                    time_us: t,
                    heading_deg: h,
                    roll_deg: None,
                    pitch_deg: None,
                    valid,
                })))
            }
            "GGA" if f.len() >= 10 => {
                let q: u8 = f[6].parse().ok()?;
                if q == 0 {
                    // No fix: reported as such (fix type 1), as the real parser does.
                    return Some(Some(Input::Gps(GpsSample {
                        time_us: t,
                        lat_deg: 0.0,
                        lon_deg: 0.0,
                        alt_m: f64::NAN,
                        fix_type: 1,
                        h_acc_m: None,
                        hdop: None,
                        satellites: f[7].parse().ok(),
                    })));
                }
                let dm = |s: &str, deg_digits: usize| -> Option<f64> {
                    let d: f64 = s.get(..deg_digits)?.parse().ok()?;
                    let m: f64 = s.get(deg_digits..)?.parse().ok()?;
                    Some(d + m / 60.0)
                };
                let mut lat = dm(f[2], 2)?;
                if f[3] == "S" {
                    lat = -lat;
                }
                let mut lon = dm(f[4], 3)?;
                if f[5] == "W" {
                    lon = -lon;
                }
                let fix_type = match q {
                    2 => 4,
                    4 => 6,
                    5 => 5,
                    6 => 0,
                    _ => 3,
                };
                Some(Some(Input::Gps(GpsSample {
                    time_us: t,
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_m: f[9].parse().unwrap_or(0.0),
                    fix_type,
                    h_acc_m: None,
                    hdop: f[8].parse().ok(),
                    satellites: f[7].parse().ok(),
                })))
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_verified_vectors_split_anywhere() {
        let mut d = ReferenceDecoder::new(Port::Dvl);
        let line = b"wrz,0.120,-0.400,2.000,y,1.30,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1*50\n";
        assert!(d.push(&line[..20], 1).is_empty());
        let out = d.push(&line[20..], 2);
        match out.as_slice() {
            [Input::Dvl(s)] => {
                assert_eq!(s.time_us, 2);
                assert_eq!(s.velocity_frd_m_s, [0.12, -0.4, 2.0]);
                assert!(s.valid);
                assert_eq!(s.altitude_m, Some(1.3));
            }
            o => panic!("{o:?}"),
        }
        assert!(d.push(b"wrz,0.120,-0.400,2.000,y,1.30,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1*51\n", 3).is_empty());
        assert_eq!(d.rejected, 1);
        let mut h = ReferenceDecoder::new(Port::Heading);
        let out = h.push(b"$HETHS,191.75,A*16\r\n$HEHDT,116.581,T*25\r\n", 5);
        assert_eq!(out.len(), 2);
        let mut g = ReferenceDecoder::new(Port::Gnss);
        let out = g.push(
            b"$GNGGA,001043.00,4404.14036,N,12118.85961,W,1,12,0.98,1113.0,M,-21.3,M,,*47\r\n",
            9,
        );
        match out.as_slice() {
            [Input::Gps(s)] => {
                assert!((s.lat_deg - (44.0 + 4.14036 / 60.0)).abs() < 1e-12);
                assert!((s.lon_deg + 121.0 + 18.85961 / 60.0).abs() < 1e-12);
                assert_eq!(s.satellites, Some(12));
            }
            o => panic!("{o:?}"),
        }
    }
}
