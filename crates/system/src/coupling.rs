//! The physical coupling between motion and the downlink (paper section "Block Coordinate
//! Descent Framework"): vehicle states set the CSIT error (eq 12) and, through the positions, the
//! channels (eq 13); the precoders set the communication term of the control cost (eq 31).
//!
//! Everything here is a pure function of plain arrays, so it is shared by the BCD driver, the
//! tests and the reproduction without depending on either solver crate's types.

/// State z = [x, y, heading, v] (eq 15), SI units and radians.
pub type State = [f64; 4];
/// Input u = [a, steering] (eq 15).
pub type Input = [f64; 2];

/// A platoon trajectory: `states[v][j]` for vehicle v (0 = LV) and step j = 0..=T,
/// `inputs[v][j]` applied from step j to j+1 (j = 0..T-1).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub dt: f64,
    pub states: Vec<Vec<State>>,
    pub inputs: Vec<Vec<Input>>,
}

impl Trajectory {
    pub fn vehicles(&self) -> usize {
        self.states.len()
    }
    /// Number of slots T (inputs per vehicle).
    pub fn slots(&self) -> usize {
        self.inputs.first().map_or(0, Vec::len)
    }
}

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

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The motion-related CSIT error coefficient of eq 12:
/// eps = || z - z_est ||_2 / (2 || z_max ||_2), clamped below 1 (the error model of eq 11
/// needs eps in [0, 1)).
pub fn csit_error(z: &State, z_est: &State, z_max: &State) -> f64 {
    let gap: Vec<f64> = z.iter().zip(z_est).map(|(a, b)| a - b).collect();
    (norm(&gap) / (2.0 * norm(z_max))).min(EPS_CAP)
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

/// eps_k(j) for every follower k (vehicle k+1) and slot j = 0..T-1 (eq 12).
pub fn csit_errors(traj: &Trajectory, z_est: &[Vec<State>], z_max: &State) -> Vec<Vec<f64>> {
    (1..traj.vehicles())
        .map(|v| {
            (0..traj.slots())
                .map(|j| csit_error(&traj.states[v][j], &z_est[v][j], z_max))
                .collect()
        })
        .collect()
}

/// Per-entry variance of the CSIT error, s_k = eps^2 / (1 - eps^2) * ||h||^2 / M (eqs 11-12):
/// the estimate carries the fraction 1 - eps^2 of the gain and the error the fraction eps^2.
pub fn error_variance(eps: f64, channel_gain: f64, antennas: usize) -> f64 {
    eps * eps / (1.0 - eps * eps) * channel_gain / antennas as f64
}

/// The CSIT-error penalty Gamma-hat_k of (19a)/(20a) in units of the noise power:
/// the expected power that the error leaks from follower k's private precoder,
/// E|e_k^H p_k|^2 / sigma^2 = s_k ||p_k||^2 / sigma^2 (our reading of Gamma-hat = eps^2 Gamma,
/// docs/model/system.md).
pub fn csit_penalty(
    eps: f64,
    channel_gain: f64,
    private_power: f64,
    antennas: usize,
    noise_power: f64,
) -> f64 {
    error_variance(eps, channel_gain, antennas) * private_power / noise_power
}

/// The weight w_k(j) of the communication term of eq 31 that the platoon controller adds as
/// w_k(j) ||z_k(j) - z_est_k(j)||^2: Q_h times the sensitivity of Gamma-hat_k(j) to the squared
/// state gap at small eps, Q_h ||h_k||^2 ||p_k||^2 / (4 M sigma^2 ||z_max||^2).
pub fn comm_weight(
    q_h: f64,
    channel_gain: f64,
    private_power: f64,
    antennas: usize,
    noise_power: f64,
    z_max: &State,
) -> f64 {
    let zn2: f64 = z_max.iter().map(|x| x * x).sum();
    q_h * channel_gain * private_power / (4.0 * antennas as f64 * noise_power * zn2)
}

/// Distance and bearing from the LV to every follower at step j (eq 13's d_k(t); the bearing is
/// the angle of the LV-to-FV vector relative to the LV's heading, used by the ULA model).
pub fn geometry(traj: &Trajectory, j: usize) -> Vec<(f64, f64)> {
    let lv = traj.states[0][j];
    (1..traj.vehicles())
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
        let z_max = [1.0, 1.0, 1.0, 1.0];
        assert!(csit_error(&[100.0, 0.0, 0.0, 0.0], &[0.0; 4], &z_max) < 1.0);
    }

    #[test]
    fn penalty_and_weight_agree_at_small_eps() {
        // The weight is the derivative of the penalty w.r.t. ||gap||^2 at eps -> 0.
        let z_max = state_bound(19.0, 9.25, 100, 0.05);
        let (g, p, m, s2) = (4e-4, 0.3, 4, 2e-14);
        let gap2: f64 = 1e-6;
        let eps = gap2.sqrt() / (2.0 * norm(&z_max));
        let pen = csit_penalty(eps, g, p, m, s2);
        let w = comm_weight(1.0, g, p, m, s2, &z_max);
        assert!(((pen / gap2) / w - 1.0).abs() < 1e-6);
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
