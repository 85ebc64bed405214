#![no_main]
//! Any payload: data-packet decoding (both model settings), position packets, NMEA and the
//! revolution assembler never panic, and an error adds no point.
use libfuzzer_sys::fuzz_target;
use lidarnav_velodyne::*;

fuzz_target!(|data: &[u8]| {
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut out = Vec::new();
    if dec.decode(data, 0.0, &mut out).is_err() {
        assert!(out.is_empty());
        let mut none = Vec::new();
        assert!(dec.no_returns(data, 1, &mut none).is_err() && none.is_empty());
    }
    // the same bytes padded to a data packet with valid factory bytes, to reach the point loop
    let mut pkt = [0u8; DATA_PACKET_SIZE];
    let n = data.len().min(DATA_PACKET_SIZE);
    pkt[..n].copy_from_slice(&data[..n]);
    for b in 0..12 {
        pkt[b * 100] = 0xFF;
        pkt[b * 100 + 1] = 0xEE;
    }
    pkt[1205] = MODEL_VLP16;
    let mut lax = Decoder::new(DecoderConfig {
        allow_model_mismatch: true,
        ..Default::default()
    });
    let before = out.len();
    if let Ok(info) = lax.decode(&pkt, 1.7e9, &mut out) {
        assert_eq!(out.len() - before, info.points);
        // the firings without an echo are the ones the decoder counted
        let mut none = Vec::new();
        assert_eq!(lax.no_returns(&pkt, 1, &mut none).ok(), Some(info.no_return));
        for r in &none {
            let n = r.dir.iter().map(|v| v * v).sum::<f32>();
            assert!((n - 1.0).abs() < 1e-3);
        }
        for p in &out[before..] {
            assert!(p.x.is_finite() && p.y.is_finite() && p.z.is_finite());
            assert!((0.0..360.0).contains(&p.azimuth));
        }
    }
    let mut asm = RevolutionAssembler::new(Decoder::new(DecoderConfig::default()), 90.0);
    let _ = asm.push(&pkt, 0.0);
    let _ = asm.push(data, 0.0);
    let _ = asm.finish();
    if let Ok(p) = decode_position_packet(data) {
        let _ = p.gprmc();
        let mut r = TimeResolver::new();
        r.observe_position(&p, None);
        let _ = r.hour_start(p.toh_us, None);
    }
    if let Ok(s) = std::str::from_utf8(data) {
        if let Ok(rmc) = Gprmc::parse(s) {
            let _ = rmc.to_sentence();
        }
    }
});
