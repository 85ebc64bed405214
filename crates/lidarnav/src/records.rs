//! Decoded items as output records: one JSON line or one CSV row each, for every kind the
//! decoders produce (VLP-16 points and position packets, MIP IMU / attitude / other packets,
//! SBP messages). Serialisation never panics: every writer returns its error.
//!
//! JSON lines: `{"type": "point" | "position" | "imu" | "attitude" | "mip" | "gnss",
//! "host_time_s": …, …}`; `host_time_s` is `null` for raw serial logs (they have no host
//! time), non-finite numbers are `null`. CSV: one file per [`Kind`], its header in
//! [`Kind::csv_header`]; text fields (NMEA sentences, MIP field lists as JSON) are quoted.
use crate::acquire::Item;
use lidarnav_core::HostTime;
use lidarnav_mip::{AttitudeSample, ImuSample, MipField, MipRecord};
use lidarnav_sbp::SbpRecord;
use serde::Serialize;
use std::io::{self, Write};

/// The kinds of record, one CSV file each.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Kind {
    Point,
    Position,
    Imu,
    Attitude,
    Mip,
    Gnss,
}

impl Kind {
    /// Suffix of the kind's CSV file next to `OUT.csv` (points go to `OUT.csv` itself).
    pub fn csv_suffix(self) -> &'static str {
        match self {
            Kind::Point => "",
            Kind::Position => "position",
            Kind::Imu => "imu",
            Kind::Attitude => "attitude",
            Kind::Mip => "mip",
            Kind::Gnss => "gnss",
        }
    }

    pub fn csv_header(self) -> &'static str {
        match self {
            Kind::Point => "host_time_s,time_s,x,y,z,intensity,ring,laser_id,azimuth_deg,distance_m,return_type",
            Kind::Position => "host_time_s,toh_us,pps,nmea",
            Kind::Imu => "host_time_s,gps_time_s,accel_x_g,accel_y_g,accel_z_g,gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s,mag_x_gauss,mag_y_gauss,mag_z_gauss",
            Kind::Attitude => "host_time_s,gps_time_s,roll_rad,pitch_rad,yaw_rad,valid",
            Kind::Mip => "host_time_s,offset,descriptor_set,fields",
            Kind::Gnss => "host_time_s,offset,msg_type,sender,tow_ms,kind,lat_deg,lon_deg,height_m,n_m,e_m,d_m,n_sats,fix",
        }
    }
}

/// One output record.
#[derive(Debug, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Record<'a> {
    Point {
        host_time_s: Option<f64>,
        time_s: f64,
        x: f32,
        y: f32,
        z: f32,
        intensity: u8,
        ring: u8,
        laser_id: u8,
        azimuth_deg: f32,
        distance_m: f32,
        return_type: u8,
    },
    Position {
        host_time_s: Option<f64>,
        toh_us: u32,
        pps: String,
        nmea: &'a str,
    },
    Imu {
        host_time_s: Option<f64>,
        offset: u64,
        sample: &'a ImuSample,
    },
    Attitude {
        host_time_s: Option<f64>,
        offset: u64,
        sample: &'a AttitudeSample,
    },
    Mip {
        host_time_s: Option<f64>,
        offset: u64,
        descriptor_set: u8,
        fields: &'a [MipField],
    },
    Gnss {
        host_time_s: Option<f64>,
        offset: u64,
        msg_type: u16,
        sender: u16,
        record: &'a SbpRecord,
    },
}

/// Calls `f` with every record of `item` (a LiDAR packet gives one per point).
pub fn for_each_record(
    item: &Item<'_>,
    f: &mut dyn FnMut(Record<'_>) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let h = |t: &Option<HostTime>| t.map(|t| t.as_secs_f64());
    match item {
        Item::Lidar { host, points, .. } => {
            for p in points.iter() {
                f(Record::Point {
                    host_time_s: h(host),
                    time_s: p.time,
                    x: p.x,
                    y: p.y,
                    z: p.z,
                    intensity: p.intensity,
                    ring: p.ring,
                    laser_id: p.laser_id,
                    azimuth_deg: p.azimuth,
                    distance_m: p.distance,
                    return_type: p.return_type.code(),
                })?;
            }
            Ok(())
        }
        Item::Position { host, packet } => f(Record::Position {
            host_time_s: h(host),
            toh_us: packet.toh_us,
            pps: format!("{:?}", packet.pps),
            nmea: &packet.nmea,
        }),
        Item::Mip { host, packet } => {
            let (host_time_s, offset) = (h(host), packet.offset);
            f(match &packet.record {
                MipRecord::Imu(sample) => Record::Imu {
                    host_time_s,
                    offset,
                    sample,
                },
                MipRecord::Attitude(sample) => Record::Attitude {
                    host_time_s,
                    offset,
                    sample,
                },
                MipRecord::Other {
                    descriptor_set,
                    fields,
                } => Record::Mip {
                    host_time_s,
                    offset,
                    descriptor_set: *descriptor_set,
                    fields,
                },
            })
        }
        Item::Sbp { host, message } => f(Record::Gnss {
            host_time_s: h(host),
            offset: message.offset,
            msg_type: message.msg_type,
            sender: message.sender,
            record: &message.record,
        }),
    }
}

/// A CSV field: quoted (inner quotes doubled) when it holds a comma, a quote or a line break.
fn csv_text(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

fn host(t: Option<f64>) -> String {
    t.map(|t| format!("{t:.9}")).unwrap_or_default()
}

impl Record<'_> {
    pub fn kind(&self) -> Kind {
        match self {
            Record::Point { .. } => Kind::Point,
            Record::Position { .. } => Kind::Position,
            Record::Imu { .. } => Kind::Imu,
            Record::Attitude { .. } => Kind::Attitude,
            Record::Mip { .. } => Kind::Mip,
            Record::Gnss { .. } => Kind::Gnss,
        }
    }

    /// One JSON line.
    pub fn write_json(&self, w: &mut dyn Write) -> io::Result<()> {
        serde_json::to_writer(&mut *w, self).map_err(io::Error::other)?;
        w.write_all(b"\n")
    }

    /// One CSV row of [`Kind::csv_header`]'s columns.
    pub fn write_csv(&self, w: &mut dyn Write) -> io::Result<()> {
        match self {
            Record::Point {
                host_time_s,
                time_s,
                x,
                y,
                z,
                intensity,
                ring,
                laser_id,
                azimuth_deg,
                distance_m,
                return_type,
            } => writeln!(
                w,
                "{},{time_s:.6},{x},{y},{z},{intensity},{ring},{laser_id},{azimuth_deg},{distance_m},{return_type}",
                host(*host_time_s)
            ),
            Record::Position {
                host_time_s,
                toh_us,
                pps,
                nmea,
            } => writeln!(
                w,
                "{},{toh_us},{pps},{}",
                host(*host_time_s),
                csv_text(nmea)
            ),
            Record::Imu {
                host_time_s,
                sample: s,
                ..
            } => {
                let three = |v: Option<[f32; 3]>| match v {
                    Some([a, b, c]) => format!("{a},{b},{c}"),
                    None => ",,".to_string(),
                };
                writeln!(
                    w,
                    "{},{},{},{},{}",
                    host(*host_time_s),
                    opt(s.gps().map(|t| t.gps_seconds())),
                    three(s.accel_g),
                    three(s.gyro_rad_s),
                    three(s.mag_gauss)
                )
            }
            Record::Attitude {
                host_time_s,
                sample: s,
                ..
            } => {
                let gt = opt(s.gps_time.or(s.shared_gps_time).map(|t| t.gps_seconds()));
                match s.euler {
                    Some(e) => writeln!(
                        w,
                        "{},{gt},{},{},{},{}",
                        host(*host_time_s),
                        e.roll,
                        e.pitch,
                        e.yaw,
                        e.valid
                    ),
                    None => writeln!(w, "{},{gt},,,,", host(*host_time_s)),
                }
            }
            Record::Mip {
                host_time_s,
                offset,
                descriptor_set,
                fields,
            } => {
                let json = serde_json::to_string(fields).map_err(io::Error::other)?;
                writeln!(
                    w,
                    "{},{offset},{descriptor_set},{}",
                    host(*host_time_s),
                    csv_text(&json)
                )
            }
            Record::Gnss {
                host_time_s,
                offset,
                msg_type,
                sender,
                record,
            } => {
                let head = format!("{},{offset},{msg_type},{sender}", host(*host_time_s));
                match record {
                    SbpRecord::PosLlh(p) => writeln!(
                        w,
                        "{head},{},pos_llh,{},{},{},,,,{},{}",
                        p.tow_ms,
                        p.lat_deg,
                        p.lon_deg,
                        p.height_m,
                        p.n_sats,
                        p.fix.name()
                    ),
                    SbpRecord::BaselineNed(b) => writeln!(
                        w,
                        "{head},{},baseline_ned,,,,{},{},{},{},{}",
                        b.tow_ms,
                        b.n_m,
                        b.e_m,
                        b.d_m,
                        b.n_sats,
                        b.fix.name()
                    ),
                    SbpRecord::GpsTime(g) => writeln!(w, "{head},{},gps_time,,,,,,,,", g.tow_ms),
                    SbpRecord::UtcTime(u) => writeln!(w, "{head},{},utc_time,,,,,,,,", u.tow_ms),
                    SbpRecord::Other { .. } => writeln!(w, "{head},,other,,,,,,,,"),
                }
            }
        }
    }
}

#[cfg(test)]
#[path = "records_tests.rs"]
mod tests;
