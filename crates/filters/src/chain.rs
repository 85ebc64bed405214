//! The filter chain: crop → voxel → outliers → ground (order configurable), serde-configured
//! from the `[filters]` table of the rover TOML, reusable per LiDAR revolution.
//!
//! ```toml
//! [filters]
//! order = ["crop", "voxel", "outliers", "ground"]   # optional, this is the default
//! crop = { min_range = 0.5, max_range = 40.0 }
//! voxel = { leaf = 0.05 }
//! outliers = { k = 50, std_mul = 0.55 }
//! ground = { method = "local" }
//! ```
//! A stage runs iff its table is present. The chain owns every stage's buffers, so a call per
//! revolution allocates nothing once the buffers have grown to the largest revolution.
use crate::crop::CropParams;
use crate::error::{invalid, FilterError};
use crate::ground::{GroundParams, GroundSegmenter, GroundStats};
use crate::sor::{OutlierRemoval, SorParams};
use crate::voxel::{VoxelGrid, VoxelParams};
use lidarnav_core::{CloudPoint, PointCloud};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// A stage of the chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Crop,
    Voxel,
    Outliers,
    Ground,
}

impl Stage {
    /// The stage's TOML name.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Crop => "crop",
            Stage::Voxel => "voxel",
            Stage::Outliers => "outliers",
            Stage::Ground => "ground",
        }
    }
}

/// The `[filters]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainConfig {
    #[serde(default = "default_order")]
    pub order: Vec<Stage>,
    #[serde(default)]
    pub crop: Option<CropParams>,
    #[serde(default)]
    pub voxel: Option<VoxelParams>,
    #[serde(default)]
    pub outliers: Option<SorParams>,
    #[serde(default)]
    pub ground: Option<GroundParams>,
}

fn default_order() -> Vec<Stage> {
    vec![Stage::Crop, Stage::Voxel, Stage::Outliers, Stage::Ground]
}

impl Default for ChainConfig {
    /// The rover's defaults: crop 0.5–40 m, 5 cm voxels, k = 50 / 0.55 outlier removal, local
    /// ground model.
    fn default() -> Self {
        ChainConfig {
            order: default_order(),
            crop: Some(CropParams {
                min_range: 0.5,
                max_range: 40.0,
                ..Default::default()
            }),
            voxel: Some(VoxelParams::cubic(0.05)),
            outliers: Some(SorParams::new(50, 0.55)),
            ground: Some(GroundParams::default()),
        }
    }
}

/// Counts and time of one stage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageStats {
    pub stage: Stage,
    pub input: usize,
    pub output: usize,
    pub micros: u64,
}

/// What a chain run did, stage by stage.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ChainStats {
    pub input: usize,
    pub stages: Vec<StageStats>,
    /// Points kept (non-ground).
    pub output: usize,
    /// Points taken out as ground.
    pub ground: usize,
    pub ground_stats: Option<GroundStats>,
}

/// The chain's result buffers (reuse one across calls).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ChainOutput {
    /// The kept (obstacle) points.
    pub points: PointCloud,
    /// The points taken out as ground (empty without a ground stage).
    pub ground: PointCloud,
}

/// A configured chain with its buffers.
#[derive(Debug, Clone)]
pub struct FilterChain {
    config: ChainConfig,
    crop: Option<CropParams>,
    voxel: Option<VoxelGrid>,
    sor: Option<OutlierRemoval>,
    ground: Option<GroundSegmenter>,
    buf: Vec<CloudPoint>,
    pos: Vec<[f32; 3]>,
    idx: Vec<u32>,
    labels: Vec<bool>,
}

impl FilterChain {
    /// Checks the configuration and builds every stage.
    pub fn new(config: ChainConfig) -> Result<Self, FilterError> {
        let mut seen = Vec::new();
        for s in &config.order {
            if seen.contains(s) {
                return Err(invalid(
                    "filter chain",
                    "order",
                    s.name(),
                    "stage listed twice",
                ));
            }
            seen.push(*s);
        }
        let present = [
            (Stage::Crop, config.crop.is_some()),
            (Stage::Voxel, config.voxel.is_some()),
            (Stage::Outliers, config.outliers.is_some()),
            (Stage::Ground, config.ground.is_some()),
        ];
        for (s, p) in present {
            if p && !seen.contains(&s) {
                return Err(invalid(
                    "filter chain",
                    "order",
                    s.name(),
                    "stage configured but missing from `order`",
                ));
            }
        }
        if let Some(c) = &config.crop {
            c.validate()?;
        }
        Ok(FilterChain {
            crop: config.crop,
            voxel: config.voxel.map(VoxelGrid::new).transpose()?,
            sor: config.outliers.map(OutlierRemoval::new).transpose()?,
            ground: config
                .ground
                .clone()
                .map(GroundSegmenter::new)
                .transpose()?,
            config,
            buf: Vec::new(),
            pos: Vec::new(),
            idx: Vec::new(),
            labels: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ChainConfig {
        &self.config
    }

    /// Runs the chain on `input`, writing into `out` (its buffers are reused).
    pub fn run(
        &mut self,
        input: &PointCloud,
        out: &mut ChainOutput,
    ) -> Result<ChainStats, FilterError> {
        let stats = self.run_points(
            &input.points,
            &mut out.points.points,
            &mut out.ground.points,
        )?;
        for c in [&mut out.points, &mut out.ground] {
            c.has_intensity = input.has_intensity;
            c.has_ring = input.has_ring;
            c.has_time = input.has_time;
            c.has_return_type = input.has_return_type;
        }
        Ok(stats)
    }

    /// Runs the chain on a slice of points: kept points into `kept`, ground into `ground`.
    pub fn run_points(
        &mut self,
        input: &[CloudPoint],
        kept: &mut Vec<CloudPoint>,
        ground: &mut Vec<CloudPoint>,
    ) -> Result<ChainStats, FilterError> {
        let mut stats = ChainStats {
            input: input.len(),
            ..Default::default()
        };
        ground.clear();
        kept.clear();
        kept.extend_from_slice(input);
        // `kept` holds the current points between stages; `self.buf` is the scratch side.
        for &stage in &self.config.order {
            let t0 = Instant::now();
            let n_in = kept.len();
            match stage {
                Stage::Crop => {
                    if let Some(c) = &self.crop {
                        kept.retain(|p| c.keeps(p.pos()));
                    } else {
                        continue;
                    }
                }
                Stage::Voxel => {
                    let Some(v) = self.voxel.as_mut() else {
                        continue;
                    };
                    v.filter_points(kept, &mut self.buf);
                    std::mem::swap(kept, &mut self.buf);
                }
                Stage::Outliers => {
                    let Some(s) = self.sor.as_mut() else { continue };
                    self.pos.clear();
                    self.pos.extend(kept.iter().map(|p| p.pos()));
                    if self.pos.len() > s.params().k {
                        s.filter_indices(&self.pos, &mut self.idx)?;
                        self.buf.clear();
                        self.buf.extend(self.idx.iter().map(|&i| kept[i as usize]));
                        std::mem::swap(kept, &mut self.buf);
                    }
                }
                Stage::Ground => {
                    let Some(g) = self.ground.as_mut() else {
                        continue;
                    };
                    self.pos.clear();
                    self.pos.extend(kept.iter().map(|p| p.pos()));
                    stats.ground_stats = Some(g.segment(&self.pos, &mut self.labels)?);
                    self.buf.clear();
                    for (p, &is_g) in kept.iter().zip(&self.labels) {
                        if is_g {
                            ground.push(*p);
                        } else {
                            self.buf.push(*p);
                        }
                    }
                    std::mem::swap(kept, &mut self.buf);
                }
            }
            stats.stages.push(StageStats {
                stage,
                input: n_in,
                output: kept.len(),
                micros: t0.elapsed().as_micros() as u64,
            });
        }
        stats.output = kept.len();
        stats.ground = ground.len();
        Ok(stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rover_toml_table_parses_with_defaults_and_order() {
        let t: toml::Table = toml::from_str(
            r#"
            [filters]
            order = ["voxel", "crop", "ground"]
            crop = { min_range = 0.5, max_range = 40.0 }
            voxel = { leaf = 0.05 }
            ground = { method = "ransac", ransac = { distance = 0.3, max_angle = 0.1 } }
            "#,
        )
        .unwrap();
        let cfg: ChainConfig = t["filters"].clone().try_into().unwrap();
        assert_eq!(cfg.order, vec![Stage::Voxel, Stage::Crop, Stage::Ground]);
        assert_eq!(cfg.voxel.unwrap().leaf, [0.05; 3]);
        let g = cfg.ground.clone().unwrap();
        assert_eq!(g.method, crate::ground::GroundMethod::Ransac);
        assert_eq!(g.ransac.max_iterations, 50);
        assert!(FilterChain::new(cfg).is_ok());
    }

    #[test]
    fn configured_stage_missing_from_order_is_an_error() {
        let cfg = ChainConfig {
            order: vec![Stage::Crop],
            ..ChainConfig::default()
        };
        assert!(FilterChain::new(cfg).is_err());
        let dup = ChainConfig {
            order: vec![
                Stage::Crop,
                Stage::Crop,
                Stage::Voxel,
                Stage::Outliers,
                Stage::Ground,
            ],
            ..ChainConfig::default()
        };
        assert!(FilterChain::new(dup).is_err());
        let bad: Result<ChainConfig, _> = toml::from_str("voxel = { leaf = 0.05, size = 3 }");
        assert!(bad.is_err());
    }
}
