//! Top-down pictures of a scenario (`lidarnav scenario show --png`).
use crate::error::{Result, SimError};
use crate::scenario::{Scenario, Shape};
use crate::world::mover_xy;
use lidarnav_topview::{Canvas, Color};

/// Colour of an object by how high it reaches (low = light, tall = dark); overhangs in green.
fn shade(top: f64) -> Color {
    let t = (top / 2.0).clamp(0.0, 1.0);
    let v = (200.0 - 150.0 * t) as u8;
    Color::rgb(v, v, v.saturating_add(20))
}

/// A PNG of the scenario seen from above: terrain features, objects (overhangs see-through),
/// movers' paths, base station, mission start and waypoints.
pub fn render_png(sc: &Scenario, px_per_m: f64) -> Result<Vec<u8>> {
    let pad = 1.0;
    let min = [sc.area.min[0] - pad, sc.area.min[1] - pad];
    let max = [sc.area.max[0] + pad, sc.area.max[1] + pad];
    let err = |e: lidarnav_topview::TopviewError| SimError::Output(format!("picture: {e}"));
    let mut c = Canvas::new(min, max, px_per_m).map_err(err)?;
    c.title(&format!("{} — {} objects", sc.name, sc.objects.len()));
    c.rect(sc.area.min, sc.area.max, Color::rgb(236, 232, 220));
    c.grid(if (max[0] - min[0]) > 40.0 { 5.0 } else { 1.0 });
    for b in &sc.terrain.bumps {
        let col = if b.height > 0.0 {
            Color::BROWN
        } else {
            Color::BLUE
        };
        c.ring(b.center, b.radius, col.with_alpha(160), 1.5);
    }
    for k in &sc.terrain.kerbs {
        c.line(
            k.from,
            k.to,
            Color::rgb(120, 110, 100),
            (k.width * c.scale()) as f32,
        );
    }
    for o in &sc.objects {
        match &o.shape {
            Shape::Box {
                center,
                size,
                yaw_deg,
                bottom,
            } => c.oriented_box(
                *center,
                [size[0], size[1]],
                yaw_deg.to_radians(),
                shade(bottom + size[2]),
                Some(Color::BLACK),
            ),
            Shape::Cylinder {
                center,
                radius,
                height,
                bottom,
            } => {
                c.circle(*center, *radius, shade(bottom + height));
                c.ring(*center, *radius, Color::BLACK, 1.0);
            }
            Shape::Sphere {
                center,
                radius,
                bottom,
            } => {
                c.circle(*center, *radius, shade(bottom + 2.0 * radius));
                c.ring(*center, *radius, Color::BLACK, 1.0);
            }
            Shape::Table {
                center,
                size,
                yaw_deg,
                ..
            } => c.oriented_box(
                *center,
                *size,
                yaw_deg.to_radians(),
                Color::GREEN.with_alpha(70),
                Some(Color::GREEN),
            ),
            Shape::Tree {
                center,
                trunk_radius,
                canopy_radius,
                ..
            } => {
                c.circle(*center, *canopy_radius, Color::GREEN.with_alpha(60));
                c.ring(*center, *canopy_radius, Color::GREEN, 1.0);
                c.circle(*center, *trunk_radius, Color::BROWN);
            }
        }
    }
    for m in &sc.movers {
        c.polyline(&m.path, Color::PURPLE.with_alpha(150), 1.5);
        let (x, y) = mover_xy(m, 0.0);
        c.circle([x, y], m.radius, Color::PURPLE);
    }
    let b = sc.base_station_enu;
    c.circle([b[0], b[1]], 0.25, Color::ORANGE);
    c.text([b[0] + 0.3, b[1]], "base", Color::ORANGE);
    let mut route = vec![[sc.mission.start[0], sc.mission.start[1]]];
    route.extend_from_slice(&sc.mission.waypoints);
    c.polyline(&route, Color::RED.with_alpha(180), 1.5);
    for (i, w) in sc.mission.waypoints.iter().enumerate() {
        c.waypoint(*w, &format!("{}", i + 1), Color::RED);
    }
    c.arrow(route[0], sc.mission.start[2].to_radians(), 1.0, Color::BLUE);
    c.legend(&[
        ("object (darker = taller)", Color::rgb(120, 120, 140)),
        ("overhang (table, canopy)", Color::GREEN),
        ("moving person", Color::PURPLE),
        ("mission", Color::RED),
        ("start", Color::BLUE),
        ("RTK base", Color::ORANGE),
    ]);
    c.encode_png().map_err(err)
}
