//! The vehicle interface: what the autonomy loop needs from a rover, simulated now, the
//! ArduPilot autopilot over MAVLink later.
use crate::agent::StopReason;
use crate::follow::DriveCommand;

/// Errors a vehicle can report.
#[derive(Debug, thiserror::Error)]
pub enum VehicleError {
    #[error("vehicle link lost: {0}")]
    LinkLost(String),
    #[error("vehicle refused the command: {0}")]
    Refused(String),
}

/// A rover that takes steering/speed commands.
pub trait Vehicle {
    /// Sends a drive command; it holds until the next one.
    fn command(&mut self, cmd: DriveCommand) -> Result<(), VehicleError>;
    /// Brings the rover to a stop and holds it there.
    fn stop(&mut self, reason: &StopReason) -> Result<(), VehicleError> {
        tracing::warn!(%reason, kind = reason.kind(), "stopping the vehicle");
        self.command(DriveCommand::STOP)
    }
}
