//! `lidarnav-testpilot`: the test autopilot (ArduPilot Rover's documented behaviour, JSON
//! physics protocol). Prints `link N ADDRESS` for every link once bound, then runs.
//!
//! lidarnav-testpilot [--link ADDR]... [--physics HOST:PORT] [--rate HZ] [--home LAT,LON,ALT]
//!                    [--max-runtime S]
use lidarnav_autopilot::state::{FirmwareType, FirmwareVersion};
use lidarnav_autopilot::LinkAddress;
use lidarnav_core::VehicleParams;
use lidarnav_sitl::testpilot::pilot::PilotConfig;
use lidarnav_sitl::testpilot::TestPilot;
use std::io::Write;
use std::time::Duration;

fn usage(msg: &str) -> ! {
    eprintln!("lidarnav-testpilot: {msg}");
    eprintln!(
        "usage: lidarnav-testpilot [--link ADDR]... [--physics HOST:PORT] [--rate HZ] \
         [--home LAT,LON,ALT] [--max-runtime S]"
    );
    std::process::exit(2)
}

fn main() {
    let mut links = Vec::new();
    let mut physics = "127.0.0.1:9002".to_string();
    let mut rate = 50u16;
    let mut home = (47.397742, 8.545594, 488.0);
    let mut max_runtime = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || {
            args.next()
                .unwrap_or_else(|| usage(&format!("{a} needs a value")))
        };
        match a.as_str() {
            "--link" => {
                let v = val();
                links.push(
                    v.parse::<LinkAddress>()
                        .unwrap_or_else(|e| usage(&e.to_string())),
                );
            }
            "--physics" => physics = val(),
            "--rate" => rate = val().parse().unwrap_or_else(|_| usage("--rate: a number")),
            "--home" => {
                let v: Vec<f64> = val().split(',').filter_map(|s| s.parse().ok()).collect();
                if v.len() != 3 {
                    usage("--home LAT,LON,ALT");
                }
                home = (v[0], v[1], v[2]);
            }
            "--max-runtime" => {
                let s: f64 = val()
                    .parse()
                    .unwrap_or_else(|_| usage("--max-runtime: seconds"));
                max_runtime = Some(Duration::from_secs_f64(s));
            }
            "-h" | "--help" => usage("help"),
            other => usage(&format!("unknown argument {other}")),
        }
    }
    if links.is_empty() {
        links.push(LinkAddress::TcpIn(([127, 0, 0, 1], 5760).into()));
    }
    let physics = physics
        .parse()
        .unwrap_or_else(|_| usage("--physics HOST:PORT (an IP address)"));
    let cfg = PilotConfig {
        sysid: 1,
        compid: 1,
        home,
        wp_speed: 1.0,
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
    let mut tp = match TestPilot::open(cfg, &links, physics, rate) {
        Ok(tp) => tp,
        Err(e) => {
            eprintln!("lidarnav-testpilot: {e}");
            std::process::exit(1)
        }
    };
    let mut out = std::io::stdout();
    for (i, a) in tp.link_addrs().iter().enumerate() {
        match a {
            Some(a) => {
                let _ = writeln!(out, "link {i} {a}");
            }
            None => {
                let _ = writeln!(out, "link {i} {}", links[i]);
            }
        }
    }
    let _ = out.flush();
    tp.run(max_runtime);
}
