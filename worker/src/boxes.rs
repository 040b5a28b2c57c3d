//! The 162-box partition of the cart-pole state space of Barto, Sutton & Anderson (1983) (§2.5.2, Fig. 2.12).

/// Thresholds (SI units): x at ±0.8 m; ẋ at ±0.5 m/s; θ at 0, ±1°, ±6°; θ̇ at ±50°/s. (The ±2.4 m
/// and ±12° bounds are where the standard task fails; here a state beyond them falls in the
/// outermost box, so the partition also serves jobs with other failure bounds.)
const X: [f64; 2] = [-0.8, 0.8];
const X_DOT: [f64; 2] = [-0.5, 0.5];
const THETA_DEG: [f64; 5] = [-6.0, -1.0, 0.0, 1.0, 6.0];
const THETA_DOT_DEG: [f64; 2] = [-50.0, 50.0];

/// How many of `thresholds` `v` is not below: its region, 0..=thresholds.len(). NaN is region 0.
fn region(v: f64, thresholds: &[f64]) -> usize {
    thresholds.iter().take_while(|&&t| v >= t).count()
}

/// The box of a state, in 0..162, numbered as Barto's `get_box`:
/// `x_region + 3·ẋ_region + 9·θ_region + 54·θ̇_region`. θ and θ̇ in radians.
pub fn box_index(x: f64, x_dot: f64, theta: f64, theta_dot: f64) -> usize {
    let theta_deg = theta.to_degrees();
    let theta_dot_deg = theta_dot.to_degrees();
    region(x, &X)
        + 3 * region(x_dot, &X_DOT)
        + 9 * region(theta_deg, &THETA_DEG)
        + 54 * region(theta_dot_deg, &THETA_DOT_DEG)
}

pub const BOXES: usize = 162;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_and_centre() {
        let deg = f64::to_radians;
        assert_eq!(box_index(-1.0, -1.0, deg(-7.0), deg(-60.0)), 0);
        assert_eq!(box_index(2.0, 1.0, deg(7.0), deg(60.0)), BOXES - 1);
        // Barto: x 1, ẋ +3, 0 <= θ < 1° +27, |θ̇| < 50°/s +54.
        assert_eq!(box_index(0.0, 0.0, 0.0, 0.0), 1 + 3 + 27 + 54);
        assert_eq!(box_index(0.0, 0.0, -1e-9, 0.0), 1 + 3 + 18 + 54);
    }

    #[test]
    fn every_box_is_reached_once() {
        let xs = [-1.0, 0.0, 1.0];
        let vs = [-1.0, 0.0, 1.0];
        let ts = [-8.0, -3.0, -0.5, 0.5, 3.0, 8.0].map(f64::to_radians);
        let ws = [-60.0, 0.0, 60.0].map(f64::to_radians);
        let mut seen = vec![0; BOXES];
        for &w in &ws {
            for &t in &ts {
                for &v in &vs {
                    for &x in &xs {
                        seen[box_index(x, v, t, w)] += 1;
                    }
                }
            }
        }
        assert!(seen.iter().all(|&n| n == 1), "{seen:?}");
    }

    #[test]
    fn nan_and_extremes_stay_in_range() {
        assert!(box_index(f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::NAN) < BOXES);
    }
}
