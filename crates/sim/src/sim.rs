//! The step-wise simulation: advances the rover, fires the sensors, puts their bytes through
//! the transport model and hands back what the host receives, in host-time order.
use crate::error::{invalid, Result, SimError};
use crate::lidar::{LidarModel, Return, Vlp16Calibration, FIRING_CYCLE_S, LASER_SPACING_S};
use crate::rover::{body_pose, DriveCommand, RoverState, Trajectory, WaypointFollower};
use crate::scenario::{ReturnMode, RtkMode, Scenario, SensorKind};
use crate::wire;
use crate::world::World;
use lidarnav_core::geom::quat_to_rpy;
use lidarnav_core::FixMode;
use lidarnav_core::{DQuat, DVec3, EnuFrame, HostTime, Pose2, Pose3, ReturnType};
use lidarnav_mip::{encode_packet, Euler, FilterStatus, GpsTimestamp, MipField};
use lidarnav_sbp::{BaselineNed, Generation, GpsTime, PosLlh, UtcTime};
use lidarnav_velodyne::{
    encode_data_packet, encode_position_packet, EncodeBlock, EncodeChannel, PpsStatus,
    ReturnMode as VlpMode, UtcDateTime, MODEL_VLP16,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Serialize;
use serde_json::json;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

/// Where an output goes: one MCAP channel each.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum Channel {
    /// VLP-16 data packets (1206-byte UDP payloads).
    LidarData,
    /// VLP-16 position packets (512-byte UDP payloads).
    LidarPosition,
    /// Reads from the IMU's serial port (MIP bytes, packets split and joined as read).
    ImuSerial,
    /// Reads from the RTK receiver's serial port (SBP bytes).
    GnssSerial,
    /// Ground truth: the rover's pose (JSON, 1 per step).
    TruthPose,
    /// Ground truth: object ids of every return of a data packet (JSON, 1 per delivered packet).
    TruthLabels,
    /// Ground truth: mounts, lever arm, IMU misalignment, clocks, faults (JSON, once).
    TruthSetup,
    /// Ground truth: the scenario itself (JSON, once).
    TruthScenario,
}

impl Channel {
    /// The MCAP topic.
    pub fn topic(self) -> &'static str {
        match self {
            Channel::LidarData => "/vlp16/data",
            Channel::LidarPosition => "/vlp16/position",
            Channel::ImuSerial => "/imu/mip",
            Channel::GnssSerial => "/gnss/sbp",
            Channel::TruthPose => "/truth/pose",
            Channel::TruthLabels => "/truth/labels",
            Channel::TruthSetup => "/truth/setup",
            Channel::TruthScenario => "/truth/scenario",
        }
    }

    /// Whether this channel carries raw wire bytes (else ground-truth JSON).
    pub fn is_wire(self) -> bool {
        matches!(
            self,
            Channel::LidarData | Channel::LidarPosition | Channel::ImuSerial | Channel::GnssSerial
        )
    }
}

/// The content of an output.
#[derive(Clone, Debug, PartialEq)]
pub enum Payload {
    /// Wire bytes exactly as the host receives them.
    Raw(Vec<u8>),
    /// A ground-truth record.
    Json(serde_json::Value),
}

/// One thing the host receives (or, for truth channels, one record), at a host time.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorOutput {
    /// Host receive time (the MCAP `log_time`).
    pub log_time: HostTime,
    pub channel: Channel,
    pub payload: Payload,
}

/// A LiDAR return with its truth, for scoring filters and checking georeferencing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LabelledPoint {
    /// The measured point (noise included) in the world ENU frame.
    pub world: DVec3,
    /// The same point in the sensor frame, as a decoder reports it.
    pub sensor: DVec3,
    /// Object id hit (0 = ground).
    pub id: u16,
    pub intensity: u8,
    /// Laser id 0–15.
    pub ring: u8,
    pub return_type: ReturnType,
    /// Simulation time of the firing, s.
    pub time: f64,
}

/// How the rover is driven when [`Sim::step_auto`] is used.
#[derive(Clone, Debug)]
pub enum Driver {
    /// The scenario's mission (or given waypoints) with the built-in pure-pursuit controller.
    Waypoints(WaypointFollower),
    /// Replays timed poses.
    Trajectory(Trajectory),
}

/// Options of a run that are not part of the scenario.
#[derive(Clone, Debug)]
pub struct SimOptions {
    pub seed: u64,
    /// Simulation step, s.
    pub step_s: f64,
    /// Emit the ground-truth channels.
    pub truth: bool,
    /// Keep every LiDAR return as a [`LabelledPoint`] (see [`Sim::take_points`]).
    pub collect_points: bool,
    pub calibration: Vlp16Calibration,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            seed: 1,
            step_s: 0.01,
            truth: true,
            collect_points: false,
            calibration: Vlp16Calibration::default(),
        }
    }
}

/// Counts of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SimStats {
    pub sim_seconds: f64,
    pub lidar_data_packets: u64,
    pub lidar_position_packets: u64,
    pub lidar_returns: u64,
    pub lidar_lost: u64,
    pub lidar_duplicated: u64,
    pub imu_packets: u64,
    pub sbp_frames: u64,
    pub serial_reads: u64,
    pub truth_records: u64,
    pub distance_m: f64,
}

/// A serial line: bytes queue up at baud rate, the host reads what has arrived.
#[derive(Clone, Debug)]
struct SerialLine {
    channel: Channel,
    byte_s: f64,
    line_free: f64,
    /// (arrival time of the last byte of the chunk, bytes)
    queue: VecDeque<(f64, f64, Vec<u8>)>,
    next_read: f64,
}

impl SerialLine {
    fn new(channel: Channel, baud: u32) -> Self {
        SerialLine {
            channel,
            byte_s: 10.0 / baud as f64,
            line_free: 0.0,
            queue: VecDeque::new(),
            next_read: 0.0,
        }
    }
    /// Queues bytes whose first byte can reach the host at `t`.
    fn send(&mut self, t: f64, bytes: Vec<u8>) {
        let start = t.max(self.line_free);
        self.line_free = start + self.byte_s * bytes.len() as f64;
        self.queue.push_back((start, self.byte_s, bytes));
    }
    /// Bytes arrived by `t` (at most `max`).
    fn read(&mut self, t: f64, max: usize) -> Vec<u8> {
        let mut out = Vec::new();
        while let Some((start, bs, bytes)) = self.queue.front_mut() {
            if out.len() >= max {
                break;
            }
            // bytes fully arrived by t
            let n_arrived = (((t - *start) / *bs).floor().max(0.0) as usize).min(bytes.len());
            let take = n_arrived.min(max - out.len());
            if take == 0 {
                break;
            }
            out.extend(bytes.drain(..take));
            *start += take as f64 * *bs;
            if bytes.is_empty() {
                self.queue.pop_front();
            } else {
                break;
            }
        }
        out
    }
}

/// Earth's magnetic field in NED, Gauss (central Europe).
const MAG_NED: [f64; 3] = [0.196, 0.012, 0.443];
const G: f64 = 9.80665;

/// A first-order Gauss–Markov process with steady-state σ and time constant τ.
#[derive(Clone, Copy, Debug, Default)]
struct GaussMarkov {
    x: f64,
}
impl GaussMarkov {
    fn step<R: Rng>(&mut self, rng: &mut R, sigma: f64, tau: f64, dt: f64) -> f64 {
        let a = (-dt / tau).exp();
        let n: f64 = rng.sample(StandardNormal);
        self.x = a * self.x + sigma * (1.0 - a * a).sqrt() * n;
        self.x
    }
}

/// The simulator. Build with [`Sim::new`], then call [`Sim::step`] (commands) or
/// [`Sim::step_auto`] (built-in driver) until done.
pub struct Sim {
    sc: Scenario,
    opts: SimOptions,
    world: World,
    enu: EnuFrame,
    lidar: LidarModel,
    driver: Option<Driver>,
    t: f64,
    steps: u64,
    state: RoverState,
    pose: Pose3,
    prev_pose: Pose3,
    prev_vel: DVec3,
    vel: DVec3,
    lidar_extr: Pose3,
    imu_extr: Pose3,
    // LiDAR timeline
    seq: u64,
    az0: f64,
    pkt_blocks: Vec<EncodeBlock>,
    pkt_ids: Vec<i32>,
    pkt_t0: f64,
    pkt_index: u64,
    next_position: f64,
    // IMU / RTK
    imu_next: u64,
    imu_err: [GaussMarkov; 3],
    rtk_next: u64,
    /// Error processes per solution kind (fixed, float, SPP): each runs all the time, so a
    /// mode change switches to that kind's own (stationary) error instead of carrying, say, the
    /// metres of an SPP error into the first seconds of a fixed solution.
    rtk_err: [[GaussMarkov; 3]; 3],
    imu_line: SerialLine,
    rtk_line: SerialLine,
    rng_lidar: ChaCha8Rng,
    rng_imu: ChaCha8Rng,
    rng_rtk: ChaCha8Rng,
    rng_net: ChaCha8Rng,
    heap: BinaryHeap<Reverse<(i64, u64, usize)>>,
    slots: Vec<Option<SensorOutput>>,
    free: Vec<usize>,
    order: u64,
    stats: SimStats,
    points: Vec<LabelledPoint>,
}

impl Sim {
    /// A simulation of a (validated) scenario, the rover at the mission start, not driving.
    pub fn new(sc: &Scenario, opts: SimOptions) -> Result<Sim> {
        sc.validate()?;
        if !(opts.step_s > 0.0 && opts.step_s <= 0.1) {
            return Err(invalid("step_s", "must be in (0, 0.1] s"));
        }
        let world = World::new(sc);
        let start = Pose2::new(
            sc.mission.start[0],
            sc.mission.start[1],
            sc.mission.start[2].to_radians(),
        );
        let state = RoverState {
            pose: start,
            ..Default::default()
        };
        let pose = body_pose(start, &world.terrain, &sc.rover.vehicle);
        let s = &sc.sensors;
        let lidar = LidarModel::new(
            opts.calibration,
            s.lidar_return_mode,
            s.lidar_range_sigma_m,
            s.lidar_max_range_m,
        );
        let rng = |k: u64| {
            let mut r = ChaCha8Rng::seed_from_u64(opts.seed);
            r.set_stream(k);
            r
        };
        let mut rng_lidar = rng(1);
        let az0 = rng_lidar.gen_range(0.0..std::f64::consts::TAU);
        let mut sim = Sim {
            enu: EnuFrame::new(sc.origin),
            lidar,
            driver: None,
            t: 0.0,
            steps: 0,
            state,
            pose,
            prev_pose: pose,
            prev_vel: DVec3::ZERO,
            vel: DVec3::ZERO,
            lidar_extr: sc.rover.mounts.lidar.pose(),
            imu_extr: sc.rover.mounts.imu.pose(),
            seq: 0,
            az0,
            pkt_blocks: Vec::with_capacity(12),
            pkt_ids: Vec::with_capacity(384),
            pkt_t0: 0.0,
            pkt_index: 0,
            next_position: 0.003,
            imu_next: 0,
            imu_err: [GaussMarkov::default(); 3],
            rtk_next: 0,
            rtk_err: [[GaussMarkov::default(); 3]; 3],
            imu_line: SerialLine::new(Channel::ImuSerial, sc.transport.imu_baud),
            rtk_line: SerialLine::new(Channel::GnssSerial, sc.transport.rtk_baud),
            rng_lidar,
            rng_imu: rng(2),
            rng_rtk: rng(3),
            rng_net: rng(4),
            heap: BinaryHeap::new(),
            slots: Vec::new(),
            free: Vec::new(),
            order: 0,
            stats: SimStats::default(),
            points: Vec::new(),
            world,
            sc: sc.clone(),
            opts,
        };
        sim.imu_line.next_read = sim.sc.transport.serial_read_interval_s * 0.5;
        sim.rtk_line.next_read = sim.sc.transport.serial_read_interval_s * 0.75;
        if sim.opts.truth {
            let h = sim.host_time(0.0);
            let scen = serde_json::to_value(&sim.sc).unwrap_or(serde_json::Value::Null);
            sim.push(h, Channel::TruthScenario, Payload::Json(scen));
            let setup = sim.setup_json();
            sim.push(h, Channel::TruthSetup, Payload::Json(setup));
        }
        Ok(sim)
    }

    /// Sets the driver used by [`Sim::step_auto`].
    pub fn set_driver(&mut self, d: Driver) {
        if let Driver::Trajectory(tr) = &d {
            let (p, _) = tr.at(0.0);
            self.state.pose = p;
            self.pose = body_pose(p, &self.world.terrain, &self.sc.rover.vehicle);
            self.prev_pose = self.pose;
        }
        self.driver = Some(d);
    }

    /// The scenario's mission as a driver.
    pub fn mission_driver(&self) -> Driver {
        Driver::Waypoints(WaypointFollower::new(
            self.sc.mission.waypoints.clone(),
            self.sc.mission.speed_mps,
        ))
    }

    /// Whether the built-in driver has finished (mission reached / trajectory ended).
    pub fn driver_done(&self) -> bool {
        match &self.driver {
            Some(Driver::Waypoints(w)) => w.done() && self.state.speed_mps.abs() < 1e-3,
            Some(Driver::Trajectory(tr)) => self.t >= tr.end(),
            None => false,
        }
    }

    /// Simulation time, s since start.
    pub fn time(&self) -> f64 {
        self.t
    }
    /// The true body pose (body → ENU) now.
    pub fn true_pose(&self) -> Pose3 {
        self.pose
    }
    /// The planar state of the rover now.
    pub fn state(&self) -> RoverState {
        self.state
    }
    pub fn world(&self) -> &World {
        &self.world
    }
    pub fn scenario(&self) -> &Scenario {
        &self.sc
    }
    pub fn stats(&self) -> &SimStats {
        &self.stats
    }
    /// The LiDAR model (geometry of its lasers).
    pub fn lidar_model(&self) -> &LidarModel {
        &self.lidar
    }
    /// Takes the labelled points collected so far (with `collect_points`).
    pub fn take_points(&mut self) -> Vec<LabelledPoint> {
        std::mem::take(&mut self.points)
    }

    /// Host clock reading at simulation time `t`.
    pub fn host_time(&self, t: f64) -> HostTime {
        let tr = &self.sc.transport;
        let s = tr.start_unix_s + t + tr.host_clock_offset_s + tr.host_clock_drift_ppm * 1e-6 * t;
        HostTime((s * 1e9).round() as i64)
    }

    /// True UTC (Unix seconds) at simulation time `t`.
    pub fn utc(&self, t: f64) -> f64 {
        self.sc.transport.start_unix_s + t
    }

    /// The LiDAR's top-of-hour µs counter at simulation time `t`.
    pub fn lidar_clock_us(&self, t: f64) -> u32 {
        let tr = &self.sc.transport;
        let since = match tr.lidar_clock_reset_s {
            Some(r) if t >= r => t - r,
            _ => t + self.sc.sensors.lidar_powered_for_s,
        };
        let us = (since * (1.0 + tr.lidar_clock_drift_ppm * 1e-6) * 1e6).floor();
        (us.rem_euclid(3_600_000_000.0)) as u32
    }

    /// Advances one step under a drive command and returns what the host received meanwhile.
    pub fn step(&mut self, cmd: DriveCommand) -> Result<Vec<SensorOutput>> {
        let dt = self.opts.step_s;
        let mut st = self.state;
        st.step(cmd, &self.sc.rover.vehicle, dt);
        self.advance(st)
    }

    /// Advances one step with the built-in driver (the mission if none was set).
    pub fn step_auto(&mut self) -> Result<Vec<SensorOutput>> {
        if self.driver.is_none() {
            self.driver = Some(self.mission_driver());
        }
        let dt = self.opts.step_s;
        let t1 = (self.steps + 1) as f64 * dt;
        let mut st = self.state;
        match &mut self.driver {
            Some(Driver::Waypoints(w)) => {
                let cmd = w.command(&st, &self.sc.rover.vehicle);
                st.step(cmd, &self.sc.rover.vehicle, dt);
            }
            Some(Driver::Trajectory(tr)) => {
                let (p, v) = tr.at(t1);
                st.pose = p;
                st.speed_mps = v;
            }
            None => {}
        }
        self.advance(st)
    }

    /// Ends the run: delivers everything still in transit.
    pub fn finish(&mut self) -> Vec<SensorOutput> {
        // the host keeps reading until the serial lines are empty
        for which in 0..2 {
            let line = if which == 0 {
                &mut self.imu_line
            } else {
                &mut self.rtk_line
            };
            let mut t = line.next_read.max(self.t);
            let ch = line.channel;
            let mut reads = Vec::new();
            while !line.queue.is_empty() {
                let bytes = line.read(t, self.sc.transport.serial_read_max);
                if !bytes.is_empty() {
                    reads.push((t, bytes));
                }
                t += self.sc.transport.serial_read_interval_s;
            }
            for (t, bytes) in reads {
                self.stats.serial_reads += 1;
                let h = self.host_time(t);
                self.push(h, ch, Payload::Raw(bytes));
            }
        }
        self.drain(i64::MAX)
    }

    fn advance(&mut self, st: RoverState) -> Result<Vec<SensorOutput>> {
        let dt = self.opts.step_s;
        let t0 = self.t;
        // times from the step count: no drift from summing steps
        self.steps += 1;
        let t1 = self.steps as f64 * dt;
        let old = self.pose;
        let new = body_pose(st.pose, &self.world.terrain, &self.sc.rover.vehicle);
        self.stats.distance_m += self.state.pose.distance(&st.pose);
        self.prev_pose = old;
        self.prev_vel = self.vel;
        self.vel = (new.translation - old.translation) / dt;
        self.state = st;
        self.pose = new;
        self.fire_lidar(t0, t1, &old, &new)?;
        self.run_imu(t0, t1, &old, &new)?;
        self.run_rtk(t0, t1, &old, &new)?;
        self.read_serial(t1);
        self.t = t1;
        self.stats.sim_seconds = t1;
        if self.opts.truth {
            let h = self.host_time(t1);
            let (r, p, y) = new.rpy();
            let q = new.rotation;
            let rec = json!({
                "t": t1,
                "host_ns": h.0,
                "gps_tow_s": wire::gps_week_tow(self.utc(t1)).1,
                "position": new.translation.to_array(),
                "quaternion_xyzw": [q.x, q.y, q.z, q.w],
                "rpy_deg": [r.to_degrees(), p.to_degrees(), y.to_degrees()],
                "speed_mps": st.speed_mps,
                "steer_rad": st.steer_rad,
            });
            self.push(h, Channel::TruthPose, Payload::Json(rec));
        }
        let until = self.host_time(t1).0;
        Ok(self.drain(until))
    }

    fn push(&mut self, t: HostTime, channel: Channel, payload: Payload) {
        if !channel.is_wire() {
            self.stats.truth_records += 1;
        }
        let out = SensorOutput {
            log_time: t,
            channel,
            payload,
        };
        let slot = match self.free.pop() {
            Some(i) => {
                self.slots[i] = Some(out);
                i
            }
            None => {
                self.slots.push(Some(out));
                self.slots.len() - 1
            }
        };
        self.heap.push(Reverse((t.0, self.order, slot)));
        self.order += 1;
    }

    fn drain(&mut self, until: i64) -> Vec<SensorOutput> {
        let mut v = Vec::new();
        while let Some(Reverse((t, _, slot))) = self.heap.peek().copied() {
            if t > until {
                break;
            }
            self.heap.pop();
            if let Some(o) = self.slots[slot].take() {
                v.push(o);
            }
            self.free.push(slot);
        }
        v
    }

    fn in_dropout(&self, s: SensorKind, t: f64) -> bool {
        self.sc
            .transport
            .dropouts
            .iter()
            .any(|d| d.sensor == s && t >= d.start_s && t < d.end_s)
    }

    fn sensor_pose_at(&self, f: f64, a: &Pose3, b: &Pose3) -> Pose3 {
        let body = Pose3::new(
            a.rotation.slerp(b.rotation, f),
            a.translation.lerp(b.translation, f),
        );
        body.compose(&self.lidar_extr)
    }

    fn fire_lidar(&mut self, t0: f64, t1: f64, a: &Pose3, b: &Pose3) -> Result<()> {
        let dual = self.sc.sensors.lidar_return_mode == ReturnMode::Dual;
        let seqs_per_pkt = if dual { 12 } else { 24 };
        let rate = std::f64::consts::TAU * self.sc.sensors.lidar_rotation_hz;
        let dt = t1 - t0;
        loop {
            let ts = self.seq as f64 * FIRING_CYCLE_S;
            if ts >= t1 {
                break;
            }
            let in_pkt = (self.seq % seqs_per_pkt) as usize;
            if in_pkt == 0 {
                self.pkt_t0 = ts;
                self.pkt_blocks.clear();
                self.pkt_ids.clear();
            }
            let sensor = self.sensor_pose_at(((ts - t0) / dt).clamp(0.0, 1.0), a, b);
            let mut strongest = [Return::default(); 16];
            let mut last = [Return::default(); 16];
            for l in 0..16 {
                let tl = ts + l as f64 * LASER_SPACING_S;
                let az = (self.az0 + rate * tl).rem_euclid(std::f64::consts::TAU);
                let (s, la) = self
                    .lidar
                    .fire(&self.world, &sensor, l, az, tl, &mut self.rng_lidar);
                strongest[l] = s;
                last[l] = la;
                if self.opts.collect_points {
                    let both = s == la;
                    let keep = |r: &Return, rt: ReturnType, pts: &mut Vec<LabelledPoint>| {
                        if let Some(id) = r.id {
                            let sp = self.lidar.point(l, az, r.raw);
                            pts.push(LabelledPoint {
                                world: sensor.transform_point(sp),
                                sensor: sp,
                                id,
                                intensity: r.intensity,
                                ring: l as u8,
                                return_type: rt,
                                time: tl,
                            });
                        }
                    };
                    match self.sc.sensors.lidar_return_mode {
                        ReturnMode::Strongest => keep(&s, ReturnType::Strongest, &mut self.points),
                        ReturnMode::Last => keep(&la, ReturnType::Last, &mut self.points),
                        ReturnMode::Dual if both => keep(&s, ReturnType::Both, &mut self.points),
                        ReturnMode::Dual => {
                            keep(&la, ReturnType::Last, &mut self.points);
                            keep(&s, ReturnType::Strongest, &mut self.points);
                        }
                    }
                }
            }
            let az_block = (self.az0 + rate * ts).rem_euclid(std::f64::consts::TAU);
            let az_deg = az_block.to_degrees();
            let az_deg = if az_deg < 360.0 { az_deg } else { 0.0 };
            let fill =
                |rs: &[Return; 16], blk: &mut EncodeBlock, ids: &mut Vec<i32>, half: usize| {
                    for (l, r) in rs.iter().enumerate() {
                        blk.channels[half * 16 + l] = EncodeChannel {
                            distance_m: r.raw as f64 * crate::lidar::RANGE_UNIT_M,
                            reflectivity: r.intensity,
                        };
                        ids[half * 16 + l] = r.id.map_or(-1, i32::from);
                    }
                };
            if dual {
                // block pair: even = last, odd = strongest; each firing sequence fills a half
                let half = in_pkt % 2;
                if half == 0 {
                    for _ in 0..2 {
                        self.pkt_blocks.push(EncodeBlock::uniform(az_deg, 0.0, 0));
                        self.pkt_ids.extend([-1; 32]);
                    }
                }
                let nb = self.pkt_blocks.len();
                let mut ids_l = vec![-1; 32];
                let mut ids_s = vec![-1; 32];
                fill(&last, &mut self.pkt_blocks[nb - 2], &mut ids_l, half);
                fill(&strongest, &mut self.pkt_blocks[nb - 1], &mut ids_s, half);
                let base = (nb - 2) * 32;
                for k in 0..16 {
                    self.pkt_ids[base + half * 16 + k] = ids_l[half * 16 + k];
                    self.pkt_ids[base + 32 + half * 16 + k] = ids_s[half * 16 + k];
                }
            } else {
                let half = in_pkt % 2;
                if half == 0 {
                    self.pkt_blocks.push(EncodeBlock::uniform(az_deg, 0.0, 0));
                    self.pkt_ids.extend([-1; 32]);
                }
                let nb = self.pkt_blocks.len();
                let rs = if self.sc.sensors.lidar_return_mode == ReturnMode::Last {
                    &last
                } else {
                    &strongest
                };
                let mut ids = vec![-1; 32];
                fill(rs, &mut self.pkt_blocks[nb - 1], &mut ids, half);
                let base = (nb - 1) * 32;
                for k in 0..16 {
                    self.pkt_ids[base + half * 16 + k] = ids[half * 16 + k];
                }
            }
            self.seq += 1;
            if in_pkt + 1 == seqs_per_pkt as usize {
                self.emit_data_packet()?;
            }
        }
        while self.next_position < t1 {
            let tp = self.next_position;
            let iv = self.sc.sensors.lidar_position_interval_s;
            self.next_position += iv * self.rng_lidar.gen_range(0.25..1.75);
            if self.in_dropout(SensorKind::Lidar, tp) {
                continue;
            }
            // no GPS receiver on the rover's VLP-16: PPS absent, empty NMEA
            let bytes = encode_position_packet(self.lidar_clock_us(tp), PpsStatus::Absent, "")
                .map_err(|e| SimError::Encode(format!("VLP-16 position packet: {e}")))?;
            self.stats.lidar_position_packets += 1;
            self.send_udp(tp, Channel::LidarPosition, bytes.to_vec(), None);
        }
        Ok(())
    }

    fn emit_data_packet(&mut self) -> Result<()> {
        let t0 = self.pkt_t0;
        self.pkt_index += 1;
        if self.in_dropout(SensorKind::Lidar, t0) || self.pkt_blocks.len() != 12 {
            return Ok(());
        }
        let mut blocks = [EncodeBlock::uniform(0.0, 0.0, 0); 12];
        blocks.copy_from_slice(&self.pkt_blocks);
        let toh = self.lidar_clock_us(t0);
        let mode = match self.sc.sensors.lidar_return_mode {
            ReturnMode::Strongest => VlpMode::Strongest,
            ReturnMode::Last => VlpMode::Last,
            ReturnMode::Dual => VlpMode::Dual,
        };
        let bytes = encode_data_packet(&blocks, toh, mode, MODEL_VLP16)
            .map_err(|e| {
                SimError::Encode(format!("VLP-16 data packet {}: {e}", self.pkt_index - 1))
            })?
            .to_vec();
        self.stats.lidar_data_packets += 1;
        self.stats.lidar_returns += self.pkt_ids.iter().filter(|i| **i >= 0).count() as u64;
        let labels = self.opts.truth.then(|| {
            json!({
                "packet": self.pkt_index - 1,
                "t": t0,
                "toh_us": toh,
                "ids": self.pkt_ids,
            })
        });
        self.send_udp(t0, Channel::LidarData, bytes, labels);
        Ok(())
    }

    fn send_udp(&mut self, t: f64, ch: Channel, bytes: Vec<u8>, labels: Option<serde_json::Value>) {
        let tr = &self.sc.transport;
        let (loss, dup, delay, jit) = (
            tr.udp_loss,
            tr.udp_duplication,
            tr.lidar_delay_s,
            tr.lidar_jitter_s,
        );
        if loss > 0.0 && self.rng_net.gen_bool(loss) {
            self.stats.lidar_lost += 1;
            return;
        }
        let u: f64 = self.rng_net.gen_range(1e-12..1.0);
        let tr_t = t + delay - jit * u.ln();
        let h = self.host_time(tr_t);
        if dup > 0.0 && self.rng_net.gen_bool(dup) {
            self.stats.lidar_duplicated += 1;
            let h2 = HostTime(h.0 + self.rng_net.gen_range(1_000..50_000));
            self.push(h2, ch, Payload::Raw(bytes.clone()));
        }
        self.push(h, ch, Payload::Raw(bytes));
        if let Some(l) = labels {
            self.push(h, Channel::TruthLabels, Payload::Json(l));
        }
    }

    fn run_imu(&mut self, t0: f64, t1: f64, a: &Pose3, b: &Pose3) -> Result<()> {
        let rate = self.sc.sensors.imu_rate_hz;
        let dt = t1 - t0;
        loop {
            let ti = self.imu_next as f64 / rate;
            if ti >= t1 {
                break;
            }
            self.imu_next += 1;
            if self.in_dropout(SensorKind::Imu, ti) {
                continue;
            }
            let f = ((ti - t0) / dt).clamp(0.0, 1.0);
            let body = Pose3::new(
                a.rotation.slerp(b.rotation, f),
                a.translation.lerp(b.translation, f),
            );
            let imu = body.compose(&self.imu_extr);
            // ENU/FLU → NED/FRD
            let r_flu = imu.rotation;
            let q_frd = ENU_TO_NED * r_flu * DQuat::from_rotation_x(std::f64::consts::PI);
            let (roll, pitch, yaw) = quat_to_rpy(q_frd);
            let s = &self.sc.sensors;
            let rp = s.imu_roll_pitch_sigma_deg.to_radians();
            let hs = s.imu_heading_sigma_deg.to_radians();
            let period = 1.0 / rate;
            let er = self.imu_err[0].step(&mut self.rng_imu, rp, 5.0, period);
            let ep = self.imu_err[1].step(&mut self.rng_imu, rp, 5.0, period);
            let ey = self.imu_err[2].step(&mut self.rng_imu, hs, 20.0, period);
            let mis = s.imu_heading_misalignment_deg.to_radians();
            let euler = [
                roll + er,
                pitch + ep,
                lidarnav_core::geom::wrap_angle(yaw + mis + ey),
            ];
            // kinematics in the world, then into the sensor (FRD) frame
            let acc_w = (self.vel - self.prev_vel) / dt;
            let spec_w = acc_w + DVec3::new(0.0, 0.0, G);
            let dq = a.rotation.inverse() * b.rotation;
            let (axis, ang) = dq.to_axis_angle();
            let omega_body = axis * (ang / dt);
            let omega_imu = self.imu_extr.rotation.inverse() * omega_body;
            let spec_imu = r_flu.inverse() * spec_w;
            let flu_to_frd = |v: DVec3| DVec3::new(v.x, -v.y, -v.z);
            let an = self.sc.sensors.imu_accel_sigma_g;
            let gn = self.sc.sensors.imu_gyro_sigma_rads;
            let mut noise3 = |s: f64| -> DVec3 {
                let n: [f64; 3] = [
                    self.rng_imu.sample(StandardNormal),
                    self.rng_imu.sample(StandardNormal),
                    self.rng_imu.sample(StandardNormal),
                ];
                DVec3::from_array(n) * s
            };
            let accel = flu_to_frd(spec_imu) / G + noise3(an);
            let gyro = flu_to_frd(omega_imu) + noise3(gn);
            let mag_frd = q_frd.inverse() * DVec3::from_array(MAG_NED) + noise3(0.002);
            let (week, tow_s) = wire::gps_week_tow(self.utc(ti));
            let f32x3 = |v: DVec3| [v.x as f32, v.y as f32, v.z as f32];
            let enc = |e: lidarnav_mip::EncodeError| SimError::Encode(format!("MIP packet: {e}"));
            // PPS valid, time refreshed, initialised
            let ts = GpsTimestamp {
                tow_s,
                week,
                flags: 0x0007,
            };
            let imu_pkt = encode_packet(
                0x80,
                &[
                    MipField::ScaledAccel(f32x3(accel)),
                    MipField::ScaledGyro(f32x3(gyro)),
                    MipField::ScaledMag(f32x3(mag_frd)),
                    MipField::GpsCorrelationTimestamp(ts),
                ],
            )
            .map_err(enc)?;
            let filt_pkt = encode_packet(
                0x82,
                &[
                    MipField::FilterGpsTimestamp(GpsTimestamp {
                        tow_s,
                        week,
                        flags: 0x0001,
                    }),
                    // running, solution valid; dynamics mode 2 (automotive)
                    MipField::FilterStatus(FilterStatus {
                        filter_state: 2,
                        dynamics_mode: 2,
                        status_flags: 0,
                    }),
                    MipField::FilterEuler(Euler {
                        roll: euler[0] as f32,
                        pitch: euler[1] as f32,
                        yaw: euler[2] as f32,
                        valid: 1,
                    }),
                ],
            )
            .map_err(enc)?;
            self.stats.imu_packets += 2;
            // `imu_delay_s` is the static line delay as `lidarnav_sync::SyncConfig` defines
            // it: from the sample's stamp to the host being able to read the last byte of the
            // IMU packet that carries it, so the first byte goes onto the line that packet's
            // transmission time earlier (never before the sample itself).
            let tx = self.imu_line.byte_s * imu_pkt.len() as f64;
            let t_line = ti + (self.sc.transport.imu_delay_s - tx).max(0.0);
            let mut bytes = imu_pkt;
            bytes.extend_from_slice(&filt_pkt);
            self.imu_line.send(t_line, bytes);
        }
        Ok(())
    }

    fn run_rtk(&mut self, t0: f64, t1: f64, a: &Pose3, b: &Pose3) -> Result<()> {
        let rate = self.sc.sensors.rtk_rate_hz;
        let dt = t1 - t0;
        loop {
            let te = self.rtk_next as f64 / rate;
            if te >= t1 {
                break;
            }
            self.rtk_next += 1;
            let period = 1.0 / rate;
            let mode = self.rtk_mode(te);
            // error processes run regardless, so a mode change does not jump the others
            // (σ horizontal, σ vertical, correlation time, white noise) per kind
            const KINDS: [(f64, f64, f64, f64); 3] = [
                (0.008, 0.012, 30.0, 0.006), // fixed
                (0.12, 0.18, 20.0, 0.02),    // float
                (1.2, 2.0, 60.0, 0.3),       // SPP
            ];
            let mut errs = [[0.0; 3]; 3];
            for (kind, (sig_h, sig_v, tau, white)) in KINDS.iter().enumerate() {
                for (k, e) in errs[kind].iter_mut().enumerate() {
                    let s = if k == 2 { *sig_v } else { *sig_h };
                    let w: f64 = self.rng_rtk.sample(StandardNormal);
                    *e = self.rtk_err[kind][k].step(&mut self.rng_rtk, s, *tau, period) + white * w;
                }
            }
            let err = match mode {
                RtkMode::Fixed => errs[0],
                RtkMode::Float => errs[1],
                RtkMode::Spp => errs[2],
                RtkMode::None => [0.0; 3],
            };
            if self.in_dropout(SensorKind::Rtk, te) {
                continue;
            }
            let f = ((te - t0) / dt).clamp(0.0, 1.0);
            let body = Pose3::new(
                a.rotation.slerp(b.rotation, f),
                a.translation.lerp(b.translation, f),
            );
            let ant = body.transform_point(DVec3::from_array(self.sc.rover.mounts.antenna_xyz));
            let meas = ant + DVec3::from_array(err);
            let (week, tow_s) = wire::gps_week_tow(self.utc(te));
            let tow_ms = (tow_s * 1000.0).round() as u32;
            let sender = self.sc.sensors.sbp_sender;
            let enc = |e: lidarnav_sbp::EncodeError| SimError::Encode(format!("SBP frame: {e}"));
            let mut bytes = Vec::new();
            // time source: GNSS solution (1), none without a solution
            let time_flags = if mode == RtkMode::None { 0 } else { 1 };
            let g = Generation::Current;
            bytes.extend(
                GpsTime {
                    generation: g,
                    sender,
                    week,
                    tow_ms,
                    ns_residual: 0,
                    flags: time_flags,
                }
                .encode()
                .map_err(enc)?,
            );
            let utc = UtcDateTime::from_unix_seconds(self.utc(te));
            let sec = utc.second.floor();
            bytes.extend(
                UtcTime {
                    sender,
                    flags: time_flags,
                    tow_ms,
                    year: utc.year as u16,
                    month: utc.month as u8,
                    day: utc.day as u8,
                    hours: utc.hour as u8,
                    minutes: utc.minute as u8,
                    seconds: sec as u8,
                    ns: ((utc.second - sec) * 1e9).round().min(999_999_999.0) as u32,
                }
                .encode()
                .map_err(enc)?,
            );
            let n_sats = 12 + (self.rtk_next % 5) as u8;
            if mode != RtkMode::None {
                let llh = self.enu.to_llh(meas.to_array());
                let (fix, hacc, vacc) = match mode {
                    RtkMode::Fixed => (FixMode::FixedRtk, 0.014, 0.022),
                    RtkMode::Float => (FixMode::FloatRtk, 0.15, 0.25),
                    _ => (FixMode::Spp, 1.5, 2.5),
                };
                bytes.extend(
                    PosLlh::new(
                        g,
                        sender,
                        tow_ms,
                        llh.lat_deg,
                        llh.lon_deg,
                        llh.height_m,
                        hacc,
                        vacc,
                        n_sats,
                        fix,
                    )
                    .and_then(|r| r.encode())
                    .map_err(enc)?,
                );
                if matches!(mode, RtkMode::Fixed | RtkMode::Float) {
                    let base = DVec3::from_array(self.sc.base_station_enu);
                    let bl = meas - base;
                    let [n, e, d] = lidarnav_core::geodesy::enu_to_ned(bl.to_array());
                    bytes.extend(
                        BaselineNed::new(g, sender, tow_ms, n, e, d, hacc, vacc, n_sats, fix)
                            .and_then(|r| r.encode())
                            .map_err(enc)?,
                    );
                }
            }
            self.stats.sbp_frames += if mode == RtkMode::None {
                2
            } else if mode == RtkMode::Spp {
                3
            } else {
                4
            };
            self.rtk_line
                .send(te + self.sc.transport.rtk_delay_s, bytes);
        }
        Ok(())
    }

    /// The RTK mode scheduled at simulation time `t`.
    pub fn rtk_mode(&self, t: f64) -> RtkMode {
        let mut m = RtkMode::Fixed;
        let mut best = f64::NEG_INFINITY;
        for s in &self.sc.sensors.rtk_schedule {
            if s.start_s <= t && s.start_s >= best {
                best = s.start_s;
                m = s.mode;
            }
        }
        m
    }

    fn read_serial(&mut self, t1: f64) {
        let iv = self.sc.transport.serial_read_interval_s;
        let max = self.sc.transport.serial_read_max;
        for which in 0..2 {
            loop {
                let line = if which == 0 {
                    &mut self.imu_line
                } else {
                    &mut self.rtk_line
                };
                let tr = line.next_read;
                if tr >= t1 {
                    break;
                }
                let bytes = line.read(tr, max);
                let ch = line.channel;
                // a read returns as soon as data is there: the next one follows a poll interval later
                let next = tr + iv * self.rng_net.gen_range(0.5..1.5);
                let line = if which == 0 {
                    &mut self.imu_line
                } else {
                    &mut self.rtk_line
                };
                line.next_read = next;
                if !bytes.is_empty() {
                    self.stats.serial_reads += 1;
                    let h = self.host_time(tr);
                    self.push(h, ch, Payload::Raw(bytes));
                }
            }
        }
    }

    fn setup_json(&self) -> serde_json::Value {
        let tr = &self.sc.transport;
        let s = &self.sc.sensors;
        json!({
            "mounts": self.sc.rover.mounts,
            "vehicle": self.sc.rover.vehicle,
            "lever_arm_m": self.sc.rover.mounts.antenna_xyz,
            "imu_heading_misalignment_deg": s.imu_heading_misalignment_deg,
            "imu_frame": "MIP reports NED/FRD: roll, pitch as the FLU frame, yaw_ned = 90° − yaw_enu + misalignment",
            "enu_origin": self.sc.origin,
            "base_station_enu": self.sc.base_station_enu,
            "lidar": {
                "rotation_hz": s.lidar_rotation_hz,
                "return_mode": s.lidar_return_mode,
                "range_sigma_m": s.lidar_range_sigma_m,
                "azimuth_at_start_deg": self.az0.to_degrees(),
                "elevation_deg": self.lidar.calib.elevation_deg,
                "vert_offset_m": self.lidar.calib.vert_offset_m,
                "clock_at_start_us": self.lidar_clock_us(0.0),
                "powered_for_s": s.lidar_powered_for_s,
                "clock_drift_ppm": tr.lidar_clock_drift_ppm,
                "clock_reset_s": tr.lidar_clock_reset_s,
            },
            "host_clock": {
                "start_unix_s": tr.start_unix_s,
                "offset_s": tr.host_clock_offset_s,
                "drift_ppm": tr.host_clock_drift_ppm,
            },
            "delays_s": {"lidar": tr.lidar_delay_s, "imu": tr.imu_delay_s, "rtk": tr.rtk_delay_s},
            "lidar_jitter_mean_s": tr.lidar_jitter_s,
            "dropouts": tr.dropouts,
            "udp_loss": tr.udp_loss,
            "udp_duplication": tr.udp_duplication,
            "rtk_schedule": s.rtk_schedule,
            "gps_utc_leap_s": wire::GPS_UTC_LEAP_S,
            "seed": self.opts.seed,
        })
    }
}

/// The rotation taking ENU coordinates to NED: π about (1, 1, 0)/√2.
pub const ENU_TO_NED: DQuat = DQuat::from_xyzw(
    std::f64::consts::FRAC_1_SQRT_2,
    std::f64::consts::FRAC_1_SQRT_2,
    0.0,
    0.0,
);
