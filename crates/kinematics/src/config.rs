//! Robot model files: the TOML files under `config/robots/` typed twice (STYLE.md point 5) —
//! first as the raw file (serde, `deny_unknown_fields`, the unit in every field name), then
//! validated into the models the core accepts, [`HexapodModel`] and [`SerialModel`].
//!
//! Every refusal is a [`ConfigError`] that names the file, the line and column (from toml's
//! spans, for syntax and schema errors as well as for the semantic checks done here) and the
//! field path, e.g. `config/robots/x.toml:12:16: field 'limits.stroke_min_m': must be > 0 (got
//! -0.1)`.
//!
//! What this module may not do: its contact with the outside world (beside the URDF loader's
//! `SerialModel::from_urdf_file` in `crate::urdf`) is exactly one call, [`load_robot`], which
//! reads the robot file and, for `kind = "urdf"`, the URDF file it names (relative to the robot
//! file). [`parse_robot`] is pure (it refuses `kind = "urdf"`: that needs the URDF file).
//! Nothing here runs in the real-time loop: it allocates freely and is meant for start-up.
//!
//! # Units
//!
//! Every numeric field ends in its unit. Lengths are in metres only (`_m`, `_m_s`, `_m_s2`):
//! there are no millimetre fields, so `stroke_min_mm` is an unknown field and is refused.
//! Every angle can be given in degrees or in radians, and the field name says which
//! (`_deg`/`_rad`, `_deg_s`/`_rad_s`, `_deg_s2`/`_rad_s2`); give exactly one of the two.
//! Integers are accepted where a number is expected (`alpha_deg = [0, 90, ...]`).
//!
//! # File format (short)
//!
//! ```toml
//! [robot]
//! name = "hexapod_icinco2021"
//! description = "free text"          # optional
//! kind = "hexapod_6ups"              # or "serial_6r", "urdf"
//!
//! # --- kind = "hexapod_6ups" ------------------------------------------------------------
//! [geometry]                         # either parametric (DESIGN.md §3) ...
//! base_radius_m = 0.6
//! platform_radius_m = 0.2
//! platform_pair_distance_m = 0.1
//! base_angle_offset_deg = 0.0        # optional: turns the whole base pattern (points + frames)
//! platform_angle_offset_deg = 0.0    # optional: the same for the platform pattern
//! # ... or by the 12 joint points of a calibrated machine (exactly six legs, in leg order):
//! # [[geometry.legs]]
//! # base_point_m = [0.6, 0.0, 0.0]           # A_i in the base frame
//! # platform_point_m = [0.2, -0.05, 0.0]     # B_i in the platform frame
//! # base_frame_cardan_deg = [0, 0, 90]       # optional, R = Rx·Ry·Rz; z = first U-joint axis
//! # platform_frame_cardan_deg = [0, 0, 90]   # optional coupling-frame orientation
//!
//! [leg_chain]                        # optional; only the supported 6-UPS chain is accepted
//! mdh_alpha_deg = [0, 90, 90, 0, 90, 90]
//!
//! [limits]
//! stroke_min_m = 0.6
//! stroke_max_m = 1.2
//! stroke_qd_max_m_s = 2.0
//! stroke_qdd_max_m_s2 = 20.0
//! passive_qd_max_deg_s = 45.0        # or passive_qd_max_rad_s
//! passive_qdd_max_rad_s2 = 20.0      # or passive_qdd_max_deg_s2
//! # universal_q_max_deg, spherical_q_max_deg (or _rad): optional, none if absent
//! # universal_deflection_max_deg, spherical_deflection_max_deg (or _rad): optional tilt limits
//! #   of the middle angles q2, q5 from 90° (the joints' centre): q in [90 - d, 90 + d] deg; the
//! #   joint models are singular at 0 and 180 deg (see HexapodLimits)
//! # spherical_joint = "ball"         # optional, default "ball": the passive limits bound the
//! #   spherical joints' angular velocity and acceleration |w|, |a| (no pins; see `ball`);
//! #   "gimbal": each of the three angles' rates, as for pins in series
//!
//! # --- kind = "serial_6r" ---------------------------------------------------------------
//! [dh]
//! convention = "standard"            # or "modified" (Craig)
//! a_m = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]
//! alpha_deg = [90, 0, 0, 90, -90, 0]                  # or alpha_rad
//! d_m = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]
//! theta_offset_deg = [0, 0, 0, 0, 0, 0]               # optional (or theta_offset_rad)
//! [base]                             # optional: first DH frame in the robot base frame
//! position_m = [0, 0, 0]
//! cardan_deg = [0, 0, 0]             # or cardan_rad
//! [tool]                             # optional: tool frame in the flange frame, as [base]
//! [limits]                           # per joint, six values each
//! q_min_deg = [...]                  # or q_min_rad; likewise q_max_*
//! qd_max_deg_s = [...]               # or qd_max_rad_s
//! qdd_max_deg_s2 = [...]             # or qdd_max_rad_s2
//!
//! # --- kind = "urdf": a 6R arm from a URDF (crate::urdf) ------------------------------------
//! [urdf]
//! file = "ur5.urdf"                  # relative to this robot file
//! base_link = "base_link"            # robot base frame
//! tip_link = "tool0"                 # flange; [tool] is given in its frame
//! [tool]                             # optional, as for serial_6r
//! [limits]                           # URDF has no acceleration limits: six values
//! qdd_max_deg_s2 = [...]             # or qdd_max_rad_s2 (q and q̇ limits come from the URDF)
//!
//! # --- every kind --------------------------------------------------------------------------
//! [mounting]                         # optional, informational only
//! upside_down = false                # world placement; poses x stay in the base frame
//! ```
//!
//! In the explicit-points form, a frame whose angles are omitted gets Rz(90° + azimuth of its
//! point): z up, x tangential, as in the parametric model for the base joints.

use core::fmt;
use core::ops::Range;
use std::f64::consts::PI;
use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use toml::de::{DeTable, DeValue};
use toml::Spanned;

use crate::hexapod::{HexapodLimits, HexapodModel, SphericalJoint, N_LEGS};
use crate::rotation::{cardan_xyz_to_matrix, rot_z};
use crate::serial::{DhConvention, SerialLimits, SerialModel, N_JOINTS};

/// The modified-DH twists α of the supported 6-UPS leg chain (universal, prismatic along z3,
/// spherical), rad. A file may restate them in `[leg_chain]`; any other chain is refused.
pub const UPS_LEG_MDH_ALPHA_RAD: [f64; 6] = [0.0, PI / 2.0, PI / 2.0, 0.0, PI / 2.0, PI / 2.0];

/// Two joint points closer than this are taken as coincident, m.
pub const COINCIDENT_POINT_TOL_M: f64 = 1e-6;

const DEG: f64 = PI / 180.0;
const KIND_HEXAPOD: &str = "hexapod_6ups";
const KIND_SERIAL: &str = "serial_6r";
const KIND_URDF: &str = "urdf";

// ------------------------------------------------------------------------------------------
// Public API
// ------------------------------------------------------------------------------------------

/// A validated robot model. The daemon picks the concrete robot once at start-up.
// The variants differ in size (the hexapod is ~1.2 kB); a model is built once at start-up and
// then copied into the controller, so boxing would only add an indirection.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RobotModel {
    /// A 6-UPS hexapod (`kind = "hexapod_6ups"`).
    Hexapod(HexapodModel),
    /// A 6R serial arm given by a DH or modified-DH table (`kind = "serial_6r"`).
    Serial(SerialModel),
}

impl RobotModel {
    /// The hexapod model, if this is one.
    pub fn as_hexapod(&self) -> Option<&HexapodModel> {
        match self {
            Self::Hexapod(m) => Some(m),
            Self::Serial(_) => None,
        }
    }

    /// The serial-arm model, if this is one.
    pub fn as_serial(&self) -> Option<&SerialModel> {
        match self {
            Self::Serial(m) => Some(m),
            Self::Hexapod(_) => None,
        }
    }
}

/// Informational placement of the robot in the world. It does not change the model: task and
/// pose coordinates stay in the robot's base frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Mounting {
    /// The robot hangs upside down (e.g. the hexapod of the paper's Sec. 6.2).
    pub upside_down: bool,
}

/// A robot file, validated: name, description and the model.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotSpec {
    /// `robot.name` (non-empty).
    pub name: String,
    /// `robot.description` (empty if absent).
    pub description: String,
    /// The validated model.
    pub model: RobotModel,
    /// `[mounting]` (defaults if absent).
    pub mounting: Mounting,
}

/// What kind of failure a [`ConfigError`] reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigErrorKind {
    /// The file could not be read ([`load_robot`] only); no line or column.
    Io,
    /// Not valid TOML.
    Syntax,
    /// Valid TOML, but not the robot-file schema: unknown or missing field, wrong type or
    /// array length, unknown enum value.
    Schema,
    /// Schema-conformant, but the values are refused (non-finite, non-positive, min ≥ max,
    /// coincident joint points, unsupported leg chain, ...).
    Invalid,
}

/// Why a robot file was refused, with its position.
///
/// Displays as `file:line:column: field 'path': message` (the field part is left out when the
/// error has no field, line and column when it has no position).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConfigError {
    /// The failure class.
    pub kind: ConfigErrorKind,
    /// The file name as passed to [`parse_robot`] or [`load_robot`].
    pub file: String,
    /// 1-based line; 0 when there is no position (I/O errors).
    pub line: usize,
    /// 1-based column in characters; 0 when there is no position.
    pub column: usize,
    /// Dotted field path, array indices 0-based, e.g. `geometry.legs[3].base_point_m`; empty
    /// when the error is not about one field (syntax errors, I/O).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:", self.file)?;
        if self.line > 0 {
            write!(f, "{}:{}:", self.line, self.column)?;
        }
        if !self.field.is_empty() {
            write!(f, " field '{}':", self.field)?;
        }
        write!(f, " {}", self.message)
    }
}

impl std::error::Error for ConfigError {}

/// Parses and validates a robot file. `file_name` is used only in error messages. Pure: no I/O
/// (a `kind = "urdf"` file is refused here: use [`load_robot`]).
pub fn parse_robot(text: &str, file_name: &str) -> Result<RobotSpec, ConfigError> {
    parse_robot_in(text, file_name, None)
}

/// [`parse_robot`]; `dir` is the robot file's directory, where a `kind = "urdf"` file's URDF is
/// read from (None: refused).
pub fn parse_robot_in(
    text: &str,
    file_name: &str,
    dir: Option<&Path>,
) -> Result<RobotSpec, ConfigError> {
    let ctx = Ctx {
        text,
        file: file_name,
    };
    // Parsed first only to tell syntax errors from schema errors and to map the spans of
    // serde's errors back to field paths.
    let tree = DeTable::parse(text).map_err(|e| ctx.syntax_error(&e))?;
    let probe: Probe = toml::from_str(text).map_err(|e| ctx.schema_error(&e, tree.get_ref()))?;
    let robot = probe.robot.ok_or_else(|| {
        ctx.err(
            ConfigErrorKind::Schema,
            0..0,
            "robot",
            "required table is missing",
        )
    })?;
    let kind = robot.get_ref().kind.as_ref().ok_or_else(|| {
        ctx.err(
            ConfigErrorKind::Schema,
            robot.span(),
            "robot.kind",
            format!(
                "required field is missing (`{KIND_HEXAPOD}`, `{KIND_SERIAL}` or `{KIND_URDF}`)"
            ),
        )
    })?;
    match kind.get_ref().as_str() {
        KIND_HEXAPOD => {
            let raw: RawHexapodFile =
                toml::from_str(text).map_err(|e| ctx.schema_error(&e, tree.get_ref()))?;
            raw.validate(&ctx)
        }
        KIND_SERIAL => {
            let raw: RawSerialFile =
                toml::from_str(text).map_err(|e| ctx.schema_error(&e, tree.get_ref()))?;
            raw.validate(&ctx)
        }
        KIND_URDF => {
            let raw: RawUrdfFile =
                toml::from_str(text).map_err(|e| ctx.schema_error(&e, tree.get_ref()))?;
            raw.validate(&ctx, dir)
        }
        other => Err(ctx.err(
            ConfigErrorKind::Schema,
            kind.span(),
            "robot.kind",
            format!(
                "unknown robot kind `{other}`, expected `{KIND_HEXAPOD}`, `{KIND_SERIAL}` or `{KIND_URDF}`"
            ),
        )),
    }
}

/// Reads `path` and parses it with [`parse_robot`]. This is the crate's I/O for robot files (the
/// URDF loader has its own): one `std::fs::read_to_string`, at start-up, never in the real-time
/// loop.
pub fn load_robot(path: &Path) -> Result<RobotSpec, ConfigError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
        kind: ConfigErrorKind::Io,
        file: file.clone(),
        line: 0,
        column: 0,
        field: String::new(),
        message: format!("cannot read robot file: {e}"),
    })?;
    parse_robot_in(&text, &file, Some(path.parent().unwrap_or(Path::new("."))))
}

// ------------------------------------------------------------------------------------------
// Raw file (first typing)
// ------------------------------------------------------------------------------------------

type SF = Spanned<f64>;
type SArr<const N: usize> = [Spanned<f64>; N];

/// Lenient first look: only `robot.kind`, to pick the schema.
#[derive(Deserialize)]
struct Probe {
    robot: Option<Spanned<ProbeRobot>>,
}

#[derive(Deserialize)]
struct ProbeRobot {
    kind: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    name: Spanned<String>,
    #[serde(default)]
    description: String,
    #[allow(dead_code)] // checked by the probe
    kind: String,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawMounting {
    #[serde(default)]
    upside_down: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHexapodFile {
    robot: RawRobot,
    geometry: Spanned<RawHexGeometry>,
    leg_chain: Option<RawLegChain>,
    limits: Spanned<RawHexLimits>,
    mounting: Option<RawMounting>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHexGeometry {
    base_radius_m: Option<SF>,
    platform_radius_m: Option<SF>,
    platform_pair_distance_m: Option<SF>,
    base_angle_offset_deg: Option<SF>,
    base_angle_offset_rad: Option<SF>,
    platform_angle_offset_deg: Option<SF>,
    platform_angle_offset_rad: Option<SF>,
    legs: Option<Spanned<Vec<Spanned<RawLeg>>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLeg {
    base_point_m: SArr<3>,
    platform_point_m: SArr<3>,
    base_frame_cardan_deg: Option<SArr<3>>,
    base_frame_cardan_rad: Option<SArr<3>>,
    platform_frame_cardan_deg: Option<SArr<3>>,
    platform_frame_cardan_rad: Option<SArr<3>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLegChain {
    mdh_alpha_deg: Option<SArr<6>>,
    mdh_alpha_rad: Option<SArr<6>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHexLimits {
    stroke_min_m: SF,
    stroke_max_m: SF,
    stroke_qd_max_m_s: SF,
    stroke_qdd_max_m_s2: SF,
    passive_qd_max_deg_s: Option<SF>,
    passive_qd_max_rad_s: Option<SF>,
    passive_qdd_max_deg_s2: Option<SF>,
    passive_qdd_max_rad_s2: Option<SF>,
    universal_q_max_deg: Option<SF>,
    universal_q_max_rad: Option<SF>,
    spherical_q_max_deg: Option<SF>,
    spherical_q_max_rad: Option<SF>,
    universal_deflection_max_deg: Option<SF>,
    universal_deflection_max_rad: Option<SF>,
    spherical_deflection_max_deg: Option<SF>,
    spherical_deflection_max_rad: Option<SF>,
    spherical_joint: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSerialFile {
    robot: RawRobot,
    dh: Spanned<RawDh>,
    base: Option<Spanned<RawFrame>>,
    tool: Option<Spanned<RawFrame>>,
    limits: Spanned<RawSerialLimits>,
    mounting: Option<RawMounting>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawUrdfFile {
    robot: RawRobot,
    urdf: Spanned<RawUrdf>,
    tool: Option<Spanned<RawFrame>>,
    limits: Spanned<RawUrdfLimits>,
    mounting: Option<RawMounting>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawUrdf {
    file: Spanned<String>,
    base_link: Spanned<String>,
    tip_link: Spanned<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawUrdfLimits {
    qdd_max_deg_s2: Option<SArr<6>>,
    qdd_max_rad_s2: Option<SArr<6>>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum RawConvention {
    Standard,
    Modified,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDh {
    convention: RawConvention,
    a_m: SArr<6>,
    alpha_deg: Option<SArr<6>>,
    alpha_rad: Option<SArr<6>>,
    d_m: SArr<6>,
    theta_offset_deg: Option<SArr<6>>,
    theta_offset_rad: Option<SArr<6>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFrame {
    position_m: Option<SArr<3>>,
    cardan_deg: Option<SArr<3>>,
    cardan_rad: Option<SArr<3>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSerialLimits {
    q_min_deg: Option<SArr<6>>,
    q_min_rad: Option<SArr<6>>,
    q_max_deg: Option<SArr<6>>,
    q_max_rad: Option<SArr<6>>,
    qd_max_deg_s: Option<SArr<6>>,
    qd_max_rad_s: Option<SArr<6>>,
    qdd_max_deg_s2: Option<SArr<6>>,
    qdd_max_rad_s2: Option<SArr<6>>,
}

// ------------------------------------------------------------------------------------------
// Errors and positions
// ------------------------------------------------------------------------------------------

struct Ctx<'a> {
    text: &'a str,
    file: &'a str,
}

impl Ctx<'_> {
    /// 1-based line and column (in characters) of a byte offset.
    fn line_col(&self, offset: usize) -> (usize, usize) {
        let mut offset = offset.min(self.text.len());
        while !self.text.is_char_boundary(offset) {
            offset -= 1;
        }
        let before = &self.text[..offset];
        let line = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        (line, before[line_start..].chars().count() + 1)
    }

    fn err(
        &self,
        kind: ConfigErrorKind,
        span: Range<usize>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> ConfigError {
        let (line, column) = self.line_col(span.start);
        ConfigError {
            kind,
            file: self.file.to_owned(),
            line,
            column,
            field: field.into(),
            message: message.into(),
        }
    }

    fn invalid(
        &self,
        span: Range<usize>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> ConfigError {
        self.err(ConfigErrorKind::Invalid, span, field, message)
    }

    fn syntax_error(&self, e: &toml::de::Error) -> ConfigError {
        self.err(
            ConfigErrorKind::Syntax,
            e.span().unwrap_or(0..0),
            "",
            format!("TOML syntax error: {}", e.message()),
        )
    }

    /// A serde error: its span names the key or value it is about; the tree turns that into a
    /// field path. Missing fields are reported at their table, with the field appended.
    fn schema_error(&self, e: &toml::de::Error, tree: &DeTable<'_>) -> ConfigError {
        let span = e.span().unwrap_or(0..0);
        let mut field = path_at(tree, span.start);
        let msg = e.message();
        let message = if let Some(name) = between(msg, "missing field `", "`") {
            join_path(&mut field, name);
            "required field is missing".to_owned()
        } else if let Some(name) = between(msg, "unknown field `", "`") {
            let expected = msg.split_once(", expected ").map_or("", |(_, x)| x);
            let mut m = format!("unknown field (expected {expected})");
            if let Some(hint) = unit_hint(name, expected) {
                m.push_str("; ");
                m.push_str(&hint);
            }
            m
        } else {
            msg.to_owned()
        };
        self.err(ConfigErrorKind::Schema, span, field, message)
    }
}

fn between<'m>(msg: &'m str, start: &str, end: &str) -> Option<&'m str> {
    let rest = msg.strip_prefix(start)?;
    rest.split_once(end).map(|(name, _)| name)
}

fn join_path(path: &mut String, name: &str) {
    if !path.is_empty() {
        path.push('.');
    }
    path.push_str(name);
}

/// Unit suffixes, longest first (so `_m_s2` wins over `_m`).
const UNIT_SUFFIXES: [&str; 10] = [
    "_deg_s2", "_rad_s2", "_deg_s", "_rad_s", "_m_s2", "_m_s", "_deg", "_rad", "_mm", "_m",
];

fn unit_stem(name: &str) -> Option<&str> {
    UNIT_SUFFIXES.iter().find_map(|s| name.strip_suffix(s))
}

/// For an unknown field that differs from an expected one only in its unit suffix, say so.
fn unit_hint(unknown: &str, expected: &str) -> Option<String> {
    let stem = unit_stem(unknown)?;
    let same: Vec<&str> = expected
        .split('`')
        .skip(1)
        .step_by(2)
        .filter(|cand| unit_stem(cand) == Some(stem))
        .collect();
    if same.is_empty() {
        return None;
    }
    Some(format!(
        "wrong unit? this field is spelled {}",
        same.iter()
            .map(|s| format!("`{s}`"))
            .collect::<Vec<_>>()
            .join(" or ")
    ))
}

fn contains(span: &Range<usize>, offset: usize) -> bool {
    span.start <= offset && offset < span.end
}

/// The deepest field path whose key or value span contains `offset` (empty if none).
fn path_at(tree: &DeTable<'_>, offset: usize) -> String {
    fn visit_value(
        v: &Spanned<DeValue<'_>>,
        offset: usize,
        path: &str,
        best: &mut (usize, String),
    ) {
        let depth = path.matches(['.', '[']).count() + 1;
        if contains(&v.span(), offset) && depth >= best.0 {
            *best = (depth, path.to_owned());
        }
        match v.get_ref() {
            DeValue::Table(t) => visit_table(t, offset, path, best),
            DeValue::Array(a) => {
                for (i, e) in a.iter().enumerate() {
                    visit_value(e, offset, &format!("{path}[{i}]"), best);
                }
            }
            _ => {}
        }
    }
    fn visit_table(t: &DeTable<'_>, offset: usize, prefix: &str, best: &mut (usize, String)) {
        for (k, v) in t.iter() {
            let mut path = prefix.to_owned();
            join_path(&mut path, k.get_ref());
            let depth = path.matches(['.', '[']).count() + 1;
            if contains(&k.span(), offset) && depth >= best.0 {
                best.0 = depth;
                best.1.clone_from(&path);
            }
            visit_value(v, offset, &path, best);
        }
    }
    let mut best = (0, String::new());
    visit_table(tree, offset, "", &mut best);
    best.1
}

// ------------------------------------------------------------------------------------------
// Validation helpers (second typing)
// ------------------------------------------------------------------------------------------

fn span_of<const N: usize>(a: &SArr<N>) -> Range<usize> {
    a[0].span().start..a[N - 1].span().end
}

fn finite(ctx: &Ctx<'_>, v: &SF, field: &str) -> Result<f64, ConfigError> {
    let x = *v.get_ref();
    if x.is_finite() {
        Ok(x)
    } else {
        Err(ctx.invalid(v.span(), field, format!("must be finite (got {x})")))
    }
}

fn positive(ctx: &Ctx<'_>, v: &SF, field: &str) -> Result<f64, ConfigError> {
    let x = finite(ctx, v, field)?;
    if x > 0.0 {
        Ok(x)
    } else {
        Err(ctx.invalid(v.span(), field, format!("must be > 0 (got {x})")))
    }
}

fn finite_arr<const N: usize>(
    ctx: &Ctx<'_>,
    a: &SArr<N>,
    field: &str,
    scale: f64,
) -> Result<[f64; N], ConfigError> {
    let mut out = [0.0; N];
    for (i, v) in a.iter().enumerate() {
        out[i] = finite(ctx, v, &format!("{field}[{i}]"))? * scale;
    }
    Ok(out)
}

/// One value of a field that exists as `<stem>_deg…` and `<stem>_rad…`: the one given (with
/// the factor to radians and its path), `None` if neither, an error if both.
fn pick_angle<'a, T>(
    ctx: &Ctx<'_>,
    table: &str,
    deg: (&'a Option<T>, &str),
    rad: (&'a Option<T>, &str),
    span: impl Fn(&T) -> Range<usize>,
) -> Result<Option<(&'a T, f64, String)>, ConfigError> {
    let path = |name: &str| format!("{table}.{name}");
    match (deg.0, rad.0) {
        (Some(_), Some(r)) => Err(ctx.err(
            ConfigErrorKind::Schema,
            span(r),
            path(rad.1),
            format!("give only one of `{}` and `{}`", deg.1, rad.1),
        )),
        (Some(d), None) => Ok(Some((d, DEG, path(deg.1)))),
        (None, Some(r)) => Ok(Some((r, 1.0, path(rad.1)))),
        (None, None) => Ok(None),
    }
}

fn missing(ctx: &Ctx<'_>, table_span: Range<usize>, table: &str, names: &[&str]) -> ConfigError {
    let alternatives = names
        .iter()
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(" or ");
    ctx.err(
        ConfigErrorKind::Schema,
        table_span,
        format!("{table}.{}", names[0]),
        format!("required field is missing (give {alternatives})"),
    )
}

/// A required scalar angle-unit field, in rad (or rad/s, rad/s²), > 0 and finite.
fn positive_angle(
    ctx: &Ctx<'_>,
    table: (&str, Range<usize>),
    deg: (&Option<SF>, &str),
    rad: (&Option<SF>, &str),
) -> Result<f64, ConfigError> {
    match pick_angle(ctx, table.0, deg, rad, |v| v.span())? {
        Some((v, k, path)) => Ok(positive(ctx, v, &path)? * k),
        None => Err(missing(ctx, table.1, table.0, &[deg.1, rad.1])),
    }
}

/// An optional scalar angle-unit field, in rad; `None` if absent.
fn optional_positive_angle(
    ctx: &Ctx<'_>,
    table: &str,
    deg: (&Option<SF>, &str),
    rad: (&Option<SF>, &str),
) -> Result<Option<f64>, ConfigError> {
    pick_angle(ctx, table, deg, rad, |v| v.span())?
        .map(|(v, k, path)| Ok(positive(ctx, v, &path)? * k))
        .transpose()
}

/// An optional deflection limit of a passive joint's middle angle (rad, infinite if absent):
/// positive and below 90° (at 90° the limit would include the joint model's singularity).
fn deflection(
    ctx: &Ctx<'_>,
    deg: (&Option<SF>, &str),
    rad: (&Option<SF>, &str),
) -> Result<f64, ConfigError> {
    match pick_angle(ctx, "limits", deg, rad, |v| v.span())? {
        None => Ok(f64::INFINITY),
        Some((v, k, path)) => {
            let d = positive(ctx, v, &path)? * k;
            if d < core::f64::consts::FRAC_PI_2 {
                Ok(d)
            } else {
                Err(ctx.invalid(
                    v.span(),
                    &path,
                    "must be below 90 deg (the joint model is singular at 90 deg deflection)"
                        .to_string(),
                ))
            }
        }
    }
}

/// An angle array read from a `_deg` or `_rad` field, converted to rad.
struct AngleArr<const N: usize> {
    rad: [f64; N],
    /// The field it came from, for follow-up checks.
    path: String,
    span: Range<usize>,
}

/// An angle array (deg or rad by name), every element finite; `None` if absent.
fn angle_arr<const N: usize>(
    ctx: &Ctx<'_>,
    table: &str,
    deg: (&Option<SArr<N>>, &str),
    rad: (&Option<SArr<N>>, &str),
) -> Result<Option<AngleArr<N>>, ConfigError> {
    match pick_angle(ctx, table, deg, rad, span_of)? {
        Some((a, k, path)) => Ok(Some(AngleArr {
            rad: finite_arr(ctx, a, &path, k)?,
            path,
            span: span_of(a),
        })),
        None => Ok(None),
    }
}

fn required_angle_arr<const N: usize>(
    ctx: &Ctx<'_>,
    table: (&str, Range<usize>),
    deg: (&Option<SArr<N>>, &str),
    rad: (&Option<SArr<N>>, &str),
) -> Result<AngleArr<N>, ConfigError> {
    angle_arr(ctx, table.0, deg, rad)?
        .ok_or_else(|| missing(ctx, table.1, table.0, &[deg.1, rad.1]))
}

fn validate_robot(ctx: &Ctx<'_>, r: &RawRobot) -> Result<(String, String), ConfigError> {
    let name = r.name.get_ref().trim();
    if name.is_empty() {
        return Err(ctx.invalid(r.name.span(), "robot.name", "must not be empty"));
    }
    Ok((name.to_owned(), r.description.clone()))
}

fn mounting(m: &Option<RawMounting>) -> Mounting {
    Mounting {
        upside_down: m.as_ref().is_some_and(|m| m.upside_down),
    }
}

/// Refuses two joint points closer than [`COINCIDENT_POINT_TOL_M`]; `at(k)` gives the span and
/// field path to report for point k.
fn check_distinct(
    ctx: &Ctx<'_>,
    points: &[Vector3<f64>; N_LEGS],
    what: &str,
    at: impl Fn(usize) -> (Range<usize>, String),
) -> Result<(), ConfigError> {
    for k in 1..N_LEGS {
        for i in 0..k {
            let dist = (points[k] - points[i]).norm();
            if dist < COINCIDENT_POINT_TOL_M {
                let (span, field) = at(k);
                return Err(ctx.invalid(
                    span,
                    field,
                    format!(
                        "{what} of leg {} coincides with that of leg {} (distance {dist} m, closer than {COINCIDENT_POINT_TOL_M} m)",
                        k + 1,
                        i + 1
                    ),
                ));
            }
        }
    }
    Ok(())
}

// ------------------------------------------------------------------------------------------
// Hexapod
// ------------------------------------------------------------------------------------------

impl RawHexapodFile {
    fn validate(self, ctx: &Ctx<'_>) -> Result<RobotSpec, ConfigError> {
        let (name, description) = validate_robot(ctx, &self.robot)?;
        if let Some(chain) = &self.leg_chain {
            validate_leg_chain(ctx, chain)?;
        }
        let limits = validate_hex_limits(ctx, &self.limits)?;
        let geometry_span = self.geometry.span();
        let g = self.geometry.into_inner();
        let model = match &g.legs {
            Some(legs) => {
                let parametric = [
                    (&g.base_radius_m, "base_radius_m"),
                    (&g.platform_radius_m, "platform_radius_m"),
                    (&g.platform_pair_distance_m, "platform_pair_distance_m"),
                    (&g.base_angle_offset_deg, "base_angle_offset_deg"),
                    (&g.base_angle_offset_rad, "base_angle_offset_rad"),
                    (&g.platform_angle_offset_deg, "platform_angle_offset_deg"),
                    (&g.platform_angle_offset_rad, "platform_angle_offset_rad"),
                ];
                if let Some((v, n)) = parametric
                    .iter()
                    .find_map(|(v, n)| v.as_ref().map(|v| (v, n)))
                {
                    return Err(ctx.err(
                        ConfigErrorKind::Schema,
                        v.span(),
                        format!("geometry.{n}"),
                        "not allowed together with [[geometry.legs]]: give the geometry either parametrically or by its joint points",
                    ));
                }
                explicit_hexapod(ctx, legs, limits)?
            }
            None => parametric_hexapod(ctx, &g, geometry_span.clone(), limits)?,
        };
        // Backstop: the model's own invariants (the checks above should have caught everything).
        model
            .validate()
            .map_err(|m| ctx.invalid(geometry_span, "geometry", m))?;
        Ok(RobotSpec {
            name,
            description,
            model: RobotModel::Hexapod(model),
            mounting: mounting(&self.mounting),
        })
    }
}

fn validate_leg_chain(ctx: &Ctx<'_>, chain: &RawLegChain) -> Result<(), ConfigError> {
    let Some(AngleArr {
        rad: alpha,
        path,
        span,
    }) = angle_arr(
        ctx,
        "leg_chain",
        (&chain.mdh_alpha_deg, "mdh_alpha_deg"),
        (&chain.mdh_alpha_rad, "mdh_alpha_rad"),
    )?
    else {
        return Ok(());
    };
    let same = alpha
        .iter()
        .zip(UPS_LEG_MDH_ALPHA_RAD)
        .all(|(a, b)| (a - b).abs() < 1e-9);
    if same {
        return Ok(());
    }
    let got: Vec<String> = alpha.iter().map(|a| format!("{}", a / DEG)).collect();
    Err(ctx.invalid(
        span,
        path,
        format!(
            "unsupported leg chain: a 6-UPS leg (universal, prismatic along z3, spherical) has modified-DH alpha = (0, 90, 90, 0, 90, 90) deg, got ({}) deg",
            got.join(", ")
        ),
    ))
}

fn validate_hex_limits(
    ctx: &Ctx<'_>,
    limits: &Spanned<RawHexLimits>,
) -> Result<HexapodLimits, ConfigError> {
    let t = ("limits", limits.span());
    let l = limits.get_ref();
    let stroke_min_m = positive(ctx, &l.stroke_min_m, "limits.stroke_min_m")?;
    let stroke_max_m = positive(ctx, &l.stroke_max_m, "limits.stroke_max_m")?;
    if stroke_min_m >= stroke_max_m {
        return Err(ctx.invalid(
            l.stroke_min_m.span(),
            "limits.stroke_min_m",
            format!("must be < limits.stroke_max_m = {stroke_max_m} (got {stroke_min_m})"),
        ));
    }
    let spherical_joint = match &l.spherical_joint {
        None => SphericalJoint::Ball,
        Some(v) => match v.get_ref().as_str() {
            "ball" => SphericalJoint::Ball,
            "gimbal" => SphericalJoint::Gimbal,
            other => {
                return Err(ctx.invalid(
                    v.span(),
                    "limits.spherical_joint",
                    format!("must be \"ball\" or \"gimbal\" (got \"{other}\")"),
                ))
            }
        },
    };
    Ok(HexapodLimits {
        spherical_joint,
        stroke_min_m,
        stroke_max_m,
        stroke_qd_max_m_s: positive(ctx, &l.stroke_qd_max_m_s, "limits.stroke_qd_max_m_s")?,
        stroke_qdd_max_m_s2: positive(ctx, &l.stroke_qdd_max_m_s2, "limits.stroke_qdd_max_m_s2")?,
        passive_qd_max_rad_s: positive_angle(
            ctx,
            t.clone(),
            (&l.passive_qd_max_deg_s, "passive_qd_max_deg_s"),
            (&l.passive_qd_max_rad_s, "passive_qd_max_rad_s"),
        )?,
        passive_qdd_max_rad_s2: positive_angle(
            ctx,
            t.clone(),
            (&l.passive_qdd_max_deg_s2, "passive_qdd_max_deg_s2"),
            (&l.passive_qdd_max_rad_s2, "passive_qdd_max_rad_s2"),
        )?,
        universal_q_max_rad: optional_positive_angle(
            ctx,
            t.0,
            (&l.universal_q_max_deg, "universal_q_max_deg"),
            (&l.universal_q_max_rad, "universal_q_max_rad"),
        )?
        .unwrap_or(f64::INFINITY),
        spherical_q_max_rad: optional_positive_angle(
            ctx,
            t.0,
            (&l.spherical_q_max_deg, "spherical_q_max_deg"),
            (&l.spherical_q_max_rad, "spherical_q_max_rad"),
        )?
        .unwrap_or(f64::INFINITY),
        universal_deflection_max_rad: deflection(
            ctx,
            (
                &l.universal_deflection_max_deg,
                "universal_deflection_max_deg",
            ),
            (
                &l.universal_deflection_max_rad,
                "universal_deflection_max_rad",
            ),
        )?,
        spherical_deflection_max_rad: deflection(
            ctx,
            (
                &l.spherical_deflection_max_deg,
                "spherical_deflection_max_deg",
            ),
            (
                &l.spherical_deflection_max_rad,
                "spherical_deflection_max_rad",
            ),
        )?,
    })
}

fn parametric_hexapod(
    ctx: &Ctx<'_>,
    g: &RawHexGeometry,
    geometry_span: Range<usize>,
    limits: HexapodLimits,
) -> Result<HexapodModel, ConfigError> {
    let required = |v: &Option<SF>, name: &str| -> Result<f64, ConfigError> {
        let field = format!("geometry.{name}");
        match v {
            Some(v) => positive(ctx, v, &field),
            None => Err(ctx.err(
                ConfigErrorKind::Schema,
                geometry_span.clone(),
                field,
                "required field is missing (parametric geometry needs base_radius_m, platform_radius_m and platform_pair_distance_m; or give six [[geometry.legs]])",
            )),
        }
    };
    let base_radius_m = required(&g.base_radius_m, "base_radius_m")?;
    let platform_radius_m = required(&g.platform_radius_m, "platform_radius_m")?;
    let pair_distance_m = required(&g.platform_pair_distance_m, "platform_pair_distance_m")?;
    let offset = |deg: (&Option<SF>, &str), rad: (&Option<SF>, &str)| -> Result<f64, ConfigError> {
        match pick_angle(ctx, "geometry", deg, rad, |v| v.span())? {
            Some((v, k, path)) => Ok(finite(ctx, v, &path)? * k),
            None => Ok(0.0),
        }
    };
    let base_offset_rad = offset(
        (&g.base_angle_offset_deg, "base_angle_offset_deg"),
        (&g.base_angle_offset_rad, "base_angle_offset_rad"),
    )?;
    let platform_offset_rad = offset(
        (&g.platform_angle_offset_deg, "platform_angle_offset_deg"),
        (&g.platform_angle_offset_rad, "platform_angle_offset_rad"),
    )?;

    let mut m = HexapodModel::parametric(base_radius_m, platform_radius_m, pair_distance_m, limits);
    if base_offset_rad != 0.0 {
        let r = rot_z(base_offset_rad);
        for i in 0..N_LEGS {
            m.base_points_m[i] = r * m.base_points_m[i];
            m.base_frames[i] = r * m.base_frames[i];
        }
    }
    if platform_offset_rad != 0.0 {
        let r = rot_z(platform_offset_rad);
        for i in 0..N_LEGS {
            m.platform_points_m[i] = r * m.platform_points_m[i];
            m.platform_frames[i] = r * m.platform_frames[i];
        }
    }
    // With radii > 0 the base points are distinct; platform points of neighbouring pairs meet
    // when the pair distance reaches 2·√3·r_p.
    let pd = g
        .platform_pair_distance_m
        .as_ref()
        .map_or(geometry_span.clone(), |v| v.span());
    check_distinct(ctx, &m.platform_points_m, "platform point", |_| {
        (pd.clone(), "geometry.platform_pair_distance_m".to_owned())
    })?;
    let br = g.base_radius_m.as_ref().map_or(geometry_span, |v| v.span());
    check_distinct(ctx, &m.base_points_m, "base point", |_| {
        (br.clone(), "geometry.base_radius_m".to_owned())
    })?;
    Ok(m)
}

/// Default frame orientation of a joint point: Rz(90° + azimuth).
fn radial_frame(p: &Vector3<f64>) -> Matrix3<f64> {
    rot_z(0.5 * PI + p.y.atan2(p.x))
}

fn explicit_hexapod(
    ctx: &Ctx<'_>,
    legs: &Spanned<Vec<Spanned<RawLeg>>>,
    limits: HexapodLimits,
) -> Result<HexapodModel, ConfigError> {
    let list = legs.get_ref();
    if list.len() != N_LEGS {
        let span = list.get(N_LEGS).map_or(legs.span(), |l| l.span());
        return Err(ctx.invalid(
            span,
            "geometry.legs",
            format!(
                "a 6-UPS hexapod has exactly {N_LEGS} legs (got {})",
                list.len()
            ),
        ));
    }
    let mut m = HexapodModel {
        base_points_m: [Vector3::zeros(); N_LEGS],
        base_frames: [Matrix3::identity(); N_LEGS],
        platform_points_m: [Vector3::zeros(); N_LEGS],
        platform_frames: [Matrix3::identity(); N_LEGS],
        limits,
    };
    for (i, leg) in list.iter().enumerate() {
        let leg = leg.get_ref();
        let table = format!("geometry.legs[{i}]");
        let b = finite_arr(
            ctx,
            &leg.base_point_m,
            &format!("{table}.base_point_m"),
            1.0,
        )?;
        let p = finite_arr(
            ctx,
            &leg.platform_point_m,
            &format!("{table}.platform_point_m"),
            1.0,
        )?;
        m.base_points_m[i] = Vector3::from(b);
        m.platform_points_m[i] = Vector3::from(p);
        m.base_frames[i] = match angle_arr(
            ctx,
            &table,
            (&leg.base_frame_cardan_deg, "base_frame_cardan_deg"),
            (&leg.base_frame_cardan_rad, "base_frame_cardan_rad"),
        )? {
            Some(a) => cardan_xyz_to_matrix(&Vector3::from(a.rad)),
            None => radial_frame(&m.base_points_m[i]),
        };
        m.platform_frames[i] = match angle_arr(
            ctx,
            &table,
            (&leg.platform_frame_cardan_deg, "platform_frame_cardan_deg"),
            (&leg.platform_frame_cardan_rad, "platform_frame_cardan_rad"),
        )? {
            Some(a) => cardan_xyz_to_matrix(&Vector3::from(a.rad)),
            None => radial_frame(&m.platform_points_m[i]),
        };
    }
    check_distinct(ctx, &m.base_points_m, "base point", |k| {
        let l = list[k].get_ref();
        (
            span_of(&l.base_point_m),
            format!("geometry.legs[{k}].base_point_m"),
        )
    })?;
    check_distinct(ctx, &m.platform_points_m, "platform point", |k| {
        let l = list[k].get_ref();
        (
            span_of(&l.platform_point_m),
            format!("geometry.legs[{k}].platform_point_m"),
        )
    })?;
    Ok(m)
}

// ------------------------------------------------------------------------------------------
// Serial arm
// ------------------------------------------------------------------------------------------

fn frame(
    ctx: &Ctx<'_>,
    f: &Option<Spanned<RawFrame>>,
    table: &str,
) -> Result<Isometry3<f64>, ConfigError> {
    let Some(f) = f else {
        return Ok(Isometry3::identity());
    };
    let f = f.get_ref();
    let p = match &f.position_m {
        Some(a) => finite_arr(ctx, a, &format!("{table}.position_m"), 1.0)?,
        None => [0.0; 3],
    };
    let r = match angle_arr(
        ctx,
        table,
        (&f.cardan_deg, "cardan_deg"),
        (&f.cardan_rad, "cardan_rad"),
    )? {
        Some(a) => cardan_xyz_to_matrix(&Vector3::from(a.rad)),
        None => Matrix3::identity(),
    };
    Ok(Isometry3::from_parts(
        Translation3::from(Vector3::from(p)),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
    ))
}

impl RawSerialFile {
    fn validate(self, ctx: &Ctx<'_>) -> Result<RobotSpec, ConfigError> {
        let (name, description) = validate_robot(ctx, &self.robot)?;
        let dh_span = self.dh.span();
        let dh = self.dh.get_ref();
        let a_m = finite_arr(ctx, &dh.a_m, "dh.a_m", 1.0)?;
        let d_m = finite_arr(ctx, &dh.d_m, "dh.d_m", 1.0)?;
        let alpha_rad = required_angle_arr(
            ctx,
            ("dh", dh_span),
            (&dh.alpha_deg, "alpha_deg"),
            (&dh.alpha_rad, "alpha_rad"),
        )?
        .rad;
        let theta_offset_rad = angle_arr(
            ctx,
            "dh",
            (&dh.theta_offset_deg, "theta_offset_deg"),
            (&dh.theta_offset_rad, "theta_offset_rad"),
        )?
        .map_or([0.0; N_JOINTS], |a| a.rad);
        let convention = match dh.convention {
            RawConvention::Standard => DhConvention::Standard,
            RawConvention::Modified => DhConvention::Modified,
        };
        let base = frame(ctx, &self.base, "base")?;
        let tool = frame(ctx, &self.tool, "tool")?;
        let limits = validate_serial_limits(ctx, &self.limits)?;
        Ok(RobotSpec {
            name,
            description,
            model: RobotModel::Serial(SerialModel {
                convention,
                a_m,
                alpha_rad,
                d_m,
                theta_offset_rad,
                base,
                tool,
                limits,
                chain: None,
            }),
            mounting: mounting(&self.mounting),
        })
    }
}

impl RawUrdfFile {
    fn validate(self, ctx: &Ctx<'_>, dir: Option<&Path>) -> Result<RobotSpec, ConfigError> {
        let (name, description) = validate_robot(ctx, &self.robot)?;
        let u = self.urdf.get_ref();
        let Some(dir) = dir else {
            return Err(ctx.invalid(
                u.file.span(),
                "urdf.file",
                "a URDF robot is read with its URDF file: load it with load_robot (parse_robot reads no files)",
            ));
        };
        let t = ("limits", self.limits.span());
        let l = self.limits.get_ref();
        let deg = (&l.qdd_max_deg_s2, "qdd_max_deg_s2");
        let rad = (&l.qdd_max_rad_s2, "qdd_max_rad_s2");
        let Some((arr, k, path)) = pick_angle(ctx, t.0, deg, rad, span_of)? else {
            return Err(missing(ctx, t.1.clone(), t.0, &[deg.1, rad.1]));
        };
        let mut qdd_max_rad_s2 = [0.0; N_JOINTS];
        for (j, v) in arr.iter().enumerate() {
            qdd_max_rad_s2[j] = positive(ctx, v, &format!("{path}[{j}]"))? * k;
        }
        let tool = frame(ctx, &self.tool, "tool")?;
        let chain = crate::urdf::UrdfChain {
            base_link: u.base_link.get_ref().clone(),
            tip_link: u.tip_link.get_ref().clone(),
            tool: Some(tool),
            qdd_max_rad_s2,
        };
        let model =
            SerialModel::from_urdf_file(&dir.join(u.file.get_ref()), &chain).map_err(|e| {
                use crate::urdf::UrdfErrorKind as K;
                // The link names the error is about are fields of this file; the rest is in
                // the URDF (its message names the URDF, the line and the element).
                let (span, field) = match e.kind {
                    K::UnknownLink if e.element.contains(&format!("'{}'", chain.base_link)) => {
                        (u.base_link.span(), "urdf.base_link")
                    }
                    K::UnknownLink | K::NotBelowBase
                        if e.element.contains(&format!("'{}'", chain.tip_link)) =>
                    {
                        (u.tip_link.span(), "urdf.tip_link")
                    }
                    _ => (u.file.span(), "urdf.file"),
                };
                ctx.invalid(span, field, e.to_string())
            })?;
        Ok(RobotSpec {
            name,
            description,
            model: RobotModel::Serial(model),
            mounting: mounting(&self.mounting),
        })
    }
}

fn validate_serial_limits(
    ctx: &Ctx<'_>,
    limits: &Spanned<RawSerialLimits>,
) -> Result<SerialLimits, ConfigError> {
    let t = ("limits", limits.span());
    let l = limits.get_ref();
    let AngleArr {
        rad: q_min_rad,
        path: min_path,
        ..
    } = required_angle_arr(
        ctx,
        t.clone(),
        (&l.q_min_deg, "q_min_deg"),
        (&l.q_min_rad, "q_min_rad"),
    )?;
    let AngleArr {
        rad: q_max_rad,
        path: max_path,
        ..
    } = required_angle_arr(
        ctx,
        t.clone(),
        (&l.q_max_deg, "q_max_deg"),
        (&l.q_max_rad, "q_max_rad"),
    )?;
    let min_arr = l.q_min_deg.as_ref().or(l.q_min_rad.as_ref());
    for j in 0..N_JOINTS {
        if q_min_rad[j] >= q_max_rad[j] {
            let span = min_arr.map_or(t.1.clone(), |a| a[j].span());
            let got = *min_arr.map_or(&0.0, |a| a[j].get_ref());
            let max = q_max_rad[j] / if max_path.ends_with("_deg") { DEG } else { 1.0 };
            return Err(ctx.invalid(
                span,
                format!("{min_path}[{j}]"),
                format!("must be < {max_path}[{j}] = {max} (got {got})"),
            ));
        }
    }
    let mut rates = [[0.0; N_JOINTS]; 2];
    let pairs = [
        (
            (&l.qd_max_deg_s, "qd_max_deg_s"),
            (&l.qd_max_rad_s, "qd_max_rad_s"),
        ),
        (
            (&l.qdd_max_deg_s2, "qdd_max_deg_s2"),
            (&l.qdd_max_rad_s2, "qdd_max_rad_s2"),
        ),
    ];
    for (out, (deg, rad)) in rates.iter_mut().zip(pairs) {
        let Some((arr, k, path)) = pick_angle(ctx, t.0, deg, rad, span_of)? else {
            return Err(missing(ctx, t.1.clone(), t.0, &[deg.1, rad.1]));
        };
        for (j, v) in arr.iter().enumerate() {
            out[j] = positive(ctx, v, &format!("{path}[{j}]"))? * k;
        }
    }
    Ok(SerialLimits {
        q_min_rad,
        q_max_rad,
        qd_max_rad_s: rates[0],
        qdd_max_rad_s2: rates[1],
    })
}

/// For error messages: `table.key` of the `key = value` line holding byte `offset` of `text` (the TOML parser's
/// error span), the table from the nearest `[table]` header above; None off such a line.
pub fn toml_field_at(text: &str, offset: usize) -> Option<String> {
    let offset = offset.min(text.len());
    let start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let end = text[offset..].find('\n').map_or(text.len(), |i| offset + i);
    let (key, _) = text[start..end].split_once('=')?;
    let key = key.trim().trim_matches('"');
    if key.is_empty() || key.starts_with('[') || key.starts_with('#') {
        return None;
    }
    let table = text[..start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    Some(match table {
        Some(t) if !t.is_empty() => format!("{t}.{key}"),
        _ => key.to_string(),
    })
}
