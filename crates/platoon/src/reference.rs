//! The LV-predetermined reference (spec section 8): smooth quintic lane change to the target
//! lane and a smooth move of each vehicle's slot from the formation spacing to the file spacing.

use crate::dynamics::State;
use crate::scenario::Scenario;

/// Quintic smoothstep `sigma(s) = 10 s^3 - 15 s^4 + 6 s^5` on [0, 1], 0 before, 1 after,
/// with its derivative in s.
pub fn smoothstep(s: f64) -> (f64, f64) {
    if s <= 0.0 {
        (0.0, 0.0)
    } else if s >= 1.0 {
        (1.0, 0.0)
    } else {
        let s2 = s * s;
        (
            s2 * s * (10.0 - 15.0 * s + 6.0 * s2),
            30.0 * s2 * (1.0 - 2.0 * s + s2),
        )
    }
}

/// Lane-change duration `T_k = 3.0 s (|dy| / 3.7)^(1/3)` (spec section 8).
pub fn lane_change_time(dy: f64, lane_width: f64) -> f64 {
    3.0 * (dy.abs() / lane_width).cbrt()
}

/// Reference state `z_ref_k(t)` for vehicle `k`, defined for all `t >= 0` (also beyond the run,
/// so that the MPC horizon can look past its end).
pub fn reference(s: &Scenario, k: usize, t: f64) -> State {
    let z0 = s.initial[k];
    let lead_x0 = s.initial[0][0];
    let slot = s.vehicle.length + s.gap_ref;
    let start_offset = z0[0] - lead_x0;
    let final_offset = -slot * k as f64;
    let (sx, _) = smoothstep(t / s.slot_ramp_s);
    let x = lead_x0 + s.v_ref * t + start_offset + (final_offset - start_offset) * sx;
    let dy = s.target_lane_y - z0[1];
    let (y, ydot) = if dy.abs() < 1e-12 {
        (z0[1], 0.0)
    } else {
        let tk = lane_change_time(dy, s.road.lane_width);
        let (sy, dsy) = smoothstep(t / tk);
        (z0[1] + dy * sy, dy * dsy / tk)
    };
    [x, y, (ydot / s.v_ref).atan(), s.v_ref]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_starts_at_the_formation_and_ends_in_the_file() {
        let s = Scenario::s1(4).unwrap();
        for k in 0..4 {
            let r0 = reference(&s, k, 0.0);
            assert!(
                (r0[0] - s.initial[k][0]).abs() < 1e-12 && (r0[1] - s.initial[k][1]).abs() < 1e-12
            );
            assert_eq!(r0[2], 0.0);
            let r = reference(&s, k, 6.0);
            assert!((r[0] - (90.0 - 12.5 * k as f64)).abs() < 1e-9);
            assert_eq!(r[1], 0.0);
        }
        // Heading is the slope of y_ref: check against a central difference.
        let h = 1e-5;
        let t = 1.3;
        let slope = (reference(&s, 2, t + h)[1] - reference(&s, 2, t - h)[1]) / (2.0 * h);
        assert!(((slope / 15.0).atan() - reference(&s, 2, t)[2]).abs() < 1e-8);
        assert!((lane_change_time(7.4, 3.7) - 3.78).abs() < 0.005);
    }
}
