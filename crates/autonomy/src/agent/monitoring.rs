//! The collision monitor in the agent: every LiDAR packet's georeferenced returns go to it at
//! once (not after the map update), and every command the agent sends — the follower's, an
//! escape's, or one given from outside through [`Agent::guard_command`] — passes it last.
use super::{Agent, AgentState, EventKind, StopReason};
use crate::follow::DriveCommand;
use crate::monitor::{Verdict, Zone};
use lidarnav_core::{DVec3, HostTime};
use std::time::Instant;

impl Agent {
    /// Hands the returns `pending[from..]` of one packet to the monitor.
    pub(super) fn feed_monitor(&mut self, host: HostTime, from: usize) {
        if !self.cfg.safety.monitor.enabled || self.pending.len() <= from {
            return;
        }
        let Some((_, pose)) = self.pose else {
            return;
        };
        let t0 = Instant::now();
        let lidar = pose.transform_point(DVec3::from_array(self.cfg.settings.mounts.lidar.xyz));
        let fallback = pose.translation.z;
        let gm = &self.ground_map;
        let mut ground = |x: f64, y: f64| {
            let (i, j) = gm.column(x, y);
            gm.height(i, j).map_or(fallback, |(h, _)| h)
        };
        self.monitor.push(
            host.as_secs_f64(),
            &self.pending[from..],
            [lidar.x, lidar.y],
            &mut ground,
        );
        self.metrics.monitor_wall_s += t0.elapsed().as_secs_f64();
    }

    /// The collision monitor's verdict on a command for the rover now: the command to send
    /// (the same, capped at the monitor's slow speed, or stopped). The agent applies it to
    /// its own commands in [`Agent::tick`]; a process that drives the rover otherwise (an
    /// operator's manual drive, a test) passes its commands here. A stop is counted
    /// ([`super::AgentMetrics::monitor_stops`]) and logged as a safety event with its
    /// [`StopReason`]; one that outlasts the monitor's patience asks the planner for a way
    /// around (what stands in the way is in the map by then).
    pub fn guard_command(&mut self, now: HostTime, cmd: DriveCommand) -> DriveCommand {
        self.monitored(now, cmd)
    }

    /// The monitor's last verdict (its zones and what it found).
    pub fn monitor_verdict(&self) -> Verdict {
        self.monitor.last()
    }

    /// The returns the monitor keeps now (map frame).
    pub fn monitor_points(&self) -> Vec<[f32; 3]> {
        self.monitor.kept().collect()
    }

    /// The rover's speed for the monitor, m/s: its displacement over the last 0.3 s of
    /// poses (at least 0.1 s of them; else 0, and the monitor goes by the command). The
    /// agent's smoothed per-tick speed follows every RTK fix's step of a centimetre or two
    /// (spikes of 2–3 m/s at 10 ms ticks), which would blow the stop zone up for a tick.
    fn track_speed(&mut self, t: f64, pose: lidarnav_core::Pose2) -> f64 {
        let tr = &mut self.monitor_track;
        if tr.back().is_some_and(|(t0, _)| t < *t0) {
            tr.clear();
        }
        tr.push_back((t, [pose.x, pose.y]));
        while tr.front().is_some_and(|(t0, _)| t - t0 > 0.3) {
            tr.pop_front();
        }
        match (tr.front(), tr.back()) {
            (Some((t0, a)), Some((t1, b))) if t1 - t0 >= 0.1 => {
                (b[0] - a[0]).hypot(b[1] - a[1]) / (t1 - t0)
            }
            _ => 0.0,
        }
    }

    pub(super) fn monitored(&mut self, now: HostTime, cmd: DriveCommand) -> DriveCommand {
        let dt = self
            .monitor_last
            .map_or(0.0, |t| now.secs_since(t).clamp(0.0, 0.5));
        self.monitor_last = Some(now);
        let Some(pose) = self.pose2() else {
            return cmd;
        };
        let t0 = Instant::now();
        let t = now.as_secs_f64();
        let speed = self.track_speed(t, pose);
        let (out, v) = self.monitor.check(t, pose, speed, cmd);
        self.metrics.monitor_wall_s += t0.elapsed().as_secs_f64();
        match v.zone {
            Zone::Stop | Zone::Blind => {
                if !self.monitor_stopped {
                    self.metrics.monitor_stops += 1;
                    let reason = match v.distance_m {
                        Some(d) if v.zone == Zone::Stop => StopReason::InStopZone {
                            distance_m: d,
                            reverse: v.reverse,
                        },
                        _ => StopReason::MonitorBlind,
                    };
                    self.reason_event(now, EventKind::Safety, reason);
                }
                self.monitor_stopped = true;
                self.metrics.monitor_wait_s += dt;
                let patience = self.cfg.safety.monitor.patience_s;
                let waited = self.monitor.stopped_since().map_or(0.0, |s| t - s);
                if patience > 0.0 && waited >= patience && self.state == AgentState::Driving {
                    // something stands in the way and stays: it is in the map by now, so the
                    // planner can find a way around it (or say there is none)
                    self.monitor.restart_patience(t);
                    self.metrics.monitor_replans += 1;
                    self.event(
                        now,
                        EventKind::Replanned,
                        format!(
                            "waited {waited:.1} s in front of something: looking for a way around"
                        ),
                    );
                    self.replan(now, true, false);
                }
            }
            Zone::Slow => {
                self.monitor_stopped = false;
                if out.speed_mps != cmd.speed_mps {
                    self.metrics.monitor_slows += 1;
                }
            }
            Zone::Clear => self.monitor_stopped = false,
        }
        out
    }
}
