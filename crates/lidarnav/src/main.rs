//! `lidarnav`: the command-line program that wires the stages together.
//!
//! Each subcommand lives in its own module under `cmd/` with its clap arguments and its `run`.
//! Libraries return typed errors; here they are reported with context through `anyhow`, once,
//! by `main`: the cause chain outermost first, each cause once (see `ui::error_report`).

mod acquire;
mod cmd;
mod foxglove;
mod gcs;
mod records;
mod topics;
mod ui;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(name = "lidarnav", version, about = "LiDAR navigation for unmanned ground vehicles", long_about = None)]
struct Cli {
    /// Print a machine-readable JSON summary on standard output instead of the human one.
    #[arg(long, global = true)]
    json: bool,
    /// More log output (-v info, -vv debug, -vvv trace). RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// No progress bars and no log output below warnings.
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the embedded default: the on-the-fly benches experiment in simulation.
    Demo(cmd::demo::Args),
    /// Decode raw sensor files or recordings into points, IMU and GNSS records (CSV or JSON lines).
    Decode(cmd::decode::Args),
    /// Say what is in sensor files or recordings: sensors, counts, rates, time span, gaps, bad items.
    Inspect(cmd::inspect::Args),
    /// Build an occupancy map (.bt/.ot) from a ScanGraph or a point cloud.
    Map(cmd::map::Args),
    /// Print resolution, node counts, bounding box and memory of an OctoMap file.
    MapInfo(cmd::map_info::Args),
    /// Convert between OctoMap .bt and .ot.
    Convert(cmd::convert::Args),
    /// Simulate a rover in a world and record the sensors' wire bytes to MCAP.
    Simulate(cmd::simulate::Args),
    /// Inspect simulation scenarios.
    Scenario(cmd::scenario::Args),
    /// Georeference a recording into a point cloud (LAS/LAZ, PCD, PLY).
    Cloud(cmd::cloud::Args),
    /// Filter a point cloud: voxel grid, outlier removal, ground segmentation.
    Filter(cmd::filter::Args),
    /// Check the vehicle box against a map for a list of poses or motions.
    Collide(cmd::collide::Args),
    /// Plan a path for the vehicle through a map.
    Plan(cmd::plan::Args),
    /// Run the experiments of the original work in simulation.
    Experiment(cmd::experiment::Args),
    /// The onboard process: live sensors, start-up checks, raw recording, survey mapping.
    Run(cmd::run::Args),
    /// The test autopilot (ArduPilot Rover's documented behaviour, SITL JSON physics), as
    /// `experiment sitl` starts it.
    #[command(hide = true)]
    Testpilot(cmd::testpilot::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let ctx = ui::Ctx::new(cli.json, cli.verbose, cli.quiet);
    let result = match cli.command {
        Command::Demo(a) => cmd::demo::run(&ctx, a),
        Command::Decode(a) => cmd::decode::run(&ctx, a),
        Command::Inspect(a) => cmd::inspect::run(&ctx, a),
        Command::Map(a) => cmd::map::run(&ctx, a),
        Command::MapInfo(a) => cmd::map_info::run(&ctx, a),
        Command::Convert(a) => cmd::convert::run(&ctx, a),
        Command::Simulate(a) => cmd::simulate::run(&ctx, a),
        Command::Scenario(a) => cmd::scenario::run(&ctx, a),
        Command::Cloud(a) => cmd::cloud::run(&ctx, a),
        Command::Filter(a) => cmd::filter::run(&ctx, a),
        Command::Collide(a) => cmd::collide::run(&ctx, a),
        Command::Plan(a) => cmd::plan::run(&ctx, a),
        Command::Experiment(a) => cmd::experiment::run(&ctx, a),
        Command::Run(a) => cmd::run::run(&ctx, a),
        Command::Testpilot(a) => cmd::testpilot::run(&ctx, a),
    };
    let result = result.and_then(|()| ctx.take_summary_error().map_or(Ok(()), Err));
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // the reader of our standard output went away (`| head`): stop quietly
            let broken_pipe = e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            });
            if broken_pipe {
                return std::process::ExitCode::SUCCESS;
            }
            eprintln!("error: {}", ui::error_report(&e));
            std::process::ExitCode::FAILURE
        }
    }
}
