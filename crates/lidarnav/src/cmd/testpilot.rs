//! `lidarnav testpilot` (hidden; `experiment sitl` starts it): the test autopilot of
//! `lidarnav-sitl` — ArduPilot Rover's documented behaviour on MAVLink links, the JSON physics
//! protocol toward the simulator — as its own process. Prints `link N ADDRESS` once bound,
//! `mode MODE armed 0|1 at UNIX_S` on every change of mode or arming and `ignored target at
//! UNIX_S` for every moving target that arrived outside GUIDED (host clock).
use crate::ui::Ctx;
use lidarnav_autopilot::state::{FirmwareType, FirmwareVersion};
use lidarnav_autopilot::LinkAddress;
use lidarnav_core::{HostTime, VehicleParams};
use lidarnav_sitl::testpilot::pilot::PilotConfig;
use lidarnav_sitl::testpilot::{PilotEvent, TestPilot};
use std::io::Write;
use std::time::Duration;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A MAVLink link to serve (`udpin:127.0.0.1:14550`, `tcpin:127.0.0.1:5760`,
    /// `udpout:HOST:PORT` toward a ground station…); repeatable.
    #[arg(long = "link", required = true)]
    pub links: Vec<String>,
    /// The physics backend's servo port.
    #[arg(long, default_value = "127.0.0.1:9002")]
    pub physics: std::net::SocketAddr,
    /// Physics steps per second.
    #[arg(long, default_value_t = 50)]
    pub rate: u16,
    /// Home: latitude, longitude (degrees), altitude (m).
    #[arg(
        long,
        value_name = "LAT,LON,ALT",
        default_value = "47.397742,8.545594,488"
    )]
    pub home: String,
    /// WP_SPEED, m/s (GUIDED speed cap).
    #[arg(long, default_value_t = 2.0)]
    pub wp_speed: f64,
    /// End after this many seconds.
    #[arg(long)]
    pub max_runtime: Option<f64>,
}

pub fn run(_ctx: &Ctx, a: Args) -> anyhow::Result<()> {
    let links = a
        .links
        .iter()
        .map(|l| l.parse::<LinkAddress>())
        .collect::<Result<Vec<_>, _>>()?;
    let home: Vec<f64> = a
        .home
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("--home {:?}: expected LAT,LON,ALT", a.home))?;
    let [lat, lon, alt] = home[..] else {
        anyhow::bail!("--home {:?}: expected LAT,LON,ALT", a.home);
    };
    anyhow::ensure!(
        a.wp_speed.is_finite() && a.wp_speed > 0.0,
        "--wp-speed must be > 0"
    );
    let cfg = PilotConfig {
        sysid: 1,
        compid: 1,
        home: (lat, lon, alt),
        wp_speed: a.wp_speed,
        wp_radius: 0.5,
        guided_timeout_s: 3.0,
        vehicle: VehicleParams::default(),
        firmware: FirmwareVersion {
            major: 4,
            minor: 6,
            patch: 0,
            kind: FirmwareType::Official,
        },
    };
    let mut tp = TestPilot::open(cfg, &links, a.physics, a.rate)?;
    let mut out = std::io::stdout();
    for (i, addr) in tp.link_addrs().iter().enumerate() {
        match addr {
            Some(s) => writeln!(out, "link {i} {s}")?,
            None => writeln!(out, "link {i} {}", links[i])?,
        }
    }
    out.flush()?;
    tp.on_change = Some(Box::new(|e| {
        let mut o = std::io::stdout();
        let t = HostTime::now().as_secs_f64();
        let _ = match e {
            PilotEvent::Mode { mode, armed } => {
                writeln!(
                    o,
                    "mode {} armed {} at {t:.6}",
                    mode.name(),
                    u8::from(armed)
                )
            }
            PilotEvent::IgnoredTarget => writeln!(o, "ignored target at {t:.6}"),
        };
        let _ = o.flush();
    }));
    let stop = tp.stop_flag();
    super::run::install_signals();
    std::thread::spawn(move || {
        while !super::run::stopping() {
            std::thread::sleep(Duration::from_millis(50));
        }
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
    });
    tp.run(a.max_runtime.map(Duration::from_secs_f64));
    let p = &tp.pilot;
    writeln!(
        out,
        "targets guided {} ignored {}",
        p.guided_targets, p.ignored_targets
    )?;
    Ok(())
}
