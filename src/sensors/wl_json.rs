//! Water Linked DVL TCP JSON (port 16171, one object per line).
//!
//! `type`: `velocity` (→ DVL sample, plus one transducer report per beam),
//! `velocity_water` (→ water track), `position_local` (→ dead reckoning),
//! `response` (→ reply). Axes as the serial protocol: FRD as is.

use super::line::{LineDecoder, LineParser};
use super::{dvl, Decoded, Reject, ReplyKind, Report, MAX_JSON_LINE};
use crate::sample::DvlSample;
use serde::Deserialize;

/// The default TCP port of the Water Linked JSON interface.
pub const WL_JSON_PORT: u16 = 16171;

/// The JSON line of a Water Linked command, e.g. `reset_dead_reckoning`.
pub fn json_command(command: &str) -> String {
    format!("{}\n", serde_json::json!({ "command": command }))
}

#[derive(Deserialize)]
struct Transducer {
    id: Option<u8>,
    velocity: Option<f64>,
    distance: Option<f64>,
    rssi: Option<f64>,
    nsd: Option<f64>,
}

#[derive(Deserialize)]
struct Message {
    #[serde(rename = "type")]
    kind: String,
    vx: Option<f64>,
    vy: Option<f64>,
    vz: Option<f64>,
    fom: Option<f64>,
    covariance: Option<[[f64; 3]; 3]>,
    altitude: Option<f64>,
    transducers: Option<Vec<Transducer>>,
    velocity_valid: Option<bool>,
    time_of_validity: Option<f64>,
    ts: Option<f64>,
    x: Option<f64>,
    y: Option<f64>,
    z: Option<f64>,
    std: Option<f64>,
    roll: Option<f64>,
    pitch: Option<f64>,
    yaw: Option<f64>,
    status: Option<i64>,
}

/// Water Linked JSON line parser.
#[derive(Debug, Clone, Default)]
pub struct WlJsonParser;

pub type WlJsonDecoder = LineDecoder<WlJsonParser>;

pub fn decoder() -> WlJsonDecoder {
    LineDecoder::new(WlJsonParser, MAX_JSON_LINE)
}

fn req(v: Option<f64>) -> Result<f64, Reject> {
    v.filter(|x| x.is_finite()).ok_or(Reject::Malformed)
}

fn velocity(m: &Message, t: u64) -> Result<DvlSample, Reject> {
    let v = [req(m.vx)?, req(m.vy)?, req(m.vz)?];
    let mut s = dvl(t, v, m.velocity_valid.ok_or(Reject::Malformed)?);
    s.fom_m_s = m.fom.filter(|x| x.is_finite());
    s.altitude_m = m.altitude.filter(|x| x.is_finite());
    s.covariance_frd = m.covariance.map(|c| {
        [
            c[0][0], c[0][1], c[0][2], c[1][0], c[1][1], c[1][2], c[2][0], c[2][1], c[2][2],
        ]
    });
    s.device_time_of_validity_us = m
        .time_of_validity
        .filter(|x| (0.0..1.8e19).contains(x))
        .map(|x| x as u64);
    Ok(s)
}

impl LineParser for WlJsonParser {
    fn is_start(&self, at: &[u8]) -> bool {
        at.first() == Some(&b'{')
    }

    fn start_byte(&self) -> Option<u8> {
        Some(b'{')
    }

    fn parse_line(&mut self, line: &[u8], t: u64, out: &mut Vec<Decoded>) -> Result<(), Reject> {
        let line = line.trim_ascii();
        if line.first() != Some(&b'{') {
            return Err(Reject::UnknownSentence);
        }
        let m: Message = serde_json::from_slice(line).map_err(|_| Reject::Malformed)?;
        match m.kind.as_str() {
            "velocity" => {
                let s = velocity(&m, t)?;
                out.push(Decoded::Dvl(s));
                for tr in m.transducers.iter().flatten() {
                    out.push(Decoded::Other(Report::Transducer {
                        time_us: t,
                        beam: tr.id.unwrap_or(0),
                        velocity_m_s: tr.velocity.unwrap_or(f64::NAN),
                        distance_m: tr.distance.unwrap_or(-1.0),
                        rssi_dbm: tr.rssi.unwrap_or(f64::NAN),
                        nsd_dbm: tr.nsd.unwrap_or(f64::NAN),
                    }));
                }
            }
            "velocity_water" => out.push(Decoded::Other(Report::WaterTrack(velocity(&m, t)?))),
            "position_local" => out.push(Decoded::Other(Report::DeadReckoning {
                time_us: t,
                device_time_stamp: req(m.ts)?,
                position_frd_m: [req(m.x)?, req(m.y)?, req(m.z)?],
                position_std_m: req(m.std)?,
                roll_deg: req(m.roll)?,
                pitch_deg: req(m.pitch)?,
                yaw_deg: req(m.yaw)?,
                status: m.status.unwrap_or(0),
            })),
            "response" => out.push(Decoded::Other(Report::Reply {
                time_us: t,
                kind: ReplyKind::Response,
                fields: String::from_utf8_lossy(line).into_owned(),
            })),
            _ => return Err(Reject::UnknownSentence),
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::sensors::Decoder;

    pub(crate) const VELOCITY: &str = r#"{"time":106.39,"vx":0.12,"vy":-0.4,"vz":0.02,"fom":0.0016,"covariance":[[1e-6,0,0],[0,2e-6,0],[0,0,3e-6]],"altitude":4.95,"transducers":[{"id":0,"velocity":0.1,"distance":5.5,"rssi":-30.4,"nsd":-88.7,"beam_valid":true},{"id":1,"velocity":0.1,"distance":5.6,"rssi":-31.0,"nsd":-88.0,"beam_valid":true}],"velocity_valid":true,"status":0,"format":"json_v3.1","type":"velocity","time_of_validity":1638191471563017,"time_of_transmission":1638191471752336}"#;

    #[test]
    fn velocity_position_response() {
        let mut d = decoder();
        let input = format!(
            "{VELOCITY}\n{}\n{}\n{}\n",
            r#"{"ts":49056.809,"x":0.41,"y":0.15,"z":1.23,"std":0.4,"roll":53.9,"pitch":13.0,"yaw":19.3,"type":"position_local","status":0,"format":"json_v3.1"}"#,
            r#"{"response_to":"reset_dead_reckoning","success":true,"error_message":"","result":null,"format":"json_v3.1","type":"response"}"#,
            r#"{"vx":0,"vy":0,"vz":0,"fom":10,"covariance":null,"altitude":-1,"velocity_valid":false,"type":"velocity_water"}"#,
        );
        let out = d.push(input.as_bytes(), 3);
        assert_eq!(d.rejects().total(), 0, "{:?}", d.rejects());
        let Decoded::Dvl(s) = &out[0] else {
            panic!("{out:?}")
        };
        assert_eq!(s.velocity_frd_m_s, [0.12, -0.4, 0.02]);
        assert!(s.valid);
        assert_eq!(s.altitude_m, Some(4.95));
        assert_eq!(s.device_time_of_validity_us, Some(1638191471563017));
        assert_eq!(s.covariance_frd.unwrap()[4], 2e-6);
        assert!(matches!(
            out[2],
            Decoded::Other(Report::Transducer { beam: 1, .. })
        ));
        assert!(
            matches!(out[3], Decoded::Other(Report::DeadReckoning { yaw_deg, .. }) if yaw_deg == 19.3)
        );
        assert!(matches!(
            out[4],
            Decoded::Other(Report::Reply {
                kind: ReplyKind::Response,
                ..
            })
        ));
        assert!(matches!(&out[5], Decoded::Other(Report::WaterTrack(s)) if !s.valid));
        assert_eq!(
            json_command("reset_dead_reckoning"),
            "{\"command\":\"reset_dead_reckoning\"}\n"
        );
    }

    #[test]
    fn rejects() {
        let mut d = decoder();
        let input = "{\"type\":\"velocity\"}\n{oops\nhello\n{\"type\":\"other\"}\n";
        assert!(d.push(input.as_bytes(), 0).is_empty());
        let r = d.rejects();
        assert_eq!((r.malformed, r.unknown_sentence), (2, 2), "{r:?}");
    }
}
