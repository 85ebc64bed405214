//! `lidarnav map-info`: resolution, node counts, bounding box and memory of a `.bt`/`.ot`.
use crate::ui::Ctx;
use anyhow::Context;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// OctoMap file (.bt or .ot; the format is taken from the first line).
    pub file: PathBuf,
}

#[derive(serde::Serialize)]
struct Summary {
    file: String,
    format: &'static str,
    res: f64,
    tree_size: usize,
    leaf_nodes: usize,
    inner_nodes: usize,
    occupied_leaves: usize,
    free_leaves: usize,
    leaf_depth_min: Option<u8>,
    leaf_depth_max: Option<u8>,
    metric_min: Option<[f64; 3]>,
    metric_max: Option<[f64; 3]>,
    memory_bytes: usize,
    octomap_memory_bytes: usize,
}

/// Reads a `.bt` or `.ot` file, choosing by its first line.
pub fn read_tree(path: &Path) -> anyhow::Result<(lidarnav_octree::OcTree, &'static str)> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    if bytes.starts_with(b"# Octomap OcTree file") {
        let t = lidarnav_octree::OcTree::parse_ot(&bytes, Default::default())
            .with_context(|| format!("parsing {} as .ot", path.display()))?;
        Ok((t, "ot"))
    } else {
        let t = lidarnav_octree::OcTree::parse_bt(&bytes, Default::default())
            .with_context(|| format!("parsing {} as .bt", path.display()))?;
        Ok((t, "bt"))
    }
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let (tree, format) = read_tree(&args.file)?;
    let st = tree.stats();
    let (mut dmin, mut dmax) = (None::<u8>, None::<u8>);
    for l in tree.leaves() {
        dmin = Some(dmin.map_or(l.depth, |d| d.min(l.depth)));
        dmax = Some(dmax.map_or(l.depth, |d| d.max(l.depth)));
    }
    let bounds = tree.metric_bounds();
    let s = Summary {
        file: args.file.display().to_string(),
        format,
        res: tree.resolution(),
        tree_size: st.nodes,
        leaf_nodes: st.leaves,
        inner_nodes: st.inner,
        occupied_leaves: st.occupied_leaves,
        free_leaves: st.free_leaves,
        leaf_depth_min: dmin,
        leaf_depth_max: dmax,
        metric_min: bounds.map(|b| b.0),
        metric_max: bounds.map(|b| b.1),
        memory_bytes: tree.memory_usage(),
        octomap_memory_bytes: tree.memory_usage_octomap(),
    };
    ctx.summary(&s, || {
        let bb = match (s.metric_min, s.metric_max) {
            (Some(a), Some(b)) => format!(
                "[{:.3}, {:.3}, {:.3}] .. [{:.3}, {:.3}, {:.3}] m",
                a[0], a[1], a[2], b[0], b[1], b[2]
            ),
            _ => "empty".to_string(),
        };
        format!(
            "{} ({}): resolution {} m\n\
             nodes {} ({} inner, {} leaves: {} occupied, {} free), leaf depth {:?}..{:?}\n\
             bounding box {}\n\
             memory {:.2} MB here, {:.2} MB in OctoMap",
            s.file,
            s.format,
            s.res,
            s.tree_size,
            s.inner_nodes,
            s.leaf_nodes,
            s.occupied_leaves,
            s.free_leaves,
            s.leaf_depth_min.unwrap_or(0),
            s.leaf_depth_max.unwrap_or(0),
            bb,
            s.memory_bytes as f64 / 1e6,
            s.octomap_memory_bytes as f64 / 1e6
        )
    });
    Ok(())
}
