//! The vehicle side of the mission protocol, as ArduPilot documents it: a ground station
//! uploads (MISSION_COUNT, then the vehicle requests each item with MISSION_REQUEST_INT and
//! ends with MISSION_ACK) or downloads (MISSION_REQUEST_LIST → MISSION_COUNT, each
//! MISSION_REQUEST_INT answered with MISSION_ITEM_INT, the reader's MISSION_ACK ends it).
//! Item 0 is home: an uploaded item 0 is replaced by the vehicle's home, a downloaded one
//! is the vehicle's home.
use lidarnav_autopilot::mavlink::dialects::ardupilotmega::{
    MavMessage, MavMissionResult, MavMissionType, MISSION_ACK_DATA, MISSION_COUNT_DATA,
    MISSION_REQUEST_INT_DATA,
};
use lidarnav_autopilot::mission::MissionItem;

/// Resend an item request after this long, s.
pub const REQUEST_RETRY_S: f64 = 1.0;
/// Give an upload up after this many requests of one item.
pub const REQUEST_TRIES: u32 = 5;

#[derive(Debug)]
struct Upload {
    link: usize,
    from: (u8, u8),
    count: u16,
    items: Vec<MissionItem>,
    sent_at: f64,
    tries: u32,
}

/// What the server wants sent: to the link the request came from.
pub type Reply = (usize, MavMessage);

/// The stored mission and the transfer in progress.
#[derive(Debug, Default)]
pub struct MissionServer {
    pub items: Vec<MissionItem>,
    /// Changes with every accepted upload (MISSION_CURRENT.mission_id).
    pub mission_id: u32,
    upload: Option<Upload>,
    /// Uploads accepted so far.
    pub uploads: u32,
}

fn ack(
    to: (u8, u8),
    result: MavMissionResult,
    mission_type: MavMissionType,
    id: u32,
) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: to.0,
        target_component: to.1,
        mavtype: result,
        mission_type,
        opaque_id: id,
    })
}

fn request(to: (u8, u8), seq: u16) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: to.0,
        target_component: to.1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    })
}

/// A simple id of a mission's content (FNV-1a over the items), never 0.
fn mission_id(items: &[MissionItem]) -> u32 {
    let mut h: u32 = 0x811c_9dc5;
    for it in items {
        for b in it
            .seq
            .to_le_bytes()
            .iter()
            .chain(&(it.command as u16).to_le_bytes())
            .chain(&it.x.to_le_bytes())
            .chain(&it.y.to_le_bytes())
            .chain(&it.z.to_le_bytes())
        {
            h = (h ^ u32::from(*b)).wrapping_mul(0x0100_0193);
        }
    }
    h.max(1)
}

impl MissionServer {
    /// Handles a mission message from `from` (system, component) on `link`; `home` is the
    /// vehicle's home as item 0.
    pub fn on_message(
        &mut self,
        link: usize,
        from: (u8, u8),
        msg: &MavMessage,
        home: MissionItem,
        now: f64,
    ) -> Vec<Reply> {
        let mut out = Vec::new();
        match msg {
            MavMessage::MISSION_COUNT(c) => {
                if c.mission_type != MavMissionType::MAV_MISSION_TYPE_MISSION {
                    out.push((
                        link,
                        ack(
                            from,
                            MavMissionResult::MAV_MISSION_UNSUPPORTED,
                            c.mission_type,
                            0,
                        ),
                    ));
                } else if c.count == 0 {
                    self.items.clear();
                    self.mission_id = 0;
                    self.uploads += 1;
                    out.push((
                        link,
                        ack(
                            from,
                            MavMissionResult::MAV_MISSION_ACCEPTED,
                            c.mission_type,
                            0,
                        ),
                    ));
                } else {
                    self.upload = Some(Upload {
                        link,
                        from,
                        count: c.count,
                        items: Vec::new(),
                        sent_at: now,
                        tries: 1,
                    });
                    out.push((link, request(from, 0)));
                }
            }
            MavMessage::MISSION_ITEM_INT(it) => {
                let Some(up) = self.upload.as_mut().filter(|u| u.link == link) else {
                    return out;
                };
                if usize::from(it.seq) != up.items.len() {
                    // out of order: ask again for the one we need
                    out.push((link, request(up.from, up.items.len() as u16)));
                    return out;
                }
                up.items.push(MissionItem::from_msg(it));
                if up.items.len() == usize::from(up.count) {
                    let mut items = std::mem::take(&mut up.items);
                    let to = up.from;
                    self.upload = None;
                    items[0] = MissionItem { seq: 0, ..home };
                    self.mission_id = mission_id(&items);
                    self.items = items;
                    self.uploads += 1;
                    out.push((
                        link,
                        ack(
                            to,
                            MavMissionResult::MAV_MISSION_ACCEPTED,
                            MavMissionType::MAV_MISSION_TYPE_MISSION,
                            self.mission_id,
                        ),
                    ));
                } else {
                    up.sent_at = now;
                    up.tries = 1;
                    out.push((link, request(up.from, up.items.len() as u16)));
                }
            }
            MavMessage::MISSION_REQUEST_LIST(r) => {
                let count = if r.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION {
                    self.items.len() as u16
                } else {
                    0
                };
                out.push((
                    link,
                    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                        count,
                        target_system: from.0,
                        target_component: from.1,
                        mission_type: r.mission_type,
                        opaque_id: self.mission_id,
                    }),
                ));
            }
            MavMessage::MISSION_REQUEST_INT(r)
                if r.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
            {
                let item = match r.seq {
                    0 if !self.items.is_empty() => Some(MissionItem { seq: 0, ..home }),
                    s => self.items.get(usize::from(s)).copied(),
                };
                match item {
                    Some(it) => out.push((link, it.to_msg(from.0, from.1))),
                    None => out.push((
                        link,
                        ack(
                            from,
                            MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                            r.mission_type,
                            0,
                        ),
                    )),
                }
            }
            MavMessage::MISSION_CLEAR_ALL(c)
                if c.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
            {
                self.items.clear();
                self.mission_id = 0;
                out.push((
                    link,
                    ack(
                        from,
                        MavMissionResult::MAV_MISSION_ACCEPTED,
                        c.mission_type,
                        0,
                    ),
                ));
            }
            _ => {}
        }
        out
    }

    /// Re-requests the awaited item of an upload that went quiet; gives up after
    /// [`REQUEST_TRIES`] with an error ACK.
    pub fn poll(&mut self, now: f64) -> Vec<Reply> {
        let mut out = Vec::new();
        let Some(up) = self.upload.as_mut() else {
            return out;
        };
        if now - up.sent_at < REQUEST_RETRY_S {
            return out;
        }
        if up.tries >= REQUEST_TRIES {
            out.push((
                up.link,
                ack(
                    up.from,
                    MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                    MavMissionType::MAV_MISSION_TYPE_MISSION,
                    0,
                ),
            ));
            self.upload = None;
            return out;
        }
        up.tries += 1;
        up.sent_at = now;
        out.push((up.link, request(up.from, up.items.len() as u16)));
        out
    }
}
