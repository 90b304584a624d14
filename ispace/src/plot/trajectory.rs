//! The trajectory-against-path panel, on equal axes: the path (grey), the robot's
//! trajectory (blue), the segment boundaries (red circles), the start (green) and the goal
//! (black). `ispace sim`/`run`'s `trajectory.svg` is this panel alone; `lab fig` puts it
//! beside the run's error and speed panels.

use super::{Panel, Series};
use common::path::Path;

/// Points along the path the panel draws.
const PATH_POINTS: usize = 600;

/// The panel of `traj` (x, y) against `path`; `robot`: the trajectory's legend (what the
/// pose is: ground truth, odometry).
pub fn panel(path: &Path, robot: &str, traj: Vec<[f64; 2]>) -> Panel {
    let len = path.length();
    let path_pts: Vec<[f64; 2]> = (0..=PATH_POINTS)
        .map(|i| path.point(len * i as f64 / PATH_POINTS as f64))
        .collect();
    let mut p = Panel::new("Trajectory vs path", "x (m)", "y (m)");
    p.equal_aspect = true;
    p.series
        .push(Series::new("path", "#999", path_pts).width(5.0));
    p.series.push(Series::new(robot, "#1f5fd0", traj));
    p.series
        .push(Series::new("start", "#2a2", vec![path.point(0.0)]).dots());
    p.series
        .push(Series::new("goal", "#222", vec![path.end()]).dots());
    p.markers = path
        .segment_boundaries()
        .into_iter()
        .map(|d| path.point(d))
        .collect();
    p
}
