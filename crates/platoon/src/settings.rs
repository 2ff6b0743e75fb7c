//! Controller settings with documented defaults and a builder (Clarabel style).

use crate::dynamics::YawModel;
use crate::error::{PlatoonError, Result};
use serde::{Deserialize, Serialize};

/// NLP backend of the NMPC.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// IPOPT 3.x (interior point, MUMPS) through its C interface, exact Hessian.
    Ipopt,
    /// optimization_engine (PANOC inside an augmented Lagrangian), single shooting; the
    /// default (fastest at equal closed-loop cost, docs/design/platoon.md).
    #[default]
    Open,
}

impl Backend {
    /// The solver's name for messages and reports.
    pub fn label(self) -> &'static str {
        match self {
            Backend::Ipopt => "IPOPT",
            Backend::Open => "OpEn (PANOC)",
        }
    }
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

impl std::str::FromStr for Backend {
    type Err = PlatoonError;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "ipopt" => Ok(Self::Ipopt),
            "open" | "optimization_engine" => Ok(Self::Open),
            o => Err(PlatoonError::invalid(
                "solver",
                format!("unknown backend `{o}`; use `ipopt` or `open`"),
            )),
        }
    }
}

/// IPOPT options used per NMPC step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct IpoptOptions {
    /// Convergence tolerance `tol` (the paper's epsilon_p = 1e-5 is the default).
    pub tol: f64,
    /// Maximum iterations per NMPC step (the paper's M_p).
    pub max_iter: i32,
    /// Initial barrier parameter; small values suit a warm start near the solution.
    pub mu_init: f64,
    /// Pass the previous step's shifted multipliers (IPOPT `warm_start_init_point`).
    pub warm_start_multipliers: bool,
    /// CPU-time limit per solve (s); a solve that hits it is `time_limit`.
    pub max_cpu_time: f64,
    /// IPOPT `acceptable_constr_viol_tol` (its default 1e-2): the constraint violation of an
    /// `acceptable` point, and of a limit exit the closed loop may still apply.
    pub acceptable_constr_viol_tol: f64,
}

impl IpoptOptions {
    /// IPOPT `acceptable_tol`: 100 tol, at least 1e-4.
    pub fn acceptable_tol(&self) -> f64 {
        (self.tol * 100.0).max(1e-4)
    }
}

impl Default for IpoptOptions {
    fn default() -> Self {
        Self {
            tol: 1e-5,
            max_iter: 100,
            mu_init: 1e-2,
            warm_start_multipliers: false,
            max_cpu_time: 1.0,
            acceptable_constr_viol_tol: 1e-2,
        }
    }
}

/// optimization_engine options.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OpenOptions {
    /// Fixed-point residual tolerance of PANOC (epsilon).
    pub tol: f64,
    /// Constraint-violation tolerance of the augmented Lagrangian (delta).
    pub constraint_tol: f64,
    pub max_outer_iterations: usize,
    pub max_inner_iterations: usize,
    pub lbfgs_memory: usize,
    pub initial_penalty: f64,
    /// Wall-clock limit per solve (s): a real-time controller must answer within the sample
    /// time dt = 0.05 s, so the default is 0.04 s; the best iterate is then accepted only if
    /// (nearly) feasible, else the fallback applies. `None` makes runs bitwise reproducible
    /// (results no longer depend on machine load) at the price of unbounded worst steps.
    pub max_duration_s: Option<f64>,
    /// The solver works on `steer_scale * delta` instead of delta: PANOC is first order, and
    /// the cost is far more curved in steering than in acceleration (Q_y = 100 acting through
    /// the lateral motion); 10 was measured best (docs/design/platoon.md).
    pub steer_scale: f64,
    /// A solve stopped at a time or iteration limit is `acceptable` (not `time_limit` /
    /// `iteration_limit`) when PANOC's last fixed-point residual `||gamma R||` is at most
    /// this and the NLP's largest constraint violation at most `acceptable_constraint_tol`.
    pub acceptable_tol: f64,
    /// Largest NLP constraint violation of an `acceptable` point, and of an unconverged
    /// point the closed loop may still apply (feasible, suboptimal).
    pub acceptable_constraint_tol: f64,
}

impl Default for OpenOptions {
    fn default() -> Self {
        Self {
            tol: 1e-4,
            constraint_tol: 1e-3,
            max_outer_iterations: 20,
            max_inner_iterations: 500,
            lbfgs_memory: 10,
            initial_penalty: 100.0,
            max_duration_s: Some(0.04),
            steer_scale: 10.0,
            acceptable_tol: 1e-3,
            acceptable_constraint_tol: 1e-2,
        }
    }
}

/// NMPC settings (eq 31). Defaults are the project's documented choices (docs/model/platoon.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Prediction horizon zeta (steps).
    pub horizon: usize,
    /// Quadratic-form state weight on (x, y, phi, v) - ref (eq 31, spec section 9).
    pub q_z: [f64; 4],
    /// Input weight on (a, delta).
    pub q_u: [f64; 2],
    /// Input-rate weight on u(j) - u(j-1).
    pub q_du: [f64; 2],
    /// Design margin between polytopes in the MPC (m).
    pub d_min: f64,
    pub yaw_model: YawModel,
    pub backend: Backend,
    /// Drop pair constraints (per pair and stage) whose warm-start distance exceeds
    /// `prune_margin`; every solution is checked on all pairs and re-solved with the
    /// violated pairs added, so pruning never admits a collision.
    pub prune: bool,
    pub prune_margin: f64,
    pub ipopt: IpoptOptions,
    pub open: OpenOptions,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            horizon: 20,
            q_z: [1.0, 100.0, 1.0, 0.1],
            q_u: [1.0, 1.0],
            q_du: [1.0, 1.0],
            d_min: 0.3,
            yaw_model: YawModel::Standard,
            backend: Backend::Open,
            prune: true,
            prune_margin: 4.0,
            ipopt: IpoptOptions::default(),
            open: OpenOptions::default(),
        }
    }
}

impl Settings {
    pub fn builder() -> SettingsBuilder {
        SettingsBuilder {
            s: Settings::default(),
        }
    }

    pub fn validate(&self) -> Result<()> {
        if !(2..=200).contains(&self.horizon) {
            return Err(PlatoonError::invalid(
                "horizon",
                format!("must be in 2..=200 steps, got {}", self.horizon),
            ));
        }
        let nonneg = |name: &str, v: &[f64]| -> Result<()> {
            if v.iter().all(|w| w.is_finite() && *w >= 0.0) {
                Ok(())
            } else {
                Err(PlatoonError::invalid(
                    name,
                    format!("weights must be finite and >= 0, got {v:?}"),
                ))
            }
        };
        nonneg("q_z", &self.q_z)?;
        nonneg("q_u", &self.q_u)?;
        nonneg("q_du", &self.q_du)?;
        if !(self.d_min.is_finite() && self.d_min >= 0.0) {
            return Err(PlatoonError::invalid(
                "d_min",
                format!("must be >= 0, got {}", self.d_min),
            ));
        }
        if !(self.prune_margin.is_finite() && self.prune_margin > self.d_min) {
            return Err(PlatoonError::invalid("prune_margin", "must exceed d_min"));
        }
        if !(self.ipopt.tol > 0.0 && self.ipopt.max_iter > 0 && self.ipopt.max_cpu_time > 0.0) {
            return Err(PlatoonError::invalid(
                "ipopt",
                "tol, max_iter and max_cpu_time must be positive",
            ));
        }
        Ok(())
    }
}

/// Builder for [`Settings`]; `build` validates.
#[derive(Debug, Clone)]
pub struct SettingsBuilder {
    s: Settings,
}

impl SettingsBuilder {
    pub fn horizon(mut self, n: usize) -> Self {
        self.s.horizon = n;
        self
    }
    pub fn weights(mut self, q_z: [f64; 4], q_u: [f64; 2], q_du: [f64; 2]) -> Self {
        self.s.q_z = q_z;
        self.s.q_u = q_u;
        self.s.q_du = q_du;
        self
    }
    pub fn d_min(mut self, d: f64) -> Self {
        self.s.d_min = d;
        self
    }
    pub fn yaw_model(mut self, m: YawModel) -> Self {
        self.s.yaw_model = m;
        self
    }
    pub fn backend(mut self, b: Backend) -> Self {
        self.s.backend = b;
        self
    }
    pub fn prune(mut self, on: bool) -> Self {
        self.s.prune = on;
        self
    }
    pub fn prune_margin(mut self, m: f64) -> Self {
        self.s.prune_margin = m;
        self
    }
    pub fn ipopt(mut self, o: IpoptOptions) -> Self {
        self.s.ipopt = o;
        self
    }
    pub fn open(mut self, o: OpenOptions) -> Self {
        self.s.open = o;
        self
    }
    /// Remove every wall-clock limit (OpEn `max_duration_s`; IPOPT keeps `max_cpu_time`
    /// only as a hang guard of 60 s): results then depend only on the inputs.
    pub fn reproducible(mut self) -> Self {
        self.s.open.max_duration_s = None;
        self.s.ipopt.max_cpu_time = 60.0;
        self
    }
    pub fn build(self) -> Result<Settings> {
        self.s.validate()?;
        Ok(self.s)
    }
}
