//! The rover-file sections of the live process: `[lidar]`, `[imu]`, `[rtk]`, `[gcs]`,
//! `[startup]`, `[record]` (docs/rover-config.md). Unknown keys are errors. `[autopilot]` is
//! `lidarnav_autopilot::AutopilotConfig` (one parser, in the crate that opens the link).
use crate::probe::LidarExpect;
use crate::recorder::OnError;
use lidarnav_velodyne::{ReturnMode, MODEL_PUCK_HIRES, MODEL_VLP16};
use serde::{Deserialize, Serialize};
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;

/// A configuration value that cannot work.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {msg}")]
pub struct ConfigError {
    pub key: String,
    pub msg: String,
}

fn err(key: &str, msg: impl Into<String>) -> ConfigError {
    ConfigError {
        key: key.to_string(),
        msg: msg.into(),
    }
}

/// The LiDAR's model byte, by name.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LidarModelName {
    /// VLP-16 (model byte 0x22).
    #[default]
    Vlp16,
    /// VLP-16 Hi-Res / Puck Hi-Res (0x24).
    PuckHires,
}

impl LidarModelName {
    pub fn byte(self) -> u8 {
        match self {
            LidarModelName::Vlp16 => MODEL_VLP16,
            LidarModelName::PuckHires => MODEL_PUCK_HIRES,
        }
    }
}

/// The return mode the sensor is configured for (its web interface).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReturnModeName {
    #[default]
    Strongest,
    Last,
    Dual,
}

impl ReturnModeName {
    pub fn mode(self) -> ReturnMode {
        match self {
            ReturnModeName::Strongest => ReturnMode::Strongest,
            ReturnModeName::Last => ReturnMode::Last,
            ReturnModeName::Dual => ReturnMode::Dual,
        }
    }
}

/// `[lidar]`: the VLP-16 on the Ethernet.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarSection {
    /// Local address to listen on (0.0.0.0: every interface; the sensor sends to
    /// 255.255.255.255 or to the host's address, by default from 192.168.1.201).
    pub bind: IpAddr,
    /// Data packets, UDP port (factory 2368).
    pub data_port: u16,
    /// Position packets, UDP port (factory 8308); 0 does not listen for them.
    pub position_port: u16,
    pub model: LidarModelName,
    pub return_mode: ReturnModeName,
}

impl Default for LidarSection {
    fn default() -> Self {
        LidarSection {
            bind: IpAddr::V4(Ipv4Addr::UNSPECIFIED),
            data_port: 2368,
            position_port: 8308,
            model: LidarModelName::Vlp16,
            return_mode: ReturnModeName::Strongest,
        }
    }
}

impl LidarSection {
    pub fn expect(&self) -> LidarExpect {
        LidarExpect {
            model: self.model.byte(),
            return_mode: self.return_mode.mode(),
        }
    }
    fn validate(&self) -> Result<(), ConfigError> {
        if self.data_port == 0 {
            return Err(err("lidar.data_port", "must be a port number (1–65535)"));
        }
        if self.data_port == self.position_port {
            return Err(err(
                "lidar.position_port",
                "must differ from lidar.data_port",
            ));
        }
        Ok(())
    }
}

/// `[imu]` and `[rtk]`: a serial line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialSection {
    /// The device (`/dev/ttyACM0`, `/dev/serial/by-id/…`, or a pseudo-terminal).
    pub device: String,
    /// Line rate, baud.
    pub baud: u32,
}

impl SerialSection {
    fn validate(&self, key: &str) -> Result<(), ConfigError> {
        if self.device.trim().is_empty() {
            return Err(err(&format!("{key}.device"), "must name a device"));
        }
        if !(300..=12_000_000).contains(&self.baud) {
            return Err(err(
                &format!("{key}.baud"),
                format!("{} Bd is no serial line rate (300–12 000 000)", self.baud),
            ));
        }
        Ok(())
    }
    /// `device at baud Bd`, as reports name the line.
    pub fn port(&self) -> String {
        format!("{} at {} Bd", self.device, self.baud)
    }
}

/// `[gcs]`: the ground station and the Foxglove stream of `lidarnav run` (the command line's
/// `--gcs` and `--foxglove` take precedence). Tokens come from the environment
/// (`LIDARNAV_GCS_TOKEN`, `LIDARNAV_FOXGLOVE_TOKEN`) or are generated and printed: they are
/// not kept in the rover file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GcsSection {
    /// Where the ground-station server listens (`127.0.0.1:8080`).
    pub address: Option<SocketAddr>,
    /// Allow `address` to be other than loopback.
    pub allow_remote: bool,
    /// Where the Foxglove WebSocket stream listens (`127.0.0.1:8765`).
    pub foxglove: Option<SocketAddr>,
    /// Allow `foxglove` to be other than loopback.
    pub foxglove_allow_remote: bool,
}

/// `[startup]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartupSection {
    /// How long start-up waits for every sensor's valid data, s.
    pub timeout_s: f64,
    /// A sensor without valid data for this long is reported silent (start-up and while
    /// running), ms.
    pub silence_ms: f64,
    /// Seconds after start-up during which the clocks settle (the `[sync]` window) before the
    /// rover may move; 0 takes `sync.window_s`.
    pub sync_window_s: f64,
}

impl Default for StartupSection {
    fn default() -> Self {
        StartupSection {
            timeout_s: 20.0,
            silence_ms: 250.0,
            sync_window_s: 0.0,
        }
    }
}

/// `[record]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordSection {
    /// Directory of the recordings (`run-<UTC time>.mcap`); `--record DIR` overrides.
    pub dir: PathBuf,
    /// On a write error or a full disk: `continue` (without the recording) or `hold`.
    pub on_error: OnError,
    /// Messages the writer may queue before it drops (counted), ≈ 8 s at full sensor rate.
    pub queue: usize,
    /// Write the georeferenced cloud (`cloud.las`, ≈ 13 GB an hour in an open field) beside
    /// the recording; without it `lidarnav cloud` makes it from the recording afterwards.
    pub cloud: bool,
}

impl Default for RecordSection {
    fn default() -> Self {
        RecordSection {
            dir: PathBuf::from("recordings"),
            on_error: OnError::Continue,
            queue: 8192,
            cloud: true,
        }
    }
}

/// The live sections of a rover file, validated together.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LiveConfig {
    pub lidar: Option<LidarSection>,
    pub imu: Option<SerialSection>,
    pub rtk: Option<SerialSection>,
    pub gcs: Option<GcsSection>,
    pub startup: StartupSection,
    pub record: RecordSection,
}

impl LiveConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if let Some(l) = &self.lidar {
            l.validate()?;
        }
        if let Some(s) = &self.imu {
            s.validate("imu")?;
        }
        if let Some(s) = &self.rtk {
            s.validate("rtk")?;
        }
        if let (Some(i), Some(r)) = (&self.imu, &self.rtk) {
            if i.device == r.device {
                return Err(err(
                    "rtk.device",
                    "the IMU and the RTK receiver share a device",
                ));
            }
        }
        let s = &self.startup;
        if !(s.timeout_s.is_finite() && s.timeout_s > 0.0) {
            return Err(err(
                "startup.timeout_s",
                "must be a positive number of seconds",
            ));
        }
        if !(s.silence_ms.is_finite() && (10.0..=10_000.0).contains(&s.silence_ms)) {
            return Err(err(
                "startup.silence_ms",
                "must be between 10 and 10 000 ms",
            ));
        }
        if !(s.sync_window_s.is_finite() && s.sync_window_s >= 0.0) {
            return Err(err("startup.sync_window_s", "must be ≥ 0"));
        }
        if self.record.queue == 0 {
            return Err(err("record.queue", "must be at least 1"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        lidar: Option<LidarSection>,
        imu: Option<SerialSection>,
        record: Option<RecordSection>,
    }

    #[test]
    fn sections_parse_and_unknown_keys_are_errors() {
        let f: File = toml::from_str(
            "[lidar]\nbind = \"127.0.0.1\"\ndata_port = 2400\nreturn_mode = \"dual\"\n\
             [imu]\ndevice = \"/dev/ttyACM0\"\nbaud = 921600\n\
             [record]\non_error = \"hold\"\n",
        )
        .unwrap();
        let l = f.lidar.unwrap();
        assert_eq!(l.data_port, 2400);
        assert_eq!(l.position_port, 8308);
        assert_eq!(l.expect().return_mode, ReturnMode::Dual);
        assert_eq!(f.imu.unwrap().port(), "/dev/ttyACM0 at 921600 Bd");
        assert_eq!(f.record.unwrap().on_error, OnError::Hold);
        for bad in [
            "[lidar]\ndata_prot = 1\n",
            "[imu]\ndevice = \"/dev/x\"\nbaud = 9600\nparity = \"none\"\n",
            "[record]\non_error = \"ignore\"\n",
            "[lidar]\nreturn_mode = \"both\"\n",
        ] {
            assert!(toml::from_str::<File>(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn live_config_checks_values() {
        let mut c = LiveConfig::default();
        assert!(c.validate().is_ok());
        c.startup.silence_ms = 0.0;
        assert_eq!(c.validate().unwrap_err().key, "startup.silence_ms");
        let mut c = LiveConfig {
            imu: Some(SerialSection {
                device: "/dev/ttyUSB0".into(),
                baud: 115_200,
            }),
            rtk: Some(SerialSection {
                device: "/dev/ttyUSB0".into(),
                baud: 115_200,
            }),
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().key, "rtk.device");
        c.rtk = None;
        c.lidar = Some(LidarSection {
            position_port: 2368,
            ..Default::default()
        });
        assert_eq!(c.validate().unwrap_err().key, "lidar.position_port");
    }
}
