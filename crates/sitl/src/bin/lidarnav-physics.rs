//! `lidarnav-physics`: lidarnav's simulated rover as ArduPilot SITL's JSON physics backend.
//! Start it, then `ardurover --model JSON:127.0.0.1` (or `lidarnav-testpilot`).
//!
//! lidarnav-physics [--bind HOST:PORT]   (default 127.0.0.1:9002)
use lidarnav_core::{Pose2, VehicleParams};
use lidarnav_sitl::{Backend, RoverPhysics};

fn main() {
    let mut bind = "127.0.0.1:9002".to_string();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--bind" => bind = args.next().unwrap_or_default(),
            other => {
                eprintln!("lidarnav-physics: unknown argument {other}\nusage: lidarnav-physics [--bind HOST:PORT]");
                std::process::exit(2)
            }
        }
    }
    let Ok(addr) = bind.parse() else {
        eprintln!("lidarnav-physics: --bind {bind:?} is not HOST:PORT");
        std::process::exit(2)
    };
    // facing north at the origin
    let physics = RoverPhysics::new(
        VehicleParams::default(),
        Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
    );
    let backend = match Backend::bind(addr, physics) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("lidarnav-physics: cannot bind {addr}: {e}");
            std::process::exit(1)
        }
    };
    println!("physics listening on {addr}");
    if let Err(e) = backend.run() {
        eprintln!("lidarnav-physics: {e}");
        std::process::exit(1)
    }
}
