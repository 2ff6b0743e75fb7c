//! The physical coupling between motion and the downlink (paper section "Block Coordinate
//! Descent Framework"): vehicle states set the CSIT error (eq 12) and, through the positions, the
//! channels (eq 13); the precoders set the communication term of the control cost (eq 31).
//!
//! Pure functions, shared by the BCD driver, the tests and the reproduction.

use rsma_downlink::Complex64;

pub use rsma_platoon::{Input, State, Trajectory};

/// The state bound z_max of eq 12.
///
/// Eq 12 normalises the gap between actual and estimated states by twice the norm of the state's
/// upper bound, so that eps lies in [0, 1) for states inside the box. The paper bounds y (road),
/// v (19h) but not x or the heading; we take (decision, docs/model/system.md):
/// x: the distance the platoon can cover in the run, v_max * T * dt; y: the road's far edge;
/// heading: pi/2 (a vehicle on the road never points backwards); v: v_max.
pub fn state_bound(v_max: f64, y_max: f64, slots: usize, dt: f64) -> State {
    [
        v_max * slots as f64 * dt,
        y_max,
        std::f64::consts::FRAC_PI_2,
        v_max,
    ]
}

/// Largest eps we pass on: 1 - 1e-6 (eps = 1 would mean no channel knowledge at all).
pub const EPS_CAP: f64 = 1.0 - 1e-6;

/// The estimated state of eq 12 for every vehicle and step: z_est(j) = f(z(j-1), u(j-2)), the
/// prediction made one slot earlier with the input then known (the CSI report is one slot old).
/// For j = 0 the platoon is cruising (spec section 1: u(-1) = 0) and the estimate is exact; for
/// j = 1, u(-1) = 0 is used.
pub fn estimated_states(
    traj: &Trajectory,
    dynamics: impl Fn(&State, &Input) -> State,
) -> Vec<Vec<State>> {
    traj.states
        .iter()
        .zip(&traj.inputs)
        .map(|(zs, us)| {
            (0..zs.len())
                .map(|j| {
                    if j == 0 {
                        zs[0]
                    } else {
                        let u_prev = if j >= 2 { us[j - 2] } else { [0.0, 0.0] };
                        dynamics(&zs[j - 1], &u_prev)
                    }
                })
                .collect()
        })
        .collect()
}

/// eps_k(j) of eq 12 for every follower k (vehicle k+1) and slot j = 0..T-1, by
/// [`rsma_downlink::csit::motion_epsilon`], clamped to [`EPS_CAP`].
pub fn csit_errors(traj: &Trajectory, z_est: &[Vec<State>], z_max: &State) -> Vec<Vec<f64>> {
    (1..traj.num_vehicles())
        .map(|v| {
            (0..traj.steps())
                .map(|j| {
                    rsma_downlink::csit::motion_epsilon(
                        &traj.states[v][j],
                        &z_est[v][j],
                        z_max,
                        EPS_CAP,
                    )
                })
                .collect()
        })
        .collect()
}

/// The CSIT-error penalty Gamma-hat_k of (19a)/(20a) in units of the noise power:
/// [`rsma_downlink::csit::gamma_hat`] (eps^2 ||p_k||^2 ||h_k||^2, eq 11) divided by sigma^2, so
/// that Q_h weighs a dimensionless quantity (docs/model/system.md).
pub fn csit_penalty(eps: f64, private: &[Complex64], h: &[Complex64], noise_power: f64) -> f64 {
    let p2: f64 = private.iter().map(|c| c.norm_sqr()).sum();
    rsma_downlink::csit::gamma_hat(eps, p2, h) / noise_power
}

/// The weight w_k(j) of the communication term of eq 31 that the platoon controller adds as
/// w_k(j) ||z_k(j) - z_est_k(j)||^2: Q_h times the derivative of [`csit_penalty`] with respect
/// to the squared state gap (eq 12: eps^2 = gap^2 / (4 ||z_max||^2)),
/// Q_h ||h_k||^2 ||p_k||^2 / (4 sigma^2 ||z_max||^2).
pub fn comm_weight(
    q_h: f64,
    private: &[Complex64],
    h: &[Complex64],
    noise_power: f64,
    z_max: &State,
) -> f64 {
    let zn2: f64 = z_max.iter().map(|x| x * x).sum();
    let p2: f64 = private.iter().map(|c| c.norm_sqr()).sum();
    let h2: f64 = h.iter().map(|c| c.norm_sqr()).sum();
    q_h * h2 * p2 / (4.0 * noise_power * zn2)
}

/// Distance and bearing from the LV to every follower at step j (eq 13's d_k(t); the bearing is
/// the angle of the LV-to-FV vector relative to the LV's heading, used by the ULA model).
pub fn geometry(traj: &Trajectory, j: usize) -> Vec<(f64, f64)> {
    let lv = traj.states[0][j];
    (1..traj.num_vehicles())
        .map(|v| {
            let fv = traj.states[v][j];
            let (dx, dy) = (fv[0] - lv[0], fv[1] - lv[1]);
            (dx.hypot(dy), dy.atan2(dx) - lv[2])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Euler kinematic bicycle (eq 15, standard form), l_f = l_r = 2.25.
    fn bicycle(z: &State, u: &Input) -> State {
        let dt = 0.05;
        let beta = (u[1].tan() * 0.5).atan();
        [
            z[0] + dt * z[3] * (z[2] + beta).cos(),
            z[1] + dt * z[3] * (z[2] + beta).sin(),
            z[2] + dt * z[3] * beta.cos() * u[1].tan() / 4.5,
            z[3] + dt * u[0],
        ]
    }

    fn rollout(inputs: &[Input]) -> Trajectory {
        let mut lv = vec![[0.0, 0.0, 0.0, 15.0]];
        let mut fv = vec![[-10.0, 3.7, 0.0, 15.0]];
        for u in inputs {
            lv.push(bicycle(lv.last().unwrap(), &[0.0, 0.0]));
            fv.push(bicycle(fv.last().unwrap(), u));
        }
        Trajectory {
            dt: 0.05,
            states: vec![lv, fv],
            inputs: vec![vec![[0.0, 0.0]; inputs.len()], inputs.to_vec()],
        }
    }

    fn norm(v: &[f64]) -> f64 {
        v.iter().map(|x| x * x).sum::<f64>().sqrt()
    }

    #[test]
    fn constant_inputs_give_perfect_csit() {
        let traj = rollout(&[[0.0, 0.0]; 20]);
        let z_est = estimated_states(&traj, bicycle);
        let z_max = state_bound(19.0, 9.25, 20, 0.05);
        let eps = csit_errors(&traj, &z_est, &z_max);
        assert_eq!(eps.len(), 1);
        assert!(eps[0].iter().all(|&e| e == 0.0), "{eps:?}");
    }

    #[test]
    fn an_input_change_shows_up_one_slot_later_and_matches_eq_12() {
        let mut u = vec![[0.0, 0.0]; 10];
        u[3] = [1.0, 0.0];
        let traj = rollout(&u);
        let z_est = estimated_states(&traj, bicycle);
        let z_max = state_bound(19.0, 9.25, 10, 0.05);
        let eps = &csit_errors(&traj, &z_est, &z_max)[0];
        // z(4) = f(z(3), u(3)) but z_est(4) = f(z(3), u(2)): gap dt * 1 m/s^2 in v only.
        let expected = 0.05 / (2.0 * norm(&z_max));
        assert!(
            (eps[4] - expected).abs() < 1e-15,
            "{} vs {expected}",
            eps[4]
        );
        // z(5) = f(z(4), 0) and z_est(5) = f(z(4), u(3) = a): the same gap with opposite sign.
        assert!((eps[5] - expected).abs() < 1e-15);
        for (j, e) in eps.iter().enumerate() {
            if j != 4 && j != 5 {
                assert_eq!(*e, 0.0, "slot {j}");
            }
        }
    }

    #[test]
    fn eps_stays_below_one() {
        let traj = Trajectory {
            dt: 0.05,
            states: vec![vec![[0.0; 4]], vec![[100.0, 0.0, 0.0, 0.0]]],
            inputs: vec![vec![[0.0; 2]], vec![[0.0; 2]]],
        };
        let eps = csit_errors(&traj, &[vec![[0.0; 4]], vec![[0.0; 4]]], &[1.0; 4]);
        assert!(eps[0][0] < 1.0 && eps[0][0] >= EPS_CAP);
    }

    #[test]
    fn penalty_and_weight_agree() {
        // The weight is the derivative of the penalty with respect to ||gap||^2 (eq 12).
        let z_max = state_bound(19.0, 9.25, 100, 0.05);
        let h = vec![Complex64::new(1e-2, 0.0), Complex64::new(0.0, -1e-2)];
        let p = vec![Complex64::new(0.3, 0.1), Complex64::new(-0.2, 0.0)];
        let s2 = 2e-14;
        let gap2: f64 = 1e-6;
        let eps = gap2.sqrt() / (2.0 * norm(&z_max));
        let pen = csit_penalty(eps, &p, &h, s2);
        let w = comm_weight(1.0, &p, &h, s2, &z_max);
        assert!(((pen / gap2) / w - 1.0).abs() < 1e-12, "{pen} {w}");
    }

    #[test]
    fn geometry_is_relative_to_the_lv_heading() {
        let traj = Trajectory {
            dt: 0.05,
            states: vec![vec![[0.0, 0.0, 0.1, 15.0]], vec![[-10.0, 0.0, 0.0, 15.0]]],
            inputs: vec![vec![], vec![]],
        };
        let g = geometry(&traj, 0);
        assert!((g[0].0 - 10.0).abs() < 1e-12);
        assert!((g[0].1 - (std::f64::consts::PI - 0.1)).abs() < 1e-12);
    }
}
