//! Scenarios S1 (obstacle) and S2 (crossroad zone) of the paper's "Scenarios for Comparison",
//! as pinned down by `spec/platoon-scenarios.md`, for any platoon size K_total in 2..=10.

use crate::dynamics::{State, VehicleParams};
use crate::error::{PlatoonError, Result};
use crate::geometry::{self, Polygon};
use serde::{Deserialize, Serialize};

/// Smallest and largest platoon (LV + FVs): the paper's "less than 10 vehicles" plus the LV.
pub const MIN_VEHICLES: usize = 2;
pub const MAX_VEHICLES: usize = 10;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Weather {
    Dry,
    Rain,
}

impl Weather {
    /// The road condition in words, for titles and messages ("dry road", "rainy road").
    pub fn label(self) -> &'static str {
        match self {
            Weather::Dry => "dry road",
            Weather::Rain => "rainy road",
        }
    }
}

impl std::fmt::Display for Weather {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

impl std::str::FromStr for Weather {
    type Err = PlatoonError;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "dry" => Ok(Self::Dry),
            "rain" | "rainy" => Ok(Self::Rain),
            other => Err(PlatoonError::invalid(
                "weather",
                format!("unknown weather `{other}`; use `dry` or `rain`"),
            )),
        }
    }
}

/// Which speed unit the adhesion law of eq 33 is read in (spec section 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RainSpeedUnit {
    /// v in m/s, as the paper writes (the default).
    #[default]
    MetresPerSecond,
    /// v in km/h, as empirical adhesion formulas usually are.
    KilometresPerHour,
}

/// Rain adhesion model, eqs 33-34: `|a| <= a_thres = rho(v) g`,
/// `rho = 0.9458 - 0.0057 v - 0.0108 kappa`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RainModel {
    /// Water-film thickness kappa (mm).
    pub kappa: f64,
    pub g: f64,
    pub speed_unit: RainSpeedUnit,
}

impl Default for RainModel {
    fn default() -> Self {
        Self {
            kappa: 20.0,
            g: 9.81,
            speed_unit: RainSpeedUnit::MetresPerSecond,
        }
    }
}

impl RainModel {
    /// `a_thres(v) = beta0 - alpha v` (eq 34), returned as `(beta0, alpha)` with v in m/s.
    pub fn linear_coefficients(&self) -> (f64, f64) {
        let scale = match self.speed_unit {
            RainSpeedUnit::MetresPerSecond => 1.0,
            RainSpeedUnit::KilometresPerHour => 3.6,
        };
        (
            self.g * (0.9458 - 0.0108 * self.kappa),
            self.g * 0.0057 * scale,
        )
    }

    /// Acceleration threshold of eq 34 at speed `v` (m/s).
    pub fn a_thres(&self, v: f64) -> f64 {
        let (b0, alpha) = self.linear_coefficients();
        b0 - alpha * v
    }
}

/// Input, rate and state bounds (constraints 19h-19j, spec section 5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// Acceleration a (m/s^2).
    pub accel: [f64; 2],
    /// Acceleration change per step a(j) - a(j-1) (m/s^2 per step).
    pub accel_step: [f64; 2],
    /// Steering angle delta (rad).
    pub steer: [f64; 2],
    /// Steering rate (rad/s); per step it is `steer_rate * dt`.
    pub steer_rate: [f64; 2],
    /// Velocity v (m/s).
    pub velocity: [f64; 2],
}

impl Default for Bounds {
    fn default() -> Self {
        Self {
            accel: [-4.0, 4.0],
            accel_step: [-1.0, 1.0],
            steer: [-0.3, 0.3],
            steer_rate: [-0.2, 0.2],
            velocity: [0.0, 19.0],
        }
    }
}

/// Straight three-lane road (spec section 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Road {
    pub lane_width: f64,
    pub lane_centers_y: Vec<f64>,
}

impl Default for Road {
    fn default() -> Self {
        Self {
            lane_width: 3.7,
            lane_centers_y: vec![0.0, 3.7, 7.4],
        }
    }
}

impl Road {
    /// Road edges `(y_min, y_max)`: half a lane outside the outer lane centres.
    pub fn edges(&self) -> (f64, f64) {
        let lo = self
            .lane_centers_y
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min);
        let hi = self
            .lane_centers_y
            .iter()
            .cloned()
            .fold(f64::NEG_INFINITY, f64::max);
        (lo - self.lane_width / 2.0, hi + self.lane_width / 2.0)
    }
}

/// Stretch `[x_start, x_end]` with solid lane lines: inside it a vehicle must be entirely in
/// the target lane (S2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Zone {
    pub x_start: f64,
    pub x_end: f64,
}

/// A fully specified scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// `s1`, `s2` or the name of a custom file.
    pub name: String,
    pub dt: f64,
    pub steps: usize,
    pub road: Road,
    pub vehicle: VehicleParams,
    pub bounds: Bounds,
    pub weather: Weather,
    pub rain: RainModel,
    /// Obstacles the vehicles must keep `d_min` from (polytopes; segments allowed).
    pub obstacles: Vec<Polygon>,
    /// Solid lane lines (drawn and checked; their constraint is the zone's).
    pub solid_lines: Vec<Polygon>,
    pub no_lane_change_zone: Option<Zone>,
    pub target_lane_y: f64,
    /// Initial states, vehicle 0 = LV.
    pub initial: Vec<State>,
    /// Reference speed v_ref (m/s).
    pub v_ref: f64,
    /// Reference bumper-to-bumper gap of the final file g_ref (m).
    pub gap_ref: f64,
    /// Minimum final gap for task completion g_fin (m).
    pub gap_final: f64,
    /// Duration of the slot ramp T_x (s).
    pub slot_ramp_s: f64,
}

/// The JSON form of a scenario (`scenario.json`, also accepted as `--scenario FILE`). Read
/// strictly: an unknown field is an error listing the valid ones (serde's
/// `deny_unknown_fields`), so a typo cannot be silently ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    #[serde(default)]
    pub scenario: Option<String>,
    /// K_total; `None` takes the caller's count (the CLI's `--vehicles`, default 4).
    #[serde(default)]
    pub vehicles: Option<usize>,
    pub dt: f64,
    pub steps: usize,
    pub lane_width: f64,
    pub lane_centers_y: Vec<f64>,
    pub vehicle: VehicleParams,
    pub bounds: Bounds,
    /// Informational units of two bound fields (written, accepted, not interpreted).
    #[serde(default)]
    pub units: Option<Units>,
    pub weather: Weather,
    /// The rain adhesion model (eqs 33-34); used when `weather` is `rain` (or the run
    /// switches to rain). Absent: the default model (kappa = 20 mm, g = 9.81, v in m/s).
    #[serde(default)]
    pub rain: Option<RainModel>,
    /// Obstacles the vehicles keep `d_min` from.
    pub obstacles: Vec<Polygon>,
    /// Solid lane lines (drawn and checked; the MPC's constraint is the zone's forbidden
    /// regions, so these are *not* obstacles).
    #[serde(default)]
    pub solid_lines: Vec<Polygon>,
    pub no_lane_change_zone: Option<Zone>,
    pub target_lane_y: f64,
}

/// The `units` note of `scenario.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Units {
    pub accel_step: String,
    pub steer_rate: String,
}

impl Default for Units {
    fn default() -> Self {
        Self {
            accel_step: "m/s^2 per step".into(),
            steer_rate: "rad/s".into(),
        }
    }
}

impl ScenarioFile {
    /// Parse the JSON text of a scenario file; errors name the field (serde's message lists
    /// the valid fields for an unknown one) and the line.
    pub fn from_json(text: &str) -> Result<Self> {
        serde_json::from_str(text).map_err(|e| {
            PlatoonError::invalid(
                "scenario file",
                format!("{e} (the format is the scenario.json a run writes)"),
            )
        })
    }

    /// The platoon size to simulate: the file's `vehicles` unless absent; a requested count
    /// that disagrees with the file is an error naming both.
    pub fn resolve_vehicles(&self, requested: Option<usize>, default: usize) -> Result<usize> {
        match (self.vehicles, requested) {
            (Some(f), Some(r)) if f != r => Err(PlatoonError::invalid(
                "vehicles",
                format!(
                    "the scenario file says vehicles = {f} but {r} were requested (--vehicles);                      drop --vehicles or edit the file's `vehicles`"
                ),
            )),
            (Some(f), _) => Ok(f),
            (None, Some(r)) => Ok(r),
            (None, None) => Ok(default),
        }
    }
}

impl Scenario {
    fn base(name: &str, k_total: usize) -> Result<Self> {
        check_vehicle_count(k_total)?;
        let road = Road::default();
        let initial = (0..k_total)
            .map(|k| {
                [
                    -10.0 * k as f64 + 0.0,
                    road.lane_centers_y[k % 3],
                    0.0,
                    15.0,
                ]
            })
            .collect();
        Ok(Self {
            name: name.to_string(),
            dt: 0.05,
            steps: 100,
            road,
            vehicle: VehicleParams::default(),
            bounds: Bounds::default(),
            weather: Weather::Dry,
            rain: RainModel::default(),
            obstacles: vec![],
            solid_lines: vec![],
            no_lane_change_zone: None,
            target_lane_y: 0.0,
            initial,
            v_ref: 15.0,
            gap_ref: 8.0,
            gap_final: 6.0,
            slot_ramp_s: 5.0,
        })
    }

    /// S1: an obstacle blocks the left and centre lanes over x in [60, 100]; the platoon
    /// reforms single file in the right lane (spec section 8).
    pub fn s1(k_total: usize) -> Result<Self> {
        let mut s = Self::base("s1", k_total)?;
        s.obstacles = vec![Polygon::rect(60.0, 100.0, 1.85, 9.25)];
        s.target_lane_y = 0.0;
        Ok(s)
    }

    /// S2: solid lines y = 1.85 and y = 5.55 over x in [70, 150]; all vehicles must be in the
    /// centre lane before it (spec section 8).
    pub fn s2(k_total: usize) -> Result<Self> {
        let mut s = Self::base("s2", k_total)?;
        s.target_lane_y = 3.7;
        s.no_lane_change_zone = Some(Zone {
            x_start: 70.0,
            x_end: 150.0,
        });
        s.solid_lines = vec![
            Polygon::new(vec![[70.0, 1.85], [150.0, 1.85]]),
            Polygon::new(vec![[70.0, 5.55], [150.0, 5.55]]),
        ];
        Ok(s)
    }

    /// `s1` or `s2` (case-insensitive).
    pub fn by_name(name: &str, k_total: usize) -> Result<Self> {
        match name.to_ascii_lowercase().as_str() {
            "s1" => Self::s1(k_total),
            "s2" => Self::s2(k_total),
            other => Err(PlatoonError::invalid(
                "scenario",
                format!(
                    "unknown scenario `{other}`; use `s1`, `s2` or a path to a scenario JSON file"
                ),
            )),
        }
    }

    /// A scenario from its JSON form, with the standard formation of `k_total` vehicles
    /// (see [`ScenarioFile::resolve_vehicles`]). The inverse of [`Self::to_file`] for every
    /// scenario built by [`Self::s1`] / [`Self::s2`] (tested).
    pub fn from_file(file: &ScenarioFile, name: &str, k_total: usize) -> Result<Self> {
        if let Some(f) = file.vehicles {
            if f != k_total {
                return Err(PlatoonError::invalid(
                    "vehicles",
                    format!("the scenario file says vehicles = {f}, asked to build {k_total}"),
                ));
            }
        }
        let mut s = Self::base(name, k_total)?;
        s.dt = file.dt;
        s.steps = file.steps;
        s.road = Road {
            lane_width: file.lane_width,
            lane_centers_y: file.lane_centers_y.clone(),
        };
        if s.road.lane_centers_y.is_empty() {
            return Err(PlatoonError::invalid(
                "lane_centers_y",
                "needs at least one lane",
            ));
        }
        let lanes = s.road.lane_centers_y.clone();
        for (k, z) in s.initial.iter_mut().enumerate() {
            z[1] = lanes[k % lanes.len()];
        }
        s.vehicle = file.vehicle;
        s.bounds = file.bounds;
        s.weather = file.weather;
        s.rain = file.rain.unwrap_or_default();
        s.obstacles = file.obstacles.clone();
        s.solid_lines = file.solid_lines.clone();
        s.no_lane_change_zone = file.no_lane_change_zone;
        s.target_lane_y = file.target_lane_y;
        Ok(s)
    }

    pub fn to_file(&self) -> ScenarioFile {
        ScenarioFile {
            scenario: Some(self.name.clone()),
            vehicles: Some(self.num_vehicles()),
            dt: self.dt,
            steps: self.steps,
            lane_width: self.road.lane_width,
            lane_centers_y: self.road.lane_centers_y.clone(),
            vehicle: self.vehicle,
            bounds: self.bounds,
            units: Some(Units::default()),
            weather: self.weather,
            rain: Some(self.rain),
            obstacles: self.obstacles.clone(),
            solid_lines: self.solid_lines.clone(),
            no_lane_change_zone: self.no_lane_change_zone,
            target_lane_y: self.target_lane_y,
        }
    }

    pub fn with_weather(mut self, weather: Weather) -> Self {
        self.weather = weather;
        self
    }

    pub fn with_steps(mut self, steps: usize) -> Self {
        self.steps = steps;
        self
    }

    pub fn num_vehicles(&self) -> usize {
        self.initial.len()
    }

    /// Steering change bound per step (rad), `steer_rate * dt`.
    pub fn steer_step(&self) -> [f64; 2] {
        [
            self.bounds.steer_rate[0] * self.dt,
            self.bounds.steer_rate[1] * self.dt,
        ]
    }

    /// The polytopes the MPC keeps `d_min` away from: the obstacles plus, for a zone, the
    /// parts of the road outside the target lane within the zone (so that "entirely in the
    /// target lane inside the zone" is an exact polytope constraint, implying the solid lines).
    pub fn forbidden_regions(&self) -> Vec<Polygon> {
        let mut out = self.obstacles.clone();
        if let Some(zone) = self.no_lane_change_zone {
            let (lo, hi) = self.road.edges();
            let (tl, th) = (
                self.target_lane_y - self.road.lane_width / 2.0,
                self.target_lane_y + self.road.lane_width / 2.0,
            );
            if tl > lo + 1e-9 {
                out.push(Polygon::rect(zone.x_start, zone.x_end, lo, tl));
            }
            if th < hi - 1e-9 {
                out.push(Polygon::rect(zone.x_start, zone.x_end, th, hi));
            }
        }
        out
    }

    /// Checks ranges and geometry; reports a scenario without a way through as infeasible.
    pub fn validate(&self) -> Result<()> {
        check_vehicle_count(self.num_vehicles())?;
        let pos = |name: &str, v: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(PlatoonError::invalid(
                    name,
                    format!("must be a positive number, got {v}"),
                ))
            }
        };
        pos("dt", self.dt)?;
        pos("lane_width", self.road.lane_width)?;
        pos("vehicle.length", self.vehicle.length)?;
        pos("vehicle.width", self.vehicle.width)?;
        pos("vehicle.lf", self.vehicle.lf)?;
        pos("vehicle.lr", self.vehicle.lr)?;
        if self.steps == 0 || self.steps > 100_000 {
            return Err(PlatoonError::invalid(
                "steps",
                format!("must be in 1..=100000, got {}", self.steps),
            ));
        }
        for (name, b) in [
            ("bounds.accel", self.bounds.accel),
            ("bounds.accel_step", self.bounds.accel_step),
            ("bounds.steer", self.bounds.steer),
            ("bounds.steer_rate", self.bounds.steer_rate),
        ] {
            if !(b[0].is_finite() && b[1].is_finite() && b[0] <= 0.0 && b[1] >= 0.0) {
                return Err(PlatoonError::invalid(
                    name,
                    format!("needs finite lo <= 0 <= hi, got [{}, {}]", b[0], b[1]),
                ));
            }
        }
        let v = self.bounds.velocity;
        if !(v[0].is_finite() && v[1].is_finite() && 0.0 <= v[0] && v[0] < v[1]) {
            return Err(PlatoonError::invalid(
                "bounds.velocity",
                format!("needs 0 <= lo < hi, got [{}, {}]", v[0], v[1]),
            ));
        }
        if let Some((k, z)) = self
            .initial
            .iter()
            .enumerate()
            .find(|(_, z)| !(z[3] >= v[0] && z[3] <= v[1]))
        {
            return Err(PlatoonError::invalid(
                format!("initial[{k}].velocity"),
                format!("{} is outside bounds.velocity", z[3]),
            ));
        }
        if self.bounds.steer[1] >= std::f64::consts::FRAC_PI_2
            || self.bounds.steer[0] <= -std::f64::consts::FRAC_PI_2
        {
            return Err(PlatoonError::invalid(
                "bounds.steer",
                "must lie inside (-pi/2, pi/2)",
            ));
        }
        let (ylo, yhi) = self.road.edges();
        let hw = self.road.lane_width / 2.0;
        if !(self.target_lane_y >= ylo + hw - 1e-9 && self.target_lane_y <= yhi - hw + 1e-9) {
            return Err(PlatoonError::invalid(
                "target_lane_y",
                format!(
                    "{} is not a lane centre inside the road [{ylo}, {yhi}]",
                    self.target_lane_y
                ),
            ));
        }
        if self.vehicle.width >= self.road.lane_width {
            return Err(PlatoonError::invalid(
                "vehicle.width",
                "must be narrower than a lane",
            ));
        }
        for (i, o) in self
            .obstacles
            .iter()
            .chain(self.solid_lines.iter())
            .enumerate()
        {
            if o.polygon
                .iter()
                .any(|p| !p[0].is_finite() || !p[1].is_finite())
                || !o.is_convex_ccw()
            {
                return Err(PlatoonError::invalid(
                    format!("obstacles[{i}]"),
                    "must be a convex polygon with finite vertices in counter-clockwise order",
                ));
            }
        }
        if let Some(z) = self.no_lane_change_zone {
            if !(z.x_start < z.x_end) {
                return Err(PlatoonError::invalid(
                    "no_lane_change_zone",
                    "needs x_start < x_end",
                ));
            }
        }
        // Initial formation: no overlaps with each other or with forbidden regions.
        let polys: Vec<Polygon> = self
            .initial
            .iter()
            .map(|z| geometry::vehicle_polygon(z, &self.vehicle))
            .collect();
        for a in 0..polys.len() {
            for b in a + 1..polys.len() {
                if geometry::intersects(&polys[a], &polys[b]) {
                    return Err(PlatoonError::invalid(
                        "vehicles",
                        format!("vehicles {a} and {b} overlap at t = 0"),
                    ));
                }
            }
            for (o, region) in self.forbidden_regions().iter().enumerate() {
                if geometry::intersects(&polys[a], region) {
                    return Err(PlatoonError::Infeasible(format!(
                        "vehicle {a} starts inside obstacle/forbidden region {o}"
                    )));
                }
            }
        }
        self.check_way_through()
    }

    /// Sweeps x and reports a stretch (within the distance the platoon can travel in the run)
    /// where the obstacles' bounding boxes leave no lateral gap a vehicle fits through.
    fn check_way_through(&self) -> Result<()> {
        let (ylo, yhi) = self.road.edges();
        let regions = self.forbidden_regions();
        let reach_lo = self
            .initial
            .iter()
            .map(|z| z[0])
            .fold(f64::INFINITY, f64::min)
            - self.vehicle.length;
        let reach_hi = self
            .initial
            .iter()
            .map(|z| z[0])
            .fold(f64::NEG_INFINITY, f64::max)
            + self.bounds.velocity[1] * self.dt * self.steps as f64
            + self.vehicle.length;
        let mut xs: Vec<f64> = regions
            .iter()
            .flat_map(|r| {
                let (a, b) = r.x_range();
                [a, b]
            })
            .filter(|x| *x >= reach_lo && *x <= reach_hi)
            .collect();
        xs.push(reach_lo);
        xs.push(reach_hi);
        xs.sort_by(|a, b| a.total_cmp(b));
        let need = self.vehicle.width;
        for w in xs.windows(2) {
            if w[1] - w[0] < 1e-9 {
                continue;
            }
            let xm = 0.5 * (w[0] + w[1]);
            let mut blocked: Vec<(f64, f64)> = regions
                .iter()
                .filter(|r| {
                    let (a, b) = r.x_range();
                    a <= xm && xm <= b
                })
                .map(|r| r.y_range())
                .collect();
            blocked.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut cursor = ylo;
            let mut widest: f64 = 0.0;
            for (a, b) in blocked {
                widest = widest.max(a - cursor);
                cursor = cursor.max(b);
            }
            widest = widest.max(yhi - cursor);
            if widest < need {
                return Err(PlatoonError::Infeasible(format!(
                    "no way through: obstacles block every lane for x in [{:.2}, {:.2}] m \
                     (widest free gap {:.2} m < vehicle width {:.2} m); remove or shorten an obstacle",
                    w[0], w[1], widest.max(0.0), need
                )));
            }
        }
        Ok(())
    }
}

fn check_vehicle_count(k: usize) -> Result<()> {
    if (MIN_VEHICLES..=MAX_VEHICLES).contains(&k) {
        Ok(())
    } else {
        Err(PlatoonError::invalid(
            "vehicles",
            format!(
                "K = {k} is outside {MIN_VEHICLES}..={MAX_VEHICLES} (LV plus 1 to 9 followers)"
            ),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formations_follow_the_spec() {
        let s = Scenario::s1(4).unwrap();
        assert_eq!(s.initial[3], [-30.0, 0.0, 0.0, 15.0]);
        assert_eq!(s.initial[2][1], 7.4);
        s.validate().unwrap();
        Scenario::s2(8).unwrap().validate().unwrap();
        assert_eq!(Scenario::s2(4).unwrap().forbidden_regions().len(), 2);
    }

    #[test]
    fn bad_inputs_are_named() {
        for k in [0, 1, 11] {
            let e = Scenario::s1(k).unwrap_err().to_string();
            assert!(e.contains("vehicles") && e.contains("2..=10"), "{e}");
        }
        let e = Scenario::by_name("s3", 4).unwrap_err().to_string();
        assert!(e.contains("scenario") && e.contains("s3"), "{e}");
        let e = "fog".parse::<Weather>().unwrap_err().to_string();
        assert!(e.contains("weather"), "{e}");
    }

    #[test]
    fn all_lanes_blocked_is_infeasible() {
        let mut s = Scenario::s1(4).unwrap();
        s.obstacles = vec![Polygon::rect(60.0, 100.0, -1.85, 9.25)];
        let e = s.validate().unwrap_err();
        assert!(matches!(e, PlatoonError::Infeasible(_)), "{e}");
        // Two obstacles leaving a 1.5 m gap (narrower than a car) are also blocked.
        s.obstacles = vec![
            Polygon::rect(60.0, 100.0, 0.5, 9.25),
            Polygon::rect(60.0, 100.0, -1.85, -1.0),
        ];
        assert!(matches!(s.validate(), Err(PlatoonError::Infeasible(_))));
        // Far beyond reach: fine.
        s.obstacles = vec![Polygon::rect(600.0, 700.0, -1.85, 9.25)];
        s.validate().unwrap();
    }

    #[test]
    fn rain_threshold_is_above_the_box_at_these_speeds() {
        let r = RainModel::default();
        assert!((r.a_thres(15.0) - 9.81 * (0.9458 - 0.0057 * 15.0 - 0.216)).abs() < 1e-12);
        assert!(r.a_thres(19.0) > 4.0);
    }
}
