//! The dissertation's four-panel run figure: trajectory against path, tracking error
//! D(t), accumulated error J1(t), and speed over time, with the path's segment boundaries
//! marked (circles on the path; dashed lines at the instants the robot passes them).
//! The scored curves, D(t) and J1(t), end at the goal instant (the arrival that ends J2),
//! so J1(t) ends at the run's J1; the trajectory and the speed run on while the robot
//! coasts to a stop, and the speed panel's title gives the goal instant.

use crate::plot::{trajectory, Figure, Panel, Series};
use common::path::Path;
use common::plant_core::TrajectoryRow;

/// Instants the robot's closest path point first passes each segment boundary.
pub fn boundary_times(path: &Path, rows: &[TrajectoryRow]) -> Vec<f64> {
    path.segment_boundaries()
        .into_iter()
        .filter(|d| *d > 1e-9 && *d < path.length() - 1e-9)
        .filter_map(|d| rows.iter().find(|r| r.progress >= d).map(|r| r.t))
        .collect()
}

/// Accumulated error `J1(t)` by the trapezoid rule over the logged rows.
pub fn accumulated(rows: &[TrajectoryRow]) -> Vec<[f64; 2]> {
    let mut acc = 0.0;
    let mut out = Vec::with_capacity(rows.len());
    for (i, r) in rows.iter().enumerate() {
        if i > 0 {
            let p = &rows[i - 1];
            acc += 0.5 * (p.dist + r.dist) * (r.t - p.t);
        }
        out.push([r.t, acc]);
    }
    out
}

/// The rows up to the goal instant `goal_t` (all of them without one): what J1 and J2
/// score.
pub fn scored(rows: &[TrajectoryRow], goal_t: Option<f64>) -> &[TrajectoryRow] {
    match goal_t {
        Some(g) => &rows[..rows.partition_point(|r| r.t <= g + 1e-9)],
        None => rows,
    }
}

/// The figure of one run; `goal_t`: when it reached the goal (`None`: it did not).
pub fn four_panel(title: &str, path: &Path, rows: &[TrajectoryRow], goal_t: Option<f64>) -> String {
    let all = rows;
    let rows = scored(all, goal_t);
    let to_goal = goal_t.map_or(" (goal not reached)".to_string(), |g| {
        format!(" to the goal, t = {g:.2} s")
    });
    let vlines = boundary_times(path, rows);
    let a = trajectory::panel(
        path,
        "robot",
        all.iter().map(|r| [r.pose.x, r.pose.y]).collect(),
    );
    let mut b = Panel::new(&format!("Tracking error D(t){to_goal}"), "t (s)", "D (m)");
    b.y_from_zero = true;
    b.vlines = vlines.clone();
    b.series.push(Series::new(
        "",
        "#c0392b",
        rows.iter().map(|r| [r.t, r.dist]).collect(),
    ));
    let mut c = Panel::new(
        &format!("Accumulated error J1(t){to_goal}"),
        "t (s)",
        "J1 (m s)",
    );
    c.y_from_zero = true;
    c.vlines = vlines.clone();
    c.series.push(Series::new("", "#8e44ad", accumulated(rows)));
    let speed = goal_t.map_or("Speed".to_string(), |g| {
        format!("Speed (goal at {g:.2} s; then coasting to a stop)")
    });
    let mut d = Panel::new(&speed, "t (s)", "v (m/s)");
    d.y_from_zero = true;
    d.vlines = vlines;
    d.series.push(Series::new(
        "commanded",
        "#e67e22",
        all.iter().map(|r| [r.t, r.cmd.v]).collect(),
    ));
    d.series.push(Series::new(
        "actual",
        "#27ae60",
        all.iter().map(|r| [r.t, r.vel.v]).collect(),
    ));
    Figure::new(title, vec![a, b, c, d], 2).to_svg()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proto::geom::{Command, Pose};

    fn row(t: f64) -> TrajectoryRow {
        TrajectoryRow {
            t,
            pose: Pose::new(t, 0.1, 0.0),
            vel: Command::new(0.1, 0.0),
            cmd: Command::new(0.1, 0.0),
            rtt: f64::NAN,
            dist: 0.1,
            progress: t,
        }
    }

    #[test]
    fn the_scored_curves_end_at_the_goal() {
        // 0.1 m off the path for 10 s; the goal at 5 s: J1(t) ends at 0.5 m s.
        let rows: Vec<TrajectoryRow> = (0..=100).map(|k| row(0.1 * k as f64)).collect();
        let s = scored(&rows, Some(5.0));
        assert_eq!(s.len(), 51);
        let j1 = accumulated(s).last().unwrap()[1];
        assert!((j1 - 0.5).abs() < 1e-9, "{j1}");
        assert_eq!(scored(&rows, None).len(), rows.len());
        let path = Path::straight(10.0).unwrap();
        let svg = four_panel("t", &path, &rows, Some(5.0));
        assert!(svg.contains("J1(t) to the goal, t = 5.00 s"), "{svg}");
        assert!(svg.contains("goal at 5.00 s"));
    }

    #[test]
    fn the_trajectory_panel_has_equal_axes() {
        let path = Path::builtin("halfcircle").unwrap();
        let svg = four_panel("t", &path, &[row(0.0)], None);
        let (w, h) = crate::svg::tests::polyline_extent(&svg, 0);
        assert!((w / h / 2.0 - 1.0).abs() < 0.005, "{w} x {h}");
    }
}
