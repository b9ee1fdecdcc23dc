//! The ArduSub parameters of the SITL experiment (docs/sitl.md), and
//! loading them with PARAM_SET, each checked by the PARAM_VALUE that
//! ArduPilot sends back (it answers a PARAM_SET with the stored value; a
//! PARAM_REQUEST_READ asks again). Pure: the caller sends what
//! [`ParamLoader::due`] asks and feeds back every PARAM_VALUE.

/// Which receiver the SITL simulates as GPS1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gps1 {
    /// `SIM_GPS1_TYPE = 5` (NMEA, GGA quality 1): a plain 3D fix (type 3),
    /// as most vehicles' receivers report.
    Fix3d,
    /// `SIM_GPS1_TYPE = 1` (u-blox, ArduPilot SITL's default): NAV-PVT with
    /// carrier solution "fixed", i.e. an RTK fix (type 6).
    Rtk,
}

impl Gps1 {
    /// `--gps1 3d|rtk`.
    pub fn from_flag(s: &str) -> anyhow::Result<Gps1> {
        match s {
            "3d" => Ok(Gps1::Fix3d),
            "rtk" => Ok(Gps1::Rtk),
            _ => anyhow::bail!("--gps1 {s}: expected 3d or rtk"),
        }
    }
}

/// The parameters, in the order they are set (SITL ones last).
pub fn experiment_params(gps1: Gps1) -> Vec<(&'static str, f32)> {
    let (gps_type, sim_type) = match gps1 {
        // GPS1_TYPE 5 (NMEA) rather than 1 (auto): no baud-rate detection.
        Gps1::Fix3d => (5.0, 5.0),
        Gps1::Rtk => (1.0, 1.0),
    };
    vec![
        ("GPS1_TYPE", gps_type),
        ("GPS2_TYPE", 14.0),
        ("GPS_AUTO_SWITCH", 1.0),
        ("GPS_PRIMARY", 0.0),
        ("EK3_SRC1_POSXY", 3.0),
        ("EK3_SRC1_VELXY", 3.0),
        ("EK3_SRC1_POSZ", 1.0),
        ("SIM_GPS1_TYPE", sim_type),
        ("SIM_GPS1_ENABLE", 1.0),
    ]
}

/// The same parameters as a `.parm` file (`ardusub --defaults sub.parm,FILE`).
pub fn parm_file(gps1: Gps1) -> String {
    let mut s = String::from(
        "# Written by `reckon sim --write-parm`: the ArduSub SITL parameters of docs/sitl.md.\n\
         # ardusub --model vectored --defaults Tools/autotest/default_params/sub.parm,THIS_FILE ...\n",
    );
    for (name, value) in experiment_params(gps1) {
        s.push_str(&format!("{name} {value}\n"));
    }
    s
}

/// Seconds between attempts at one parameter.
pub const RETRY_S: f64 = 1.5;
/// Attempts before a parameter counts as refused.
pub const ATTEMPTS: u32 = 3;

/// What to send now.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamRequest {
    /// PARAM_SET, then PARAM_REQUEST_READ of the same name.
    Set { name: &'static str, value: f32 },
}

/// The outcome of one parameter.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamOutcome {
    /// Read back with the value set.
    Confirmed,
    /// Read back with another value (ArduPilot refused or clamped it).
    Differs { read_back: f32 },
    /// No PARAM_VALUE for it after [`ATTEMPTS`] attempts (an unknown name).
    NoAnswer,
}

/// Sets the parameters one at a time.
#[derive(Debug)]
pub struct ParamLoader {
    params: Vec<(&'static str, f32)>,
    next: usize,
    attempts: u32,
    last_sent_s: Option<f64>,
    outcomes: Vec<(&'static str, f32, ParamOutcome)>,
}

impl ParamLoader {
    pub fn new(params: Vec<(&'static str, f32)>) -> ParamLoader {
        ParamLoader {
            params,
            next: 0,
            attempts: 0,
            last_sent_s: None,
            outcomes: Vec::new(),
        }
    }

    /// Every parameter has an outcome.
    pub fn finished(&self) -> bool {
        self.next >= self.params.len()
    }

    /// The outcomes so far, in order.
    pub fn outcomes(&self) -> &[(&'static str, f32, ParamOutcome)] {
        &self.outcomes
    }

    fn conclude(&mut self, outcome: ParamOutcome) {
        let (name, value) = self.params[self.next];
        self.outcomes.push((name, value, outcome));
        self.next += 1;
        self.attempts = 0;
        self.last_sent_s = None;
    }

    /// What to send at `now_s`, if anything.
    pub fn due(&mut self, now_s: f64) -> Option<ParamRequest> {
        if self.finished() {
            return None;
        }
        if self
            .last_sent_s
            .is_some_and(|t| now_s - t < RETRY_S && now_s >= t)
        {
            return None;
        }
        if self.attempts >= ATTEMPTS {
            self.conclude(ParamOutcome::NoAnswer);
            return self.due(now_s);
        }
        self.attempts += 1;
        self.last_sent_s = Some(now_s);
        let (name, value) = self.params[self.next];
        Some(ParamRequest::Set { name, value })
    }

    /// A PARAM_VALUE arrived (any name: others are ignored).
    pub fn on_param_value(&mut self, name: &str, value: f32) {
        if self.finished() || self.last_sent_s.is_none() {
            return;
        }
        let (want_name, want) = self.params[self.next];
        if name != want_name {
            return;
        }
        // Integer parameters come back exactly; a float within its f32 step.
        if (value - want).abs() <= 1e-4 * want.abs().max(1.0) {
            self.conclude(ParamOutcome::Confirmed);
        } else {
            self.conclude(ParamOutcome::Differs { read_back: value });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_parameter_is_set_until_read_back() {
        let mut l = ParamLoader::new(vec![("A", 1.0), ("B", 14.0), ("C", 3.0)]);
        assert_eq!(
            l.due(0.0),
            Some(ParamRequest::Set {
                name: "A",
                value: 1.0
            })
        );
        // Nothing new before the retry time, and a PARAM_VALUE of another
        // parameter does not count.
        assert_eq!(l.due(0.5), None);
        l.on_param_value("B", 14.0);
        assert!(l.outcomes().is_empty());
        l.on_param_value("A", 1.0);
        assert_eq!(l.outcomes()[0].2, ParamOutcome::Confirmed);
        // The next one at once; a different value read back is reported.
        assert!(matches!(
            l.due(0.6),
            Some(ParamRequest::Set { name: "B", .. })
        ));
        l.on_param_value("B", 0.0);
        assert_eq!(l.outcomes()[1].2, ParamOutcome::Differs { read_back: 0.0 });
        // No answer: retried every RETRY_S, given up after ATTEMPTS.
        let mut t = 1.0;
        let mut sent = 0;
        while !l.finished() {
            if l.due(t).is_some() {
                sent += 1;
            }
            t += 0.1;
            assert!(t < 20.0, "never gave up");
        }
        assert_eq!(sent, ATTEMPTS);
        assert_eq!(l.outcomes()[2].2, ParamOutcome::NoAnswer);
        assert!(t > RETRY_S * (ATTEMPTS - 1) as f64, "gave up after {t} s");
        assert_eq!(l.due(t), None);
    }

    #[test]
    fn the_parm_file_lists_the_parameters_and_the_3d_receiver() {
        let f = parm_file(Gps1::Fix3d);
        assert!(f.lines().any(|l| l == "SIM_GPS1_TYPE 5"), "{f}");
        assert!(f.lines().any(|l| l == "GPS2_TYPE 14"), "{f}");
        assert!(parm_file(Gps1::Rtk).lines().any(|l| l == "SIM_GPS1_TYPE 1"));
        let n = f.lines().filter(|l| !l.starts_with('#')).count();
        assert_eq!(n, experiment_params(Gps1::Fix3d).len());
        assert!(Gps1::from_flag("2d").is_err());
    }
}
