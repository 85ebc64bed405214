//! Streaming assembly of packets into revolutions.
//!
//! A revolution ends where the firing azimuth, measured from the cut angle, goes backwards by
//! more than [`RevolutionAssembler::BACKSTEP_DEG`]: at the cut angle for a full 360° field of
//! view, or at the start of the next sweep when the field of view is limited and the cut angle
//! lies in the gap. The cut is per point, so a packet that straddles the cut angle is split
//! between two revolutions.
use crate::packet::{Decoder, PacketError, PacketInfo, Point};
use std::collections::VecDeque;

/// One revolution's points, in firing order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Revolution {
    pub points: Vec<Point>,
    /// Packets that contributed points (a packet split by the cut counts in both).
    pub packets: usize,
    /// False for the first revolution of a stream (it started mid-sweep) and for the last one
    /// returned by [`RevolutionAssembler::finish`] (it may end mid-sweep).
    pub complete: bool,
}

/// Feeds data packets, yields complete revolutions.
#[derive(Clone, Debug)]
pub struct RevolutionAssembler {
    decoder: Decoder,
    cut_deg: f32,
    scratch: Vec<Point>,
    current: Revolution,
    /// Relative azimuth of the last point seen.
    last_rel: Option<f32>,
    started_at_cut: bool,
    ready: VecDeque<Revolution>,
}

impl RevolutionAssembler {
    /// Backward step of the relative azimuth that starts a new revolution, degrees.
    pub const BACKSTEP_DEG: f32 = 10.0;

    /// `cut_deg`: azimuth (degrees) where revolutions start; 0 cuts at the 359.99° → 0° wrap.
    pub fn new(decoder: Decoder, cut_deg: f64) -> Self {
        RevolutionAssembler {
            decoder,
            cut_deg: cut_deg.rem_euclid(360.0) as f32,
            scratch: Vec::with_capacity(768),
            current: Revolution::default(),
            last_rel: None,
            started_at_cut: false,
            ready: VecDeque::new(),
        }
    }

    pub fn decoder(&self) -> &Decoder {
        &self.decoder
    }

    /// Decodes one data packet and adds its points. Returns the oldest finished revolution, if
    /// any (call [`RevolutionAssembler::pop`] for further ones; a single packet finishes at most
    /// one unless its azimuths are corrupt). A bad packet is an error and adds nothing.
    pub fn push(
        &mut self,
        payload: &[u8],
        hour_start: f64,
    ) -> Result<(Option<Revolution>, PacketInfo), PacketError> {
        self.scratch.clear();
        let mut scratch = std::mem::take(&mut self.scratch);
        let res = self.decoder.decode(payload, hour_start, &mut scratch);
        let info = match res {
            Ok(i) => i,
            Err(e) => {
                self.scratch = scratch;
                return Err(e);
            }
        };
        let mut from = 0;
        for (i, p) in scratch.iter().enumerate() {
            let mut rel = p.azimuth - self.cut_deg;
            if rel < 0.0 {
                rel += 360.0;
            }
            if let Some(last) = self.last_rel {
                if rel + Self::BACKSTEP_DEG < last {
                    // the revolution ends before point i
                    if i > from {
                        self.current.points.extend_from_slice(&scratch[from..i]);
                        self.current.packets += 1;
                    }
                    self.close();
                    from = i;
                }
            }
            self.last_rel = Some(rel);
        }
        if from < scratch.len() {
            self.current.points.extend_from_slice(&scratch[from..]);
            self.current.packets += 1;
        }
        self.scratch = scratch;
        Ok((self.ready.pop_front(), info))
    }

    fn close(&mut self) {
        let cap = self.current.points.len().max(1024);
        let mut rev = std::mem::replace(
            &mut self.current,
            Revolution {
                points: Vec::with_capacity(cap),
                packets: 0,
                complete: false,
            },
        );
        rev.complete = self.started_at_cut;
        self.started_at_cut = true;
        if !rev.points.is_empty() {
            self.ready.push_back(rev);
        }
    }

    /// The next finished revolution not yet returned.
    pub fn pop(&mut self) -> Option<Revolution> {
        self.ready.pop_front()
    }

    /// Ends the stream: returns the points gathered since the last cut (marked incomplete), if
    /// any, after any finished revolutions still queued (call repeatedly until `None`).
    pub fn finish(&mut self) -> Option<Revolution> {
        if let Some(r) = self.ready.pop_front() {
            return Some(r);
        }
        if self.current.points.is_empty() {
            return None;
        }
        let mut rev = std::mem::take(&mut self.current);
        rev.complete = false;
        self.last_rel = None;
        self.started_at_cut = false;
        Some(rev)
    }
}
