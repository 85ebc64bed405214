//! The survey pipeline of `lidarnav run`: one function that takes raw messages in processing
//! order, live or replayed, so a replay of the run's own recording reproduces its map and
//! cloud byte for byte.
use anyhow::Context;
use lidarnav_autonomy::{Agent, AgentConfig, Mission};
use lidarnav_cloudio::{create_writer, CloudWriter, Fields, WriteOptions};
use lidarnav_live::{RawMessage, Recorder, Stream};
use std::path::{Path, PathBuf};

/// Counts of what the pipeline processed.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct PipelineCounts {
    pub lidar_packets: u64,
    pub position_packets: u64,
    pub imu_reads: u64,
    pub gnss_reads: u64,
    pub other: u64,
    pub cloud_points: u64,
    /// Host time of the last message that brought cloud points, s.
    pub last_cloud_s: Option<f64>,
    /// CPU time of the pipeline thread per stage, s: decode + clock sync + georeferencing
    /// (the agent's `on_*` calls), mapping (`ingest`: pose, filters, octree, collision grids,
    /// revalidation), writing the cloud, handing messages to the recorder.
    pub stage_cpu_s: StageTimes,
    /// Host time of the first and last message, s.
    pub first_s: Option<f64>,
    pub last_s: Option<f64>,
}

/// CPU time of the calling thread, s (0 where the clock is not available).
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc == 0 {
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    } else {
        0.0
    }
}

/// CPU time per stage, s.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct StageTimes {
    pub decode_sync_georef: f64,
    pub map: f64,
    pub cloud: f64,
    pub record: f64,
}

/// Agent + cloud writer (+ the recording, live).
pub struct Pipeline {
    pub agent: Agent,
    /// `None`: `[record] cloud = false`.
    cloud: Option<Box<dyn CloudWriter>>,
    cloud_path: PathBuf,
    pub counts: PipelineCounts,
    recorder: Option<Recorder>,
    /// The georeferenced points of the last message processed (for the live views).
    fresh: Vec<lidarnav_core::CloudPoint>,
}

impl Pipeline {
    /// `cloud`: write `cloud.las` in `out`.
    pub fn new(
        cfg: AgentConfig,
        out: &Path,
        recorder: Option<Recorder>,
        cloud: bool,
    ) -> anyhow::Result<Self> {
        // a survey drives no mission; the agent needs one to exist
        let mission = Mission::new(vec![[0.0, 0.0]], 1.0)?;
        let agent = Agent::new(cfg, mission).context("setting up the mapping pipeline")?;
        let cloud_path = out.join("cloud.las");
        let wopts = WriteOptions {
            fields: Fields::ALL,
            ..Default::default()
        };
        let cloud = match cloud {
            true => Some(
                create_writer(&cloud_path, &wopts)
                    .with_context(|| format!("creating {}", cloud_path.display()))?,
            ),
            false => None,
        };
        Ok(Pipeline {
            agent,
            cloud,
            cloud_path,
            counts: PipelineCounts::default(),
            recorder,
            fresh: Vec::new(),
        })
    }

    /// One message, in processing order: recorded first (live), then mapped.
    pub fn process(&mut self, m: &RawMessage) -> anyhow::Result<()> {
        self.fresh.clear();
        let w0 = thread_cpu_s();
        if let Some(r) = &self.recorder {
            r.record(&m.stream, m.log_time, &m.data);
        }
        let w1 = thread_cpu_s();
        self.counts.stage_cpu_s.record += w1 - w0;
        let t = m.log_time;
        let c = &mut self.counts;
        c.first_s.get_or_insert(t.as_secs_f64());
        c.last_s = Some(t.as_secs_f64());
        match m.stream {
            Stream::VlpData => {
                c.lidar_packets += 1;
                self.agent.on_lidar_packet(t, &m.data);
            }
            Stream::Mip => {
                c.imu_reads += 1;
                self.agent.on_imu_bytes(t, &m.data);
            }
            Stream::Sbp => {
                c.gnss_reads += 1;
                self.agent.on_gnss_bytes(t, &m.data);
            }
            Stream::VlpPosition => {
                // recorded; the hour of the LiDAR's stamps comes from the host clock
                c.position_packets += 1;
                return Ok(());
            }
            _ => {
                c.other += 1;
                return Ok(());
            }
        }
        let w2 = thread_cpu_s();
        self.agent.ingest(t);
        let w3 = thread_cpu_s();
        let st = &mut self.counts.stage_cpu_s;
        st.decode_sync_georef += w2 - w1;
        st.map += w3 - w2;
        let pts = self.agent.take_points();
        if !pts.is_empty() {
            self.counts.cloud_points += pts.len() as u64;
            self.counts.last_cloud_s = Some(t.as_secs_f64());
            if let Some(c) = self.cloud.as_mut() {
                c.write_points(&pts)
                    .with_context(|| format!("writing {}", self.cloud_path.display()))?;
            }
            self.counts.stage_cpu_s.cloud += thread_cpu_s() - w3;
            self.fresh = pts;
        }
        Ok(())
    }

    /// The georeferenced points the last message brought (map frame).
    pub fn fresh_points(&self) -> &[lidarnav_core::CloudPoint] {
        &self.fresh
    }

    pub fn recorder(&self) -> Option<&Recorder> {
        self.recorder.as_ref()
    }

    /// Takes the recorder out (to finish it).
    pub fn take_recorder(&mut self) -> Option<Recorder> {
        self.recorder.take()
    }

    /// Finishes the cloud and writes the map; returns (cloud points, map leaves).
    pub fn finish(&mut self, out: &Path) -> anyhow::Result<(u64, usize)> {
        let n = match self.cloud.as_mut() {
            Some(c) => c
                .finish()
                .with_context(|| format!("finishing {}", self.cloud_path.display()))?,
            None => self.counts.cloud_points,
        };
        let p = out.join("map.bt");
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))?,
        );
        let mut tree = self.agent.tree().clone();
        tree.write_bt(&mut f)
            .with_context(|| format!("writing {}", p.display()))?;
        use std::io::Write;
        f.flush()
            .with_context(|| format!("writing {}", p.display()))?;
        Ok((n, self.agent.tree().num_leaf_nodes()))
    }
}
