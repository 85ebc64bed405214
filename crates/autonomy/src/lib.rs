//! Closed-loop autonomy: mission, replanning, path following, vehicle interface.
