//! The mission protocol (MAVLink's, as ArduPilot speaks it): reading the mission back from the
//! autopilot (MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT / MISSION_ITEM_INT …
//! → MISSION_ACK) and writing one to it (MISSION_COUNT → the autopilot requests each item →
//! MISSION_ACK). Pure state machines: they take received messages and the time, and return
//! what to send, so the same code serves lidarnav, the test ground station and the tests.
//!
//! ArduPilot keeps home as item 0 (a ground station uploads a placeholder there) and the
//! mission proper from item 1.
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType, MISSION_ACK_DATA,
    MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
};
use std::time::{Duration, Instant};

/// How long to wait for the other side before asking again.
pub const RETRY_AFTER: Duration = Duration::from_millis(1500);
/// How often to ask before giving up.
pub const MAX_TRIES: u32 = 5;

/// One mission item (MISSION_ITEM_INT's fields).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MissionItem {
    pub seq: u16,
    pub frame: MavFrame,
    pub command: MavCmd,
    pub current: u8,
    pub autocontinue: u8,
    pub params: [f32; 4],
    /// Latitude (or local x) · 1e7.
    pub x: i32,
    /// Longitude (or local y) · 1e7.
    pub y: i32,
    pub z: f32,
}

impl MissionItem {
    /// A NAV_WAYPOINT at a latitude/longitude (degrees), altitude relative to home.
    pub fn waypoint(seq: u16, lat_deg: f64, lon_deg: f64) -> MissionItem {
        // frame 6 (GLOBAL_RELATIVE_ALT_INT): deprecated in MAVLink, what ground stations and
        // ArduPilot use in MISSION_ITEM_INT
        #[allow(deprecated)]
        MissionItem {
            seq,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            current: 0,
            autocontinue: 1,
            params: [0.0; 4],
            x: (lat_deg * 1e7).round() as i32,
            y: (lon_deg * 1e7).round() as i32,
            z: 0.0,
        }
    }

    pub fn lat_deg(&self) -> f64 {
        f64::from(self.x) * 1e-7
    }

    pub fn lon_deg(&self) -> f64 {
        f64::from(self.y) * 1e-7
    }

    pub fn from_msg(m: &MISSION_ITEM_INT_DATA) -> MissionItem {
        MissionItem {
            seq: m.seq,
            frame: m.frame,
            command: m.command,
            current: m.current,
            autocontinue: m.autocontinue,
            params: [m.param1, m.param2, m.param3, m.param4],
            x: m.x,
            y: m.y,
            z: m.z,
        }
    }

    pub fn to_msg(&self, target_system: u8, target_component: u8) -> MavMessage {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: self.params[0],
            param2: self.params[1],
            param3: self.params[2],
            param4: self.params[3],
            x: self.x,
            y: self.y,
            z: self.z,
            seq: self.seq,
            command: self.command,
            target_system,
            target_component,
            frame: self.frame,
            current: self.current,
            autocontinue: self.autocontinue,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    }
}

/// A mission as the autopilot holds it (item 0 = home).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mission {
    pub items: Vec<MissionItem>,
}

impl Mission {
    /// Home placeholder + one NAV_WAYPOINT per (lat, lon), as a ground station uploads them.
    pub fn from_waypoints(home: (f64, f64), waypoints: &[(f64, f64)]) -> Mission {
        let mut items = vec![MissionItem::waypoint(0, home.0, home.1)];
        for (i, &(lat, lon)) in waypoints.iter().enumerate() {
            items.push(MissionItem::waypoint(i as u16 + 1, lat, lon));
        }
        Mission { items }
    }

    /// The navigation waypoints lidarnav drives to: (seq, lat, lon) of every NAV_WAYPOINT
    /// after home, in order.
    pub fn waypoints(&self) -> Vec<(u16, f64, f64)> {
        self.items
            .iter()
            .filter(|it| it.seq > 0 && it.command == MavCmd::MAV_CMD_NAV_WAYPOINT)
            .map(|it| (it.seq, it.lat_deg(), it.lon_deg()))
            .collect()
    }
}

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MissionError {
    #[error("the autopilot did not answer the mission protocol after {0} tries")]
    Timeout(u32),
    #[error("the autopilot refused the mission: {0:?}")]
    Refused(MavMissionResult),
    #[error("the mission has more than 65535 items")]
    TooLong,
}

/// What a protocol step gives.
#[derive(Debug, Default)]
pub struct Step {
    /// Messages to send now, in order.
    pub send: Vec<MavMessage>,
    /// Set once the transfer ended.
    pub finished: Option<Result<Mission, MissionError>>,
}

fn ack(target: (u8, u8), result: MavMissionResult) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: target.0,
        target_component: target.1,
        mavtype: result,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    })
}

fn request_item(target: (u8, u8), seq: u16) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: target.0,
        target_component: target.1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    })
}

/// Reads the mission back from the autopilot.
#[derive(Debug)]
pub struct MissionDownload {
    target: (u8, u8),
    count: Option<u16>,
    items: Vec<MissionItem>,
    last: MavMessage,
    sent_at: Instant,
    tries: u32,
    done: bool,
}

impl MissionDownload {
    /// Starts a download from `target` (system, component); send the returned request.
    pub fn start(target: (u8, u8), now: Instant) -> (MissionDownload, MavMessage) {
        let req = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: target.0,
            target_component: target.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        });
        let d = MissionDownload {
            target,
            count: None,
            items: Vec::new(),
            last: req.clone(),
            sent_at: now,
            tries: 1,
            done: false,
        };
        (d, req)
    }

    pub fn is_done(&self) -> bool {
        self.done
    }

    fn send(&mut self, m: MavMessage, now: Instant, step: &mut Step) {
        self.last = m.clone();
        self.sent_at = now;
        self.tries = 1;
        step.send.push(m);
    }

    /// Takes a message of the autopilot.
    pub fn on_message(&mut self, msg: &MavMessage, now: Instant) -> Step {
        let mut step = Step::default();
        if self.done {
            return step;
        }
        match msg {
            MavMessage::MISSION_COUNT(c)
                if c.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION
                    && self.count.is_none() =>
            {
                self.count = Some(c.count);
                if c.count == 0 {
                    self.done = true;
                    step.send
                        .push(ack(self.target, MavMissionResult::MAV_MISSION_ACCEPTED));
                    step.finished = Some(Ok(Mission::default()));
                } else {
                    self.send(request_item(self.target, 0), now, &mut step);
                }
            }
            MavMessage::MISSION_ITEM_INT(it)
                if it.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
            {
                let Some(count) = self.count else {
                    return step;
                };
                // an item we did not ask for (a duplicate) is ignored
                if usize::from(it.seq) != self.items.len() {
                    return step;
                }
                self.items.push(MissionItem::from_msg(it));
                if self.items.len() == usize::from(count) {
                    self.done = true;
                    step.send
                        .push(ack(self.target, MavMissionResult::MAV_MISSION_ACCEPTED));
                    step.finished = Some(Ok(Mission {
                        items: std::mem::take(&mut self.items),
                    }));
                } else {
                    let next = self.items.len() as u16;
                    self.send(request_item(self.target, next), now, &mut step);
                }
            }
            MavMessage::MISSION_ACK(a)
                if a.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION
                    && a.mavtype != MavMissionResult::MAV_MISSION_ACCEPTED =>
            {
                self.done = true;
                step.finished = Some(Err(MissionError::Refused(a.mavtype)));
            }
            _ => {}
        }
        step
    }

    /// Asks again when the autopilot did not answer in time; gives up after [`MAX_TRIES`].
    pub fn poll(&mut self, now: Instant) -> Step {
        retry(
            &mut self.done,
            &mut self.tries,
            &mut self.sent_at,
            &self.last,
            now,
        )
    }
}

/// The retry rule of both transfers: after [`RETRY_AFTER`] without an answer the last message
/// goes out again, and after [`MAX_TRIES`] the transfer ends with a time-out.
fn retry(
    done: &mut bool,
    tries: &mut u32,
    sent_at: &mut Instant,
    last: &MavMessage,
    now: Instant,
) -> Step {
    let mut step = Step::default();
    if *done || now.duration_since(*sent_at) < RETRY_AFTER {
        return step;
    }
    if *tries >= MAX_TRIES {
        *done = true;
        step.finished = Some(Err(MissionError::Timeout(*tries)));
        return step;
    }
    *tries += 1;
    *sent_at = now;
    step.send.push(last.clone());
    step
}

/// Writes a mission to the autopilot (what a ground station does).
#[derive(Debug)]
pub struct MissionUpload {
    target: (u8, u8),
    mission: Mission,
    sent_at: Instant,
    tries: u32,
    last: MavMessage,
    done: bool,
}

impl MissionUpload {
    /// Starts an upload; send the returned MISSION_COUNT.
    pub fn start(
        target: (u8, u8),
        mission: Mission,
        now: Instant,
    ) -> Result<(MissionUpload, MavMessage), MissionError> {
        let count = u16::try_from(mission.items.len()).map_err(|_| MissionError::TooLong)?;
        let msg = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count,
            target_system: target.0,
            target_component: target.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        });
        let u = MissionUpload {
            target,
            mission,
            sent_at: now,
            tries: 1,
            last: msg.clone(),
            done: false,
        };
        Ok((u, msg))
    }

    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Takes a message of the autopilot (MISSION_REQUEST, deprecated, is answered as
    /// MISSION_REQUEST_INT: with MISSION_ITEM_INT).
    #[allow(deprecated)]
    pub fn on_message(&mut self, msg: &MavMessage, now: Instant) -> Step {
        let mut step = Step::default();
        if self.done {
            return step;
        }
        let seq = match msg {
            MavMessage::MISSION_REQUEST_INT(r)
                if r.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
            {
                Some(r.seq)
            }
            MavMessage::MISSION_REQUEST(r)
                if r.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
            {
                Some(r.seq)
            }
            MavMessage::MISSION_ACK(a)
                if a.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
            {
                self.done = true;
                step.finished = Some(if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED {
                    Ok(self.mission.clone())
                } else {
                    Err(MissionError::Refused(a.mavtype))
                });
                None
            }
            _ => None,
        };
        if let Some(seq) = seq {
            if let Some(item) = self.mission.items.get(usize::from(seq)) {
                let m = item.to_msg(self.target.0, self.target.1);
                self.last = m.clone();
                self.sent_at = now;
                self.tries = 1;
                step.send.push(m);
            }
        }
        step
    }

    /// Sends the last message again when the autopilot went quiet.
    pub fn poll(&mut self, now: Instant) -> Step {
        retry(
            &mut self.done,
            &mut self.tries,
            &mut self.sent_at,
            &self.last,
            now,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A minimal vehicle side, to run both state machines against each other.
    fn vehicle_answer(stored: &Mission, msg: &MavMessage) -> Option<MavMessage> {
        match msg {
            MavMessage::MISSION_REQUEST_LIST(_) => {
                Some(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count: stored.items.len() as u16,
                    target_system: 255,
                    target_component: 0,
                    mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                    opaque_id: 0,
                }))
            }
            MavMessage::MISSION_REQUEST_INT(r) => {
                stored.items.get(r.seq as usize).map(|it| it.to_msg(255, 0))
            }
            _ => None,
        }
    }

    #[test]
    fn download_reads_every_item_in_order_and_acks() {
        let m = Mission::from_waypoints((47.0, 8.0), &[(47.0001, 8.0), (47.0001, 8.0001)]);
        let now = Instant::now();
        let (mut d, first) = MissionDownload::start((1, 1), now);
        let mut pending = vec![first];
        let mut got = None;
        let mut acks = 0;
        while let Some(out) = pending.pop() {
            if matches!(out, MavMessage::MISSION_ACK(_)) {
                acks += 1;
            }
            if let Some(ans) = vehicle_answer(&m, &out) {
                let step = d.on_message(&ans, now);
                pending.extend(step.send);
                if let Some(r) = step.finished {
                    got = Some(r.unwrap());
                }
            }
        }
        assert_eq!(got.as_ref(), Some(&m));
        assert_eq!(acks, 1);
        assert_eq!(got.unwrap().waypoints().len(), 2);
    }

    #[test]
    fn download_retries_then_gives_up() {
        let t0 = Instant::now();
        let (mut d, _) = MissionDownload::start((1, 1), t0);
        assert!(d.poll(t0 + Duration::from_millis(100)).send.is_empty());
        let mut t = t0;
        let mut resent = 0;
        loop {
            t += RETRY_AFTER;
            let s = d.poll(t);
            resent += s.send.len();
            if let Some(r) = s.finished {
                assert_eq!(r, Err(MissionError::Timeout(MAX_TRIES)));
                break;
            }
        }
        assert_eq!(resent as u32, MAX_TRIES - 1);
    }

    #[test]
    fn upload_answers_requests_and_ends_on_the_ack() {
        let m = Mission::from_waypoints((47.0, 8.0), &[(47.0001, 8.0)]);
        let now = Instant::now();
        let (mut u, count) = MissionUpload::start((1, 1), m.clone(), now).unwrap();
        assert!(matches!(count, MavMessage::MISSION_COUNT(ref c) if c.count == 2));
        for seq in 0..2 {
            let s = u.on_message(&request_item((255, 0), seq), now);
            assert_eq!(s.send, vec![m.items[seq as usize].to_msg(1, 1)]);
        }
        let s = u.on_message(&ack((255, 0), MavMissionResult::MAV_MISSION_ACCEPTED), now);
        assert_eq!(s.finished, Some(Ok(m)));
    }
}
