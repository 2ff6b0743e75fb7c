//! `rsma-plot`: the few chart shapes rsma-iov draws, over `plotters`.
//!
//! Every figure is written twice, as `<stem>.png` and `<stem>.svg`, from one description:
//! a [`LineChart`] (several named series on shared axes, linear or logarithmic y) or a
//! [`Scene`] (a 2-D top view of polygons and poly-lines with equal-ish axes, for road
//! layouts and vehicle footprints). The DejaVu Sans font is embedded in the binary
//! (`assets/fonts/DejaVuSans.ttf`, Bitstream Vera licence), so nothing depends on the
//! fonts of the machine that runs the job.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// Errors of the plotting layer: the figure that failed and why.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("figure '{figure}': {reason}")]
    Draw { figure: String, reason: String },
    #[error("figure '{figure}': no finite data to plot")]
    Empty { figure: String },
    #[error("could not create directory {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

const FONT_FAMILY: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

fn ensure_font() {
    static REGISTERED: OnceLock<()> = OnceLock::new();
    REGISTERED.get_or_init(|| {
        // A failure here would only mean the embedded TTF is corrupt, which the tests catch.
        let _ = plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_BYTES);
    });
}

/// An RGB colour; [`palette`] gives a qualitative sequence for series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    pub const BLACK: Rgb = Rgb(0, 0, 0);
    pub const GREY: Rgb = Rgb(128, 128, 128);
    fn to_plotters(self) -> RGBColor {
        RGBColor(self.0, self.1, self.2)
    }
}

/// The i-th colour of the Tableau-10 palette (cycles).
pub fn palette(i: usize) -> Rgb {
    const P: [Rgb; 10] = [
        Rgb(31, 119, 180),
        Rgb(255, 127, 14),
        Rgb(44, 160, 44),
        Rgb(214, 39, 40),
        Rgb(148, 103, 189),
        Rgb(140, 86, 75),
        Rgb(227, 119, 194),
        Rgb(127, 127, 127),
        Rgb(188, 189, 34),
        Rgb(23, 190, 207),
    ];
    P[i % P.len()]
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mark {
    #[default]
    Line,
    Points,
    LinePoints,
}

/// One named series of (x, y) points.
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub color: Option<Rgb>,
    pub mark: Mark,
}

impl Series {
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            color: None,
            mark: Mark::Line,
        }
    }
    pub fn mark(mut self, mark: Mark) -> Self {
        self.mark = mark;
        self
    }
    pub fn color(mut self, color: Rgb) -> Self {
        self.color = Some(color);
        self
    }
}

/// Several series on shared axes.
#[derive(Debug, Clone)]
pub struct LineChart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Fixed x range; from the data when `None`.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range; from the data (with a margin) when `None`.
    pub y_range: Option<(f64, f64)>,
    /// Logarithmic y axis (non-positive values are dropped).
    pub log_y: bool,
    pub size: (u32, u32),
}

impl LineChart {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            x_range: None,
            y_range: None,
            log_y: false,
            size: (900, 600),
        }
    }
    pub fn series(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }
    pub fn log_y(mut self, on: bool) -> Self {
        self.log_y = on;
        self
    }
    pub fn x_range(mut self, lo: f64, hi: f64) -> Self {
        self.x_range = Some((lo, hi));
        self
    }
    pub fn y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }

    /// Writes `<stem>.png` and `<stem>.svg`; returns both paths.
    pub fn save(&self, stem: &Path) -> Result<Vec<PathBuf>, PlotError> {
        ensure_font();
        let (png, svg) = output_paths(stem)?;
        let ranges = self.ranges()?;
        self.draw(
            BitMapBackend::new(&png, self.size).into_drawing_area(),
            ranges.clone(),
        )?;
        self.draw(SVGBackend::new(&svg, self.size).into_drawing_area(), ranges)?;
        Ok(vec![png, svg])
    }

    fn finite_points(&self, s: &Series) -> Vec<(f64, f64)> {
        s.points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite() && (!self.log_y || *y > 0.0))
            .collect()
    }

    fn ranges(&self) -> Result<(Range<f64>, Range<f64>), PlotError> {
        let pts: Vec<(f64, f64)> = self
            .series
            .iter()
            .flat_map(|s| self.finite_points(s))
            .collect();
        if pts.is_empty() && (self.x_range.is_none() || self.y_range.is_none()) {
            return Err(PlotError::Empty {
                figure: self.title.clone(),
            });
        }
        let (x0, x1) = self
            .x_range
            .unwrap_or_else(|| padded(pts.iter().map(|p| p.0), 0.0, false));
        let (y0, y1) = self
            .y_range
            .unwrap_or_else(|| padded(pts.iter().map(|p| p.1), 0.05, self.log_y));
        Ok((x0..x1, y0..y1))
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
        (xr, yr): (Range<f64>, Range<f64>),
    ) -> Result<(), PlotError> {
        let fail = |e: String| PlotError::Draw {
            figure: self.title.clone(),
            reason: e,
        };
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        let mut builder = ChartBuilder::on(&root);
        builder
            .caption(&self.title, (FONT_FAMILY, 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(75);
        if self.log_y {
            let mut chart = builder
                .build_cartesian_2d(xr, yr.log_scale())
                .map_err(|e| fail(e.to_string()))?;
            self.draw_body(&mut chart).map_err(fail)?;
        } else {
            let mut chart = builder
                .build_cartesian_2d(xr, yr)
                .map_err(|e| fail(e.to_string()))?;
            self.draw_body(&mut chart).map_err(fail)?;
        }
        root.present().map_err(|e| fail(e.to_string()))
    }

    fn draw_body<'a, DB: DrawingBackend + 'a, Y>(
        &self,
        chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>,
    ) -> Result<(), String>
    where
        Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
    {
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style((FONT_FAMILY, 15))
            .axis_desc_style((FONT_FAMILY, 17))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| e.to_string())?;
        let mut any_named = false;
        for (i, s) in self.series.iter().enumerate() {
            let color = s.color.unwrap_or_else(|| palette(i)).to_plotters();
            let pts = self.finite_points(s);
            let style = ShapeStyle::from(&color).stroke_width(2);
            let legend = move |(x, y): (i32, i32)| {
                PathElement::new(
                    vec![(x, y), (x + 22, y)],
                    ShapeStyle::from(&color).stroke_width(2),
                )
            };
            match s.mark {
                Mark::Line | Mark::LinePoints => {
                    let anno = chart
                        .draw_series(LineSeries::new(pts.clone(), style))
                        .map_err(|e| e.to_string())?;
                    if !s.name.is_empty() {
                        anno.label(s.name.as_str()).legend(legend);
                        any_named = true;
                    }
                }
                Mark::Points => {}
            }
            if matches!(s.mark, Mark::Points | Mark::LinePoints) {
                let anno = chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
                    .map_err(|e| e.to_string())?;
                if s.mark == Mark::Points && !s.name.is_empty() {
                    anno.label(s.name.as_str())
                        .legend(move |(x, y)| Circle::new((x + 11, y), 3, color.filled()));
                    any_named = true;
                }
            }
        }
        if any_named {
            chart
                .configure_series_labels()
                .label_font((FONT_FAMILY, 15))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }
}

/// A shape of a [`Scene`].
#[derive(Debug, Clone)]
pub enum Shape {
    /// A closed polygon, optionally filled (with transparency `fill_alpha`).
    Polygon {
        points: Vec<(f64, f64)>,
        stroke: Rgb,
        fill: Option<Rgb>,
        fill_alpha: f64,
    },
    /// An open poly-line; `dashed` draws lane markings.
    Polyline {
        points: Vec<(f64, f64)>,
        color: Rgb,
        width: u32,
        dashed: bool,
    },
    /// A text label anchored at a point.
    Label { at: (f64, f64), text: String },
}

/// A 2-D top view (road, obstacles, vehicle footprints, paths).
#[derive(Debug, Clone)]
pub struct Scene {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    pub shapes: Vec<Shape>,
    /// Named legend entries (colour, name), drawn as short lines.
    pub legend: Vec<(Rgb, String)>,
    pub size: (u32, u32),
}

impl Scene {
    pub fn new(title: impl Into<String>, x_range: (f64, f64), y_range: (f64, f64)) -> Self {
        Self {
            title: title.into(),
            x_label: "x [m]".into(),
            y_label: "y [m]".into(),
            x_range,
            y_range,
            shapes: Vec::new(),
            legend: Vec::new(),
            size: (1400, 420),
        }
    }
    pub fn shape(mut self, s: Shape) -> Self {
        self.shapes.push(s);
        self
    }
    pub fn push(&mut self, s: Shape) {
        self.shapes.push(s);
    }

    /// Writes `<stem>.png` and `<stem>.svg`; returns both paths.
    pub fn save(&self, stem: &Path) -> Result<Vec<PathBuf>, PlotError> {
        ensure_font();
        let (png, svg) = output_paths(stem)?;
        self.draw(BitMapBackend::new(&png, self.size).into_drawing_area())?;
        self.draw(SVGBackend::new(&svg, self.size).into_drawing_area())?;
        Ok(vec![png, svg])
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), PlotError> {
        let fail = |e: String| PlotError::Draw {
            figure: self.title.clone(),
            reason: e,
        };
        let (x0, x1) = self.x_range;
        let (y0, y1) = self.y_range;
        if !(x0 < x1
            && y0 < y1
            && x0.is_finite()
            && x1.is_finite()
            && y0.is_finite()
            && y1.is_finite())
        {
            return Err(fail(format!(
                "empty or non-finite range x {x0}..{x1}, y {y0}..{y1}"
            )));
        }
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, (FONT_FAMILY, 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| fail(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style((FONT_FAMILY, 14))
            .axis_desc_style((FONT_FAMILY, 16))
            .disable_mesh()
            .draw()
            .map_err(|e| fail(e.to_string()))?;
        for shape in &self.shapes {
            match shape {
                Shape::Polygon {
                    points,
                    stroke,
                    fill,
                    fill_alpha,
                } => {
                    if let Some(f) = fill {
                        chart
                            .draw_series(std::iter::once(Polygon::new(
                                points.clone(),
                                f.to_plotters().mix(*fill_alpha).filled(),
                            )))
                            .map_err(|e| fail(e.to_string()))?;
                    }
                    let mut closed = points.clone();
                    if let Some(&first) = points.first() {
                        closed.push(first);
                    }
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            closed,
                            stroke.to_plotters(),
                        )))
                        .map_err(|e| fail(e.to_string()))?;
                }
                Shape::Polyline {
                    points,
                    color,
                    width,
                    dashed,
                } => {
                    let style = ShapeStyle::from(&color.to_plotters()).stroke_width(*width);
                    if *dashed {
                        chart
                            .draw_series(DashedLineSeries::new(points.clone(), 10, 8, style))
                            .map_err(|e| fail(e.to_string()))?;
                    } else {
                        chart
                            .draw_series(LineSeries::new(points.clone(), style))
                            .map_err(|e| fail(e.to_string()))?;
                    }
                }
                Shape::Label { at, text } => {
                    chart
                        .draw_series(std::iter::once(Text::new(
                            text.clone(),
                            *at,
                            (FONT_FAMILY, 14).into_font(),
                        )))
                        .map_err(|e| fail(e.to_string()))?;
                }
            }
        }
        if !self.legend.is_empty() {
            for (color, name) in &self.legend {
                let c = color.to_plotters();
                chart
                    .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                    .map_err(|e| fail(e.to_string()))?
                    .label(name.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(
                            vec![(x, y), (x + 22, y)],
                            ShapeStyle::from(&c).stroke_width(3),
                        )
                    });
            }
            chart
                .configure_series_labels()
                .label_font((FONT_FAMILY, 14))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(|e| fail(e.to_string()))?;
        }
        root.present().map_err(|e| fail(e.to_string()))
    }
}

/// The corners of a `length` x `width` rectangle centred at (x, y) with heading `phi`
/// (counter-clockwise from +x), in counter-clockwise order.
pub fn rectangle(x: f64, y: f64, phi: f64, length: f64, width: f64) -> Vec<(f64, f64)> {
    let (s, c) = phi.sin_cos();
    [(0.5, 0.5), (-0.5, 0.5), (-0.5, -0.5), (0.5, -0.5)]
        .iter()
        .map(|(a, b)| {
            let (dx, dy) = (a * length, b * width);
            (x + c * dx - s * dy, y + s * dx + c * dy)
        })
        .collect()
}

fn output_paths(stem: &Path) -> Result<(PathBuf, PathBuf), PlotError> {
    if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| PlotError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    // Appended, not `with_extension`: a stem such as "latency_eps-0.05" has no extension.
    let with = |ext: &str| {
        let mut s = stem.as_os_str().to_owned();
        s.push(ext);
        PathBuf::from(s)
    };
    Ok((with(".png"), with(".svg")))
}

/// Data range with a relative margin; a degenerate range is widened so that plotters
/// always gets a non-empty axis.
fn padded(values: impl Iterator<Item = f64>, margin: f64, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() || !hi.is_finite() {
        return if log { (0.1, 10.0) } else { (0.0, 1.0) };
    }
    if log {
        if hi <= lo * 1.0001 {
            return (lo / 2.0, hi * 2.0);
        }
        return (lo / 1.5, hi * 1.5);
    }
    if hi - lo <= f64::EPSILON * (1.0 + lo.abs().max(hi.abs())) {
        let w = if lo == 0.0 { 1.0 } else { 0.05 * lo.abs() };
        lo -= w;
        hi += w;
        return (lo, hi);
    }
    let pad = margin * (hi - lo);
    (lo - pad, hi + pad)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let dir = std::env::var_os("RSMA_PLOT_TEST_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| {
                std::env::temp_dir().join(format!("rsma-plot-test-{}", std::process::id()))
            });
        dir.join(name)
    }

    #[test]
    fn line_chart_writes_png_and_svg_with_text() {
        let stem = tmp("line");
        let chart = LineChart::new("Sum rate", "t [s]", "rate [Mbit/s]")
            .series(Series::new(
                "rsma",
                vec![(0.0, 1.0), (1.0, 2.0), (2.0, 1.5)],
            ))
            .series(Series::new("mulp", vec![(0.0, 0.5), (1.0, 1.0)]).mark(Mark::LinePoints));
        let paths = chart.save(&stem).expect("chart renders");
        let png = std::fs::read(&paths[0]).expect("png written");
        assert_eq!(&png[1..4], b"PNG");
        let svg = std::fs::read_to_string(&paths[1]).expect("svg written");
        assert!(svg.contains("Sum rate") && svg.contains("rsma") && svg.contains("mulp"));
    }

    #[test]
    fn log_chart_drops_non_positive_values() {
        let chart = LineChart::new("gap", "iteration", "gap")
            .log_y(true)
            .series(Series::new("g", vec![(1.0, 1.0), (2.0, 1e-3), (3.0, 0.0)]));
        let (_, yr) = chart.ranges().expect("ranges");
        assert!(yr.start > 0.0 && yr.start < 1e-3 && yr.end > 1.0);
        chart.save(&tmp("log")).expect("log chart renders");
    }

    #[test]
    fn a_dot_in_the_stem_is_kept() {
        let chart =
            LineChart::new("eps", "x", "y").series(Series::new("a", vec![(0.0, 1.0), (1.0, 2.0)]));
        let paths = chart.save(&tmp("fixed-0.05")).expect("renders");
        assert!(
            paths[0].to_string_lossy().ends_with("fixed-0.05.png"),
            "{paths:?}"
        );
        assert!(
            paths[1].to_string_lossy().ends_with("fixed-0.05.svg"),
            "{paths:?}"
        );
    }

    #[test]
    fn empty_chart_is_an_error_not_a_panic() {
        let chart =
            LineChart::new("nothing", "x", "y").series(Series::new("nan", vec![(f64::NAN, 1.0)]));
        assert!(matches!(
            chart.save(&tmp("empty")),
            Err(PlotError::Empty { .. })
        ));
    }

    #[test]
    fn rectangle_corners_are_rotated_about_the_centre() {
        let r = rectangle(1.0, 2.0, std::f64::consts::FRAC_PI_2, 4.0, 2.0);
        // Heading +90 deg: the length now runs along +y.
        let (xs, ys): (Vec<f64>, Vec<f64>) = r.iter().copied().unzip();
        let span = |v: &[f64]| {
            v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
        };
        assert!((span(&xs) - 2.0).abs() < 1e-12 && (span(&ys) - 4.0).abs() < 1e-12);
        let cx: f64 = xs.iter().sum::<f64>() / 4.0;
        let cy: f64 = ys.iter().sum::<f64>() / 4.0;
        assert!((cx - 1.0).abs() < 1e-12 && (cy - 2.0).abs() < 1e-12);
    }

    #[test]
    fn scene_renders_polygons_lines_and_labels() {
        let mut scene = Scene::new("S1", (-40.0, 120.0), (-2.0, 10.0));
        scene.push(Shape::Polygon {
            points: vec![(60.0, 1.85), (100.0, 1.85), (100.0, 9.25), (60.0, 9.25)],
            stroke: Rgb::BLACK,
            fill: Some(Rgb::GREY),
            fill_alpha: 0.5,
        });
        scene.push(Shape::Polyline {
            points: vec![(-40.0, 1.85), (120.0, 1.85)],
            color: Rgb::GREY,
            width: 1,
            dashed: true,
        });
        scene.push(Shape::Label {
            at: (0.0, 0.0),
            text: "LV".into(),
        });
        scene.legend.push((palette(0), "vehicle 0".into()));
        let paths = scene.save(&tmp("scene")).expect("scene renders");
        let svg = std::fs::read_to_string(&paths[1]).expect("svg");
        assert!(svg.contains("LV") && svg.contains("vehicle 0"));
        let bad = Scene::new("bad", (1.0, 1.0), (0.0, 1.0));
        assert!(bad.save(&tmp("bad")).is_err());
    }
}
