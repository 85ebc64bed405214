//! An operator in the loop: pause holds the rover, stop stops it in the very control cycle the
//! order arrives, resume drives on, and a new mission after the first one is done is driven
//! too (the run stays alive for it).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use std::cell::RefCell;
use std::rc::Rc;

use lidarnav_autonomy::{AgentState, DriveCommand, Mission};
use lidarnav_experiment::{
    agent_config_for, run_agent_with, Control, Operator, OperatorHold, RunOptions,
};
use lidarnav_sim::Scenario;

const SCENE: &str = r#"
name = "open"
description = "nothing in the way"
[area]
min = [-1.0, -3.0]
max = [9.0, 3.0]
[mission]
start = [0.5, 0.0, 0.0]
waypoints = [[7.0, 0.0]]
speed_mps = 1.0
"#;

/// One tick: t, true x, true y, command, hold, orders applied.
type Entry = (
    f64,
    f64,
    f64,
    DriveCommand,
    Option<OperatorHold>,
    Vec<Control>,
);

#[derive(Default)]
struct Script {
    /// 0 wait to drive → pause; 1 paused → resume; 2 wait to drive → stop; 3 stopped → resume;
    /// 4 wait for done → new mission; 5 wait for done → end.
    phase: u8,
    since: f64,
    driving: bool,
    done: bool,
}

struct Op(Rc<RefCell<Script>>);

impl Operator for Op {
    fn poll(&mut self, t: f64) -> Vec<Control> {
        let mut s = self.0.borrow_mut();
        let (phase, out) = match s.phase {
            0 | 2 if s.driving && t > s.since + 1.0 => (
                s.phase + 1,
                if s.phase == 0 {
                    Control::Pause
                } else {
                    Control::Stop
                },
            ),
            1 | 3 if t > s.since + 1.5 => (s.phase + 1, Control::Resume),
            4 if s.done => (
                5,
                Control::SetMission(Mission::new(vec![[2.0, 0.5]], 0.35).unwrap()),
            ),
            _ => return vec![],
        };
        s.phase = phase;
        s.since = t;
        s.done = false;
        vec![out]
    }
    fn keep_alive(&self) -> bool {
        self.0.borrow().phase < 5
    }
}

#[test]
fn pause_stop_resume_and_a_new_mission() {
    let sc = Scenario::from_toml(SCENE, "operator.rs").unwrap();
    let script = Rc::new(RefCell::new(Script::default()));
    let mut op = Op(script.clone());
    // (t, true x, true y, command, hold, applied)
    let mut log: Vec<Entry> = vec![];
    let r = run_agent_with(
        &sc,
        lidarnav_autonomy::Agent::new(
            agent_config_for(&sc),
            Mission::new(sc.mission.waypoints.clone(), 0.35).unwrap(),
        )
        .unwrap(),
        &RunOptions {
            seed: 2,
            max_time_s: 60.0,
        },
        &mut |_| Ok(()),
        &mut |v| {
            let mut s = script.borrow_mut();
            s.driving = v.command.speed_mps > 0.2;
            s.done |= *v.agent.state() == AgentState::Done;
            let p = v.true_pose.translation;
            log.push((v.t, p.x, p.y, v.command, v.hold, v.applied.to_vec()));
            Ok(())
        },
        &mut |_, _| {},
        Some(&mut op),
    )
    .unwrap();
    let m = &r.metrics;
    assert_eq!(
        script.borrow().phase,
        5,
        "the script did not finish: {:?}",
        m.events
    );
    let at = |pred: &dyn Fn(&Control) -> bool| {
        log.iter()
            .position(|e| e.5.iter().any(pred))
            .expect("order never applied")
    };
    for (hold, order) in [
        (OperatorHold::Paused, Control::Pause),
        (OperatorHold::Stopped, Control::Stop),
    ] {
        let i = at(&|c| *c == order);
        let (t0, ..) = log[i];
        // the rover was driving the cycle before; the order's own cycle commands STOP
        assert!(log[i - 1].3.speed_mps > 0.2, "{order:?} while not driving");
        assert_eq!(
            log[i].3,
            DriveCommand::STOP,
            "{order:?} not applied in its cycle"
        );
        assert_eq!(log[i].4, Some(hold));
        // held until the resume, and standing still once it has braked
        let end = i + log[i..].iter().position(|e| e.4.is_none()).unwrap();
        assert!(log[i..end].iter().all(|e| e.3 == DriveCommand::STOP));
        assert!(log[end - 1].0 - t0 > 1.4);
        let settled: Vec<_> = log[i..end].iter().filter(|e| e.0 > t0 + 0.7).collect();
        let (x0, y0) = (settled[0].1, settled[0].2);
        for e in &settled {
            assert!(
                (e.1 - x0).hypot(e.2 - y0) < 0.01,
                "moved while {hold:?}: {e:?}"
            );
        }
        // and driving again after the resume
        assert!(
            log[end..].iter().take(200).any(|e| e.3.speed_mps > 0.2),
            "no drive after resume"
        );
    }
    // the new mission was driven: the rover came back from the first waypoint (7, 0) and ends
    // beside the new one (the plan ends within 0.35 m of it, the follower counts it reached
    // near the plan's end, measured on the rear axle; then it brakes)
    let last = log.last().unwrap();
    assert!(
        log.iter().any(|e| e.1 > 6.3),
        "never near the first waypoint"
    );
    assert!(
        (last.1 - 2.0).hypot(last.2 - 0.5) < 1.0,
        "ended at ({}, {})",
        last.1,
        last.2
    );
    assert_eq!(m.final_state, AgentState::Done);
    assert_eq!((m.waypoints_reached, m.waypoints_total), (2, 2));
    assert_eq!(m.collisions, 0);
}
