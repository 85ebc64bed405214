//! Helpers for `scripts/check-velodyne.sh`:
//! - `dump FILE.pcap`: decode every data packet on its own, one CSV row per point on stdout
//!   (`pkt,toh_us,x,y,z,intensity,time,ring,return_type,azimuth`, time relative to the packet);
//! - `synth OUT.pcap`: write a synthetic capture made by our encoders: 10 Hz strongest-return
//!   packets across the 359.99° → 0° wrap, packets with a field-of-view gap (the sensor skips
//!   from 100° to 160° between blocks 5 and 6), dual-return packets, and position packets.
use etherparse::PacketBuilder;
use lidarnav_velodyne::*;
use std::io::Write;

fn udp_frame(port: u16, payload: &[u8]) -> Result<Vec<u8>, Box<dyn std::error::Error>> {
    let mut out = Vec::new();
    PacketBuilder::ethernet2([0x60, 0x76, 0x88, 0, 0, 1], [0xFF; 6])
        .ipv4([192, 168, 1, 201], [255, 255, 255, 255], 64)
        .udp(port, port)
        .write(&mut out, payload)?;
    Ok(out)
}

fn synth(path: &str) -> Result<(), Box<dyn std::error::Error>> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    // pcap global header: µs, Ethernet
    f.write_all(&0xA1B2C3D4u32.to_le_bytes())?;
    f.write_all(&2u16.to_le_bytes())?;
    f.write_all(&4u16.to_le_bytes())?;
    f.write_all(&[0; 8])?;
    f.write_all(&65535u32.to_le_bytes())?;
    f.write_all(&1u32.to_le_bytes())?;
    let t0 = 1_700_000_000.0f64; // host time of the first packet
    let mut rec = |t: f64, frame: &[u8]| -> std::io::Result<()> {
        f.write_all(&(t.floor() as u32).to_le_bytes())?;
        f.write_all(&(((t - t.floor()) * 1e6).round() as u32).to_le_bytes())?;
        f.write_all(&(frame.len() as u32).to_le_bytes())?;
        f.write_all(&(frame.len() as u32).to_le_bytes())?;
        f.write_all(frame)
    };
    let step = 0.4; // degrees per block (10 Hz)
    let mut k = 0u32;
    let mut az0 = 340.0;
    let range = |b: usize, c: usize| 2.0 + ((b * 32 + c) % 97) as f64 * 0.37;
    for p in 0..40 {
        let gap = (10..14).contains(&p);
        let dual = p >= 30;
        let blocks: [EncodeBlock; 12] = std::array::from_fn(|b| {
            let col = if dual { b / 2 } else { b };
            let mut az = az0 + step * col as f64;
            if gap && col >= 6 {
                az += 60.0;
            }
            let mut blk = EncodeBlock::uniform(az.rem_euclid(360.0), 0.0, 0);
            for c in 0..32 {
                let mut d = range(col, c);
                if dual && b % 2 == 1 && c % 3 == 0 {
                    d *= 0.5; // a nearer strongest echo
                }
                blk.channels[c] = EncodeChannel {
                    distance_m: d,
                    reflectivity: (c * 7 + b) as u8,
                };
            }
            blk
        });
        let cols = if dual { 6.0 } else { 12.0 };
        let toh = 1_000_000 + k;
        let mode = if dual {
            ReturnMode::Dual
        } else {
            ReturnMode::Strongest
        };
        let pkt = encode_data_packet(&blocks, toh, mode, MODEL_VLP16)?;
        let t = t0 + k as f64 * 1e-6;
        rec(t, &udp_frame(DATA_PORT, &pkt)?)?;
        k += (cols * 110.592) as u32;
        az0 = (az0 + step * cols + if gap { 60.0 } else { 0.0 }).rem_euclid(360.0);
        if p % 10 == 0 {
            let rmc = Gprmc {
                utc: UtcDateTime::from_unix_seconds(t),
                valid: true,
                latitude_deg: 48.1,
                longitude_deg: 11.5,
                speed_knots: 1.0,
                course_deg: 90.0,
            };
            let pos = encode_position_packet(toh, PpsStatus::Locked, &rmc.to_sentence())?;
            rec(t + 1e-4, &udp_frame(POSITION_PORT, &pos)?)?;
        }
    }
    Ok(())
}

fn dump(path: &str) -> Result<(), Box<dyn std::error::Error>> {
    let file = std::fs::File::open(path)?;
    let out = std::io::stdout();
    let mut w = std::io::BufWriter::new(out.lock());
    writeln!(
        w,
        "pkt,toh_us,x,y,z,intensity,time,ring,return_type,azimuth"
    )?;
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut pts = Vec::new();
    let mut i = 0;
    for d in PcapReader::new(std::io::BufReader::new(file))?.velodyne_only() {
        let d = d?;
        if !d.is_data_packet() {
            continue;
        }
        pts.clear();
        dec.reset(); // every packet on its own, as the reference decodes
        let info = dec.decode(&d.payload, 0.0, &mut pts)?;
        for p in &pts {
            writeln!(
                w,
                "{i},{},{},{},{},{},{:.9},{},{},{}",
                info.toh_us,
                p.x,
                p.y,
                p.z,
                p.intensity,
                p.time - info.toh_us as f64 * 1e-6,
                p.ring,
                p.return_type.code(),
                p.azimuth
            )?;
        }
        i += 1;
    }
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match (args.first().map(String::as_str), args.get(1)) {
        (Some("dump"), Some(p)) => dump(p),
        (Some("synth"), Some(p)) => synth(p),
        _ => Err("usage: velodyne_tool dump FILE.pcap | synth OUT.pcap".into()),
    }
}
