//! Value parsers shared by the subcommands' options.

use poke_contract::Domain;

/// A wrong use of a command that its parser could not catch (a task file
/// that does not load, say): reported like a parser error, exit status 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// An iceoryx2 domain name.
pub fn domain(s: &str) -> Result<Domain, String> {
    Domain::new(s).map_err(|e| format!("allowed 1..={} characters of A-Z a-z 0-9 _ - ({e})", Domain::MAX_LEN))
}

/// A pusher speed in m/s in (0, 0.5].
pub fn speed(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v > 0.0 && v <= 0.5 => Ok(v),
        _ => Err("allowed a speed in m/s in (0, 0.5]".into()),
    }
}

/// A number of seconds >= 0.
pub fn seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err("allowed a number of seconds >= 0".into()),
    }
}

/// A camera frame rate of a recording, frames per second in 0..=1000.
pub fn frame_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=1000.0).contains(&v) => Ok(v),
        _ => Err("allowed a rate in frames per second, 0..=1000 (0: no frames)".into()),
    }
}

/// `--record FILE.mcap --record-camera-hz HZ` of `poke run`, `poke explore`
/// and `poke task`.
#[derive(clap::Args, Debug, Clone)]
pub struct RecordFlags {
    /// Record the set's topics to FILE.mcap (MCAP, for Foxglove) while it runs, by the poke_recorder process
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<std::path::PathBuf>,
    /// Camera frames per second of robot time in the recording (0: none)
    #[arg(long, value_name = "HZ", default_value_t = 5.0, value_parser = frame_rate, requires = "record")]
    pub record_camera_hz: f64,
}

impl RecordFlags {
    /// The recording these flags ask for.
    pub fn recording(&self) -> Option<crate::set::Recording> {
        crate::set::Recording::from_flags(self.record.clone(), self.record_camera_hz)
    }
}

/// `--realtime` and `--attach DOMAIN` of `poke calibrate`, `explore`, `task`.
#[derive(clap::Args, Debug, Clone)]
pub struct RealtimeFlags {
    /// Run the set in realtime (wall-clock 1 kHz): no step permits, no simulator services; the object is put back by hand when asked
    #[arg(long)]
    pub realtime: bool,
    /// Attach to the set already running in DOMAIN (e.g. `poke run --hardware CMD --idle`) instead of starting one; realtime
    #[arg(long, value_name = "DOMAIN", value_parser = domain)]
    pub attach: Option<Domain>,
}

impl RealtimeFlags {
    /// Whether the run is in realtime (`--realtime` or `--attach`).
    pub fn realtime(&self) -> bool {
        self.realtime || self.attach.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parsers_refuse_values_outside_their_range() {
        assert!(domain("a b").is_err() && domain("ok_1").is_ok());
        assert!(speed("0").is_err() && speed("0.6").is_err() && speed("nan").is_err() && speed("0.5").is_ok());
        assert!(seconds("-1").is_err() && seconds("inf").is_err() && seconds("0").is_ok());
        assert!(frame_rate("-1").is_err() && frame_rate("1001").is_err() && frame_rate("nan").is_err());
        assert!(frame_rate("0").is_ok() && frame_rate("5").is_ok());
    }
}
