//! `trajectory.svg`: the trajectory CSV read back, and plotted against the path.

use common::path::Path;

/// Points `(x, y)` of a trajectory CSV written by the plant (columns t,x,y,...).
pub fn read_trajectory(csv: &str) -> Vec<[f64; 2]> {
    csv.lines()
        .skip(1)
        .filter_map(|l| {
            let mut it = l.split(',').skip(1);
            let x = it.next()?.parse::<f64>().ok()?;
            let y = it.next()?.parse::<f64>().ok()?;
            (x.is_finite() && y.is_finite()).then_some([x, y])
        })
        .collect()
}

/// The trajectory against the path, one panel titled `title` ([`crate::plot::trajectory`]);
/// `robot`: what the trajectory's pose is (ground truth, odometry).
pub fn plot(path: &Path, traj: &[[f64; 2]], title: &str, robot: &str) -> String {
    let panel = crate::plot::trajectory::panel(path, robot, traj.to_vec());
    crate::plot::Figure::new(title, vec![panel], 1).to_svg()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    #[test]
    fn reads_csv_columns_and_skips_bad_rows() {
        let csv = "t,x,y,phi\n0,1.0,2.0,0\n0.1,nan,2,0\n0.2,1.5,2.5,0\nbad\n";
        assert_eq!(read_trajectory(csv), vec![[1.0, 2.0], [1.5, 2.5]]);
    }

    /// Pixel extents (width, height) of the `k`-th polyline of an SVG.
    pub fn polyline_extent(svg: &str, k: usize) -> (f64, f64) {
        let pts = svg.split("<polyline points=\"").nth(k + 1).unwrap();
        let pts = &pts[..pts.find('"').unwrap()];
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in pts.split_whitespace() {
            let (x, y) = p.split_once(',').unwrap();
            let (x, y): (f64, f64) = (x.parse().unwrap(), y.parse().unwrap());
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        (x1 - x0, y1 - y0)
    }

    #[test]
    fn the_axes_have_the_same_metres_per_pixel() {
        // The half circle is 2 m wide and 1 m high; the turn90 polyline 1 m by 0.5 m; a
        // trajectory wandering far up makes the frame tall.
        let half = Path::builtin("halfcircle").unwrap();
        for (path, traj, ratio) in [
            (&half, vec![], 2.0),
            (&Path::builtin("turn90").unwrap(), vec![], 2.0),
            (&half, vec![[0.0, 0.0], [0.0, 6.0]], 2.0),
        ] {
            let (w, h) = polyline_extent(&plot(path, &traj, "t", "robot"), 0);
            assert!((w / h / ratio - 1.0).abs() < 0.005, "{w} x {h}");
        }
    }

    #[test]
    fn escapes_title() {
        let path = Path::builtin("turn90").unwrap();
        assert!(plot(&path, &[], "a<b&c", "robot").contains("a&lt;b&amp;c"));
    }
}
