//! optimization_engine (OpEn) backend on the same NLP: PANOC (L-BFGS, first order) inside
//! an augmented Lagrangian. Variable bounds are the set U (a box), every constraint row is
//! `F1(x) in C` with C the box `[g_l, g_u]` (equalities as zero-width intervals), so the
//! dynamics get multipliers rather than a pure penalty.

use super::problem::Nlp;
use super::{NlpSolver, SolveOutcome, SolveStatus, WarmStart};
use crate::settings::OpenOptions;
use optimization_engine::alm::{
    AlmCache, AlmFactory, AlmOptimizer, AlmProblem, NO_JACOBIAN_MAPPING, NO_MAPPING,
};
use optimization_engine::constraints::Rectangle;
use optimization_engine::core::ExitStatus;
use optimization_engine::panoc::PANOCCache;
use optimization_engine::{FunctionCallResult, SolverError};
use std::cell::RefCell;

#[derive(Debug, Clone)]
pub struct OpenSolver {
    pub options: OpenOptions,
}

impl OpenSolver {
    pub fn new(options: OpenOptions) -> Self {
        Self { options }
    }
}

impl NlpSolver for OpenSolver {
    fn name(&self) -> &'static str {
        "open"
    }

    fn solve(&mut self, nlp: &Nlp, warm: &WarmStart) -> SolveOutcome {
        let o = self.options;
        let nx = nlp.num_variables();
        let n1 = nlp.num_constraints();
        // OpEn's box projection wants finite numbers.
        let big = 1e12;
        let fin = |v: &[f64]| v.iter().map(|x| x.clamp(-big, big)).collect::<Vec<_>>();
        let (xl, xu) = (fin(&nlp.x_l), fin(&nlp.x_u));
        let (gl, gu) = (fin(&nlp.g_l), fin(&nlp.g_u));
        let ymax = vec![1e8; n1];
        let ymin = vec![-1e8; n1];
        let jac = RefCell::new(vec![0.0; nlp.jac_rows.len()]);
        let f = |u: &[f64], c: &mut f64| -> FunctionCallResult {
            *c = nlp.objective(u);
            if c.is_finite() {
                Ok(())
            } else {
                Err(SolverError::NotFiniteComputation("objective"))
            }
        };
        let df = |u: &[f64], g: &mut [f64]| -> FunctionCallResult {
            nlp.gradient(u, g);
            Ok(())
        };
        let f1 = |u: &[f64], g: &mut [f64]| -> FunctionCallResult {
            nlp.constraints(u, g);
            Ok(())
        };
        let jf1t = |u: &[f64], d: &[f64], out: &mut [f64]| -> FunctionCallResult {
            let mut j = jac.borrow_mut();
            nlp.jacobian_values(u, &mut j);
            nlp.jacobian_transpose_product(&j, d, 0..n1, out);
            Ok(())
        };
        let set_c = Rectangle::new(Some(&gl), Some(&gu));
        let factory = AlmFactory::new(
            f,
            df,
            Some(f1),
            Some(jf1t),
            NO_MAPPING,
            NO_JACOBIAN_MAPPING,
            Some(set_c),
            0,
        );
        let bounds = Rectangle::new(Some(&xl), Some(&xu));
        let set_c2 = Rectangle::new(Some(&gl), Some(&gu));
        let set_y = Rectangle::new(Some(&ymin), Some(&ymax));
        let f1_again = |u: &[f64], g: &mut [f64]| -> FunctionCallResult {
            nlp.constraints(u, g);
            Ok(())
        };
        let problem = AlmProblem::new(
            bounds,
            Some(set_c2),
            Some(set_y),
            |u: &[f64], xi: &[f64], c: &mut f64| factory.psi(u, xi, c),
            |u: &[f64], xi: &[f64], g: &mut [f64]| factory.d_psi(u, xi, g),
            Some(f1_again),
            NO_MAPPING,
            n1,
            0,
        );
        let mut cache = AlmCache::new(PANOCCache::new(nx, o.tol, o.lbfgs_memory), n1, 0);
        let mut x: Vec<f64> = warm
            .x
            .iter()
            .zip(xl.iter().zip(&xu))
            .map(|(v, (l, h))| v.clamp(*l, *h))
            .collect();
        let mut opt = AlmOptimizer::new(&mut cache, problem)
            .with_delta_tolerance(o.constraint_tol)
            .with_epsilon_tolerance(o.tol)
            .with_max_outer_iterations(o.max_outer_iterations)
            .with_max_inner_iterations(o.max_inner_iterations)
            .with_initial_penalty(o.initial_penalty);
        match opt.solve(&mut x) {
            Ok(st) => {
                let status = match st.exit_status() {
                    ExitStatus::Converged => SolveStatus::Converged,
                    other => SolveStatus::Failed(format!("OpEn: {other:?}")),
                };
                let objective = nlp.objective(&x);
                SolveOutcome {
                    status,
                    objective,
                    iterations: st.num_inner_iterations(),
                    objective_per_iteration: vec![],
                    x,
                    mult_g: None,
                }
            }
            Err(e) => SolveOutcome::failed(x, format!("OpEn error: {e:?}")),
        }
    }
}
