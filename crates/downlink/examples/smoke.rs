use rsma_downlink::channel::*;
use rsma_downlink::*;
fn main() {
    let fvs = [(-10.0, 0.0), (-20.0, 3.7), (-30.0, -3.7), (-40.0, 0.0)];
    for model in [
        ChannelModel::Rayleigh { mu: 2.0 },
        ChannelModel::UlaLos { mu: 2.0 },
        ChannelModel::Paper { mu: 2.0 },
    ] {
        let h = channels_from_positions(
            Pose {
                x: 0.0,
                y: 0.0,
                heading: 0.0,
            },
            &fvs,
            4,
            model,
            7,
        )
        .unwrap();
        for scheme in [Scheme::Mulp, Scheme::Rsma, Scheme::Noma] {
            for rth in [1e6, 2e7] {
                let p = SlotProblem::new(scheme, 5e6, -174.0, 25.0, h.clone(), vec![rth; 4]);
                let s = SolverSettings::default();
                let t = std::time::Instant::now();
                let sol = solve_slot(&p, &s).unwrap();
                println!("{model:?} {scheme:?} rth={rth:.0e} feas={} C0={:.6e} it={} tot_it={} starts={}/{} t={:.2}ms split={:?} reason={:?}",
                    sol.feasible, sol.multicast_bps, sol.iterations, sol.total_iterations, sol.starts_feasible, sol.starts_tried, t.elapsed().as_secs_f64()*1e3, sol.common_split_bps.as_ref().map(|v| v.iter().map(|x| (x/1e3).round()).collect::<Vec<_>>()), sol.infeasible_reason);
            }
        }
    }
}
