//! Turn-back probe: at sim time T the operator sends the rover back to a point of its own
//! trail 2–4 m behind it (known free, as the ground station's browser test does); reports
//! whether it gets there. `cargo run -p lidarnav-experiment --example turnback -- SCENE T0 T1 STEP`
#![allow(clippy::unwrap_used, clippy::expect_used)]
use std::cell::RefCell;
use std::rc::Rc;

use lidarnav_autonomy::{Agent, Mission};
use lidarnav_experiment::{agent_config_for, run_agent_with, Control, Operator, RunOptions};

#[derive(Default)]
struct Shared {
    trail: Vec<(f64, f64, f64)>,
    sent: Option<(f64, [f64; 2])>,
    reached: Option<f64>,
}
struct Op(Rc<RefCell<Shared>>, f64);
impl Operator for Op {
    fn poll(&mut self, t: f64) -> Vec<Control> {
        let mut s = self.0.borrow_mut();
        if s.sent.is_some() || t < self.1 {
            return vec![];
        }
        let Some(&(_, x, y)) = s.trail.last() else {
            return vec![];
        };
        let p = s.trail.iter().rev().find(|p| {
            let d = ((p.1 - x).powi(2) + (p.2 - y).powi(2)).sqrt();
            (2.0..=4.0).contains(&d)
        });
        let Some(&(_, px, py)) = p else { return vec![] };
        s.sent = Some((t, [px, py]));
        vec![Control::SetMission(
            Mission::new(vec![[px, py]], 0.35).unwrap(),
        )]
    }
    fn keep_alive(&self) -> bool {
        true
    }
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let sc = lidarnav_sim::builtin::builtin(&a[1], 1).unwrap();
    let t0: f64 = a[2].parse().unwrap();
    let t1: f64 = a[3].parse().unwrap();
    let step: f64 = a[4].parse().unwrap();
    let mut t = t0;
    while t <= t1 {
        let sh = Rc::new(RefCell::new(Shared::default()));
        let mut op = Op(sh.clone(), t);
        let mission = Mission::new(sc.mission.waypoints.clone(), 0.35).unwrap();
        let r = run_agent_with(
            &sc,
            Agent::new(agent_config_for(&sc), mission).unwrap(),
            &RunOptions {
                seed: 1,
                max_time_s: t + 60.0,
            },
            &mut |_| Ok(()),
            &mut |v| {
                let mut s = sh.borrow_mut();
                let p = v.true_pose.translation;
                s.trail.push((v.t, p.x, p.y));
                if let (Some((_, w)), None) = (s.sent, s.reached) {
                    if ((p.x - w[0]).powi(2) + (p.y - w[1]).powi(2)).sqrt() < 0.5 {
                        s.reached = Some(v.t);
                    }
                }
                Ok(())
            },
            &mut |_, _| {},
            Some(&mut op),
        )
        .unwrap();
        let s = sh.borrow();
        let last = s.trail.last().copied().unwrap();
        println!(
            "T={t:.1} sent={:?} reached={:?} final=({:.2},{:.2}) state={:?} collisions={}",
            s.sent,
            s.reached.map(|r| r - s.sent.map(|x| x.0).unwrap_or(0.0)),
            last.1,
            last.2,
            r.agent.state(),
            r.metrics.collisions
        );
        if s.reached.is_none() {
            for e in r
                .metrics
                .events
                .iter()
                .rev()
                .take(25)
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
            {
                println!("   {:.2} {:?} {}", e.t, e.kind, e.detail);
            }
        }
        t += step;
    }
}
