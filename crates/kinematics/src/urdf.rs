//! URDF import for serial chains: one path of a URDF kinematic tree, from a base link to a tip
//! link, becomes a [`SerialModel`] with a general [`JointChain`] (per joint a fixed origin and a
//! unit axis), so that every kinematic function of [`crate::serial`] works on it unchanged.
//!
//! What is taken from the file: the joints on the unique path from `base_link` down to
//! `tip_link` (the path is found by walking up from the tip through each link's parent joint);
//! their `<origin xyz rpy>` (rpy is fixed-axis roll-pitch-yaw, R = Rz(yaw)·Ry(pitch)·Rx(roll),
//! applied after the translation); the `<axis xyz>` of the movable ones (normalised; URDF's
//! default is x); and their `<limit lower upper velocity>`. Fixed joints are folded into the
//! next movable joint's origin, or, after the last movable joint, into the flange (the tip link's
//! frame). `revolute` and `continuous` joints are supported; a continuous joint has no position
//! limits (±∞). Acceleration limits and the tool come from the caller ([`UrdfChain`]): a URDF
//! has no acceleration limits (before 1.2) and no notion of the task's tool frame. The model's
//! `base` is the identity: `base_link`'s frame is the robot base frame.
//!
//! What is refused, each with a [`UrdfError`] that names the element (`joint 'elbow_joint'`,
//! `link 'tool0'`) and, where it can be found in the text, its line: malformed XML or URDF
//! schema; unknown base or tip link; a tip that is not below the base (another branch, or above
//! it); a link with two parent joints or a cycle on the path; prismatic, floating, planar,
//! spherical and mimic joints on the path; a revolute joint without `<limit>`, or with
//! lower ≥ upper, or a movable joint with a velocity limit that is not > 0; non-finite numbers
//! (urdf-rs parses `nan` and `inf` in vectors and, in URDF 1.0 files, in limits); axis vectors
//! shorter than [`AXIS_NORM_MIN`]; and a path with other than [`N_JOINTS`] movable joints.
//! Elements off the path (visuals, meshes, other branches) are not checked.
//!
//! What this module may not do: it is cold code for start-up. Parsing allocates freely (urdf-rs
//! builds a DOM); [`SerialModel::from_urdf_file`] reads one file. The model it produces is the
//! usual `Copy` [`SerialModel`], whose FK and Jacobians do not allocate
//! (`tests/alloc.rs`). Nothing here panics on input data. It is not wired into the robot
//! config files (`config.rs`) yet.
//!
//! Known gap of the parser: urdf-rs reads a vector attribute by dropping the tokens that are
//! not numbers, so `xyz="0.1 0.2 0.3 m"` reads as (0.1, 0.2, 0.3) without an error; a wrong
//! count of numbers is refused.

use core::fmt;
use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Vector3};
use urdf_rs::{Joint, JointLimit, JointType, Robot};

use crate::rotation::{rot_x, rot_y, rot_z};
use crate::serial::{DhConvention, JointChain, SerialLimits, SerialModel, N_JOINTS};

/// An axis vector shorter than this is refused as zero (before it is normalised).
pub const AXIS_NORM_MIN: f64 = 1e-9;

/// Which chain of a URDF to import, and what the URDF does not say.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfChain {
    /// Name of the link whose frame is the robot base frame.
    pub base_link: String,
    /// Name of the link whose frame is the flange (the tool is given relative to it).
    pub tip_link: String,
    /// Pose of the tool frame in the tip link's frame; `None`: identity.
    pub tool: Option<Isometry3<f64>>,
    /// Acceleration limit of each movable joint, base to tip (rad/s², finite, > 0).
    pub qdd_max_rad_s2: [f64; N_JOINTS],
}

/// What kind of failure a [`UrdfError`] reports. Each variant has a stable numeric
/// [`code`](Self::code).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UrdfErrorKind {
    /// The file could not be read ([`SerialModel::from_urdf_file`] only).
    Io,
    /// Not well-formed XML, or not the URDF schema (as urdf-rs reads it).
    Xml,
    /// The base or tip link is not a `<link>` of the file, or a joint on the path names a link
    /// that is not declared.
    UnknownLink,
    /// The tip link is not below the base link (another branch, above it, or the same link).
    NotBelowBase,
    /// A link on the path has more than one parent joint, or the parent joints form a cycle.
    NotATree,
    /// A joint on the path is prismatic, floating, planar, spherical or a mimic joint.
    UnsupportedJoint,
    /// A revolute or continuous joint on the path has no `<limit>` element.
    MissingLimit,
    /// A `<limit>` on the path is refused: lower ≥ upper, or a velocity limit not > 0.
    InvalidLimit,
    /// A number on the path (origin, axis, limit) is NaN or infinite.
    NonFinite,
    /// The axis vector of a movable joint is (nearly) zero.
    ZeroAxis,
    /// The path has a number of movable joints other than [`N_JOINTS`].
    JointCount,
    /// A value of the [`UrdfChain`] itself is refused (acceleration limit, tool pose).
    InvalidArgument,
}

impl UrdfErrorKind {
    /// Stable numeric code for status messages.
    pub const fn code(self) -> u16 {
        match self {
            Self::Io => 1,
            Self::Xml => 2,
            Self::UnknownLink => 3,
            Self::NotBelowBase => 4,
            Self::NotATree => 5,
            Self::UnsupportedJoint => 6,
            Self::MissingLimit => 7,
            Self::InvalidLimit => 8,
            Self::NonFinite => 9,
            Self::ZeroAxis => 10,
            Self::JointCount => 11,
            Self::InvalidArgument => 12,
        }
    }
}

/// Why a URDF chain was refused.
///
/// Displays as `source:line: element: message` (the line is left out when it is 0, the element
/// when it is empty), e.g. `ur5.urdf:57: joint 'elbow_joint': <origin xyz> must be finite (got
/// NaN 0 0)`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UrdfError {
    /// The failure class.
    pub kind: UrdfErrorKind,
    /// The source name as passed to [`SerialModel::from_urdf_str`], or the file path.
    pub source: String,
    /// 1-based line of the element's opening tag, found by its name; 0 when unknown.
    pub line: usize,
    /// The element, e.g. `joint 'elbow_joint'`, `link 'tool0'`, `UrdfChain.qdd_max_rad_s2[2]`;
    /// empty when the error is not about one element (malformed XML, I/O).
    pub element: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for UrdfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:", self.source)?;
        if self.line > 0 {
            write!(f, "{}:", self.line)?;
        }
        if !self.element.is_empty() {
            write!(f, " {}:", self.element)?;
        }
        write!(f, " {}", self.message)
    }
}

impl std::error::Error for UrdfError {}

impl SerialModel {
    /// Imports the chain `chain.base_link` → `chain.tip_link` of a URDF text (see the module
    /// docs for what is taken and what is refused). `source_name` is used only in errors.
    /// Pure: no I/O. Allocates; call it at start-up, not in the loop.
    pub fn from_urdf_str(
        text: &str,
        source_name: &str,
        chain: &UrdfChain,
    ) -> Result<SerialModel, UrdfError> {
        let ctx = Ctx {
            text,
            source: source_name,
        };
        check_arguments(&ctx, chain)?;
        let robot = urdf_rs::read_from_string(text).map_err(|e| {
            ctx.err(
                UrdfErrorKind::Xml,
                "",
                "",
                format!("not a readable URDF: {e}"),
            )
        })?;
        let path = chain_path(&ctx, &robot, &chain.base_link, &chain.tip_link)?;
        build_model(&ctx, &path, chain)
    }

    /// Reads `path` and imports it with [`from_urdf_str`](Self::from_urdf_str); errors name
    /// the path. One `std::fs::read_to_string`, at start-up, never in the real-time loop.
    pub fn from_urdf_file(path: &Path, chain: &UrdfChain) -> Result<SerialModel, UrdfError> {
        let source = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| UrdfError {
            kind: UrdfErrorKind::Io,
            source: source.clone(),
            line: 0,
            element: String::new(),
            message: format!("cannot read URDF file: {e}"),
        })?;
        Self::from_urdf_str(&text, &source, chain)
    }
}

/// URDF origin rotation: fixed-axis roll, pitch, yaw, R = Rz(yaw)·Ry(pitch)·Rx(roll).
pub fn rpy_to_matrix(rpy_rad: &[f64; 3]) -> Matrix3<f64> {
    rot_z(rpy_rad[2]) * rot_y(rpy_rad[1]) * rot_x(rpy_rad[0])
}

// ------------------------------------------------------------------------------------------
// Errors with positions
// ------------------------------------------------------------------------------------------

struct Ctx<'a> {
    text: &'a str,
    source: &'a str,
}

impl Ctx<'_> {
    /// An error about `<tag name="name">` (tag and name empty: about no element).
    fn err(
        &self,
        kind: UrdfErrorKind,
        tag: &str,
        name: &str,
        message: impl Into<String>,
    ) -> UrdfError {
        let (line, element) = if tag.is_empty() {
            (0, String::new())
        } else {
            (line_of(self.text, tag, name), format!("{tag} '{name}'"))
        };
        UrdfError {
            kind,
            source: self.source.to_owned(),
            line,
            element,
            message: message.into(),
        }
    }

    fn joint_err(&self, kind: UrdfErrorKind, j: &Joint, message: impl Into<String>) -> UrdfError {
        self.err(kind, "joint", &j.name, message)
    }
}

/// 1-based line of the first `<tag ...>` whose `name` attribute is `name`; 0 if not found.
/// Only for error messages: a plain text search, not an XML parse.
fn line_of(text: &str, tag: &str, name: &str) -> usize {
    let open = format!("<{tag}");
    let quoted = [format!("\"{name}\""), format!("'{name}'")];
    let mut from = 0;
    while let Some(k) = text[from..].find(&open) {
        let start = from + k;
        let after = start + open.len();
        from = after;
        // `<jointfoo` is another tag.
        if !text[after..].starts_with(|c: char| c.is_whitespace()) {
            continue;
        }
        let end = text[after..].find('>').map_or(text.len(), |e| after + e);
        let head = &text[after..end];
        let named = head.match_indices("name").any(|(i, _)| {
            head[..i].ends_with(|c: char| c.is_whitespace())
                && quoted.iter().any(|q| attr_value_is(&head[i + 4..], q))
        });
        if named {
            return text[..start].matches('\n').count() + 1;
        }
    }
    0
}

/// `rest` (what follows an attribute name) is `= "value"` with the given quoted value.
fn attr_value_is(rest: &str, quoted: &str) -> bool {
    rest.trim_start()
        .strip_prefix('=')
        .is_some_and(|r| r.trim_start().starts_with(quoted))
}

// ------------------------------------------------------------------------------------------
// The path through the tree
// ------------------------------------------------------------------------------------------

fn check_arguments(ctx: &Ctx<'_>, chain: &UrdfChain) -> Result<(), UrdfError> {
    for (i, &a) in chain.qdd_max_rad_s2.iter().enumerate() {
        if !(a.is_finite() && a > 0.0) {
            return Err(UrdfError {
                element: format!("UrdfChain.qdd_max_rad_s2[{i}]"),
                ..ctx.err(
                    UrdfErrorKind::InvalidArgument,
                    "",
                    "",
                    format!("acceleration limit must be finite and > 0 (got {a})"),
                )
            });
        }
    }
    if let Some(t) = &chain.tool {
        let finite = t.translation.vector.iter().all(|v| v.is_finite())
            && t.rotation.coords.iter().all(|v| v.is_finite());
        if !finite {
            return Err(UrdfError {
                element: "UrdfChain.tool".to_owned(),
                ..ctx.err(
                    UrdfErrorKind::InvalidArgument,
                    "",
                    "",
                    "tool pose must be finite",
                )
            });
        }
    }
    Ok(())
}

/// The joints from `base` down to `tip`, in that order.
fn chain_path<'r>(
    ctx: &Ctx<'_>,
    robot: &'r Robot,
    base: &str,
    tip: &str,
) -> Result<Vec<&'r Joint>, UrdfError> {
    let declared = |name: &str| robot.links.iter().any(|l| l.name == name);
    for (role, name) in [("base", base), ("tip", tip)] {
        if !declared(name) {
            return Err(ctx.err(
                UrdfErrorKind::UnknownLink,
                "link",
                name,
                format!("the {role} link is not a <link> of the robot"),
            ));
        }
    }
    if base == tip {
        return Err(ctx.err(
            UrdfErrorKind::NotBelowBase,
            "link",
            tip,
            "the tip link is the base link: the chain has no joints",
        ));
    }
    let mut path = Vec::new();
    let mut link = tip;
    // Each step goes up one joint; more steps than joints means a cycle.
    for _ in 0..=robot.joints.len() {
        if link == base {
            path.reverse();
            return Ok(path);
        }
        let mut parents = robot.joints.iter().filter(|j| j.child.link == link);
        let Some(joint) = parents.next() else {
            return Err(ctx.err(
                UrdfErrorKind::NotBelowBase,
                "link",
                tip,
                format!(
                    "the tip link is not below the base link '{base}': going up from it ends at the root link '{link}'"
                ),
            ));
        };
        if let Some(other) = parents.next() {
            return Err(ctx.err(
                UrdfErrorKind::NotATree,
                "link",
                link,
                format!(
                    "the link has two parent joints, '{}' and '{}': not a tree",
                    joint.name, other.name
                ),
            ));
        }
        if !declared(&joint.parent.link) {
            return Err(ctx.joint_err(
                UrdfErrorKind::UnknownLink,
                joint,
                format!(
                    "the parent link '{}' is not a <link> of the robot",
                    joint.parent.link
                ),
            ));
        }
        path.push(joint);
        link = &joint.parent.link;
    }
    Err(ctx.err(
        UrdfErrorKind::NotATree,
        "link",
        tip,
        "the parent joints above the tip link form a cycle: not a tree",
    ))
}

// ------------------------------------------------------------------------------------------
// Joints → model
// ------------------------------------------------------------------------------------------

/// A rigid transform as (rotation, translation).
#[derive(Clone, Copy)]
struct Frame {
    rot: Matrix3<f64>,
    pos: Vector3<f64>,
}

impl Frame {
    const IDENTITY: Frame = Frame {
        rot: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        pos: Vector3::new(0.0, 0.0, 0.0),
    };

    /// self · other.
    fn then(&self, other: &Frame) -> Frame {
        Frame {
            rot: self.rot * other.rot,
            pos: self.pos + self.rot * other.pos,
        }
    }
}

/// One movable joint, validated.
struct Movable {
    origin: Frame,
    axis: Vector3<f64>,
    q_min_rad: f64,
    q_max_rad: f64,
    qd_max_rad_s: f64,
}

fn finite3(ctx: &Ctx<'_>, j: &Joint, what: &str, v: &[f64; 3]) -> Result<Vector3<f64>, UrdfError> {
    if v.iter().all(|x| x.is_finite()) {
        return Ok(Vector3::from(*v));
    }
    Err(ctx.joint_err(
        UrdfErrorKind::NonFinite,
        j,
        format!("<{what}> must be finite (got {} {} {})", v[0], v[1], v[2]),
    ))
}

fn origin_of(ctx: &Ctx<'_>, j: &Joint) -> Result<Frame, UrdfError> {
    let xyz = finite3(ctx, j, "origin xyz", &j.origin.xyz)?;
    let rpy = finite3(ctx, j, "origin rpy", &j.origin.rpy)?;
    Ok(Frame {
        rot: rpy_to_matrix(&[rpy.x, rpy.y, rpy.z]),
        pos: xyz,
    })
}

fn build_model(
    ctx: &Ctx<'_>,
    path: &[&Joint],
    chain: &UrdfChain,
) -> Result<SerialModel, UrdfError> {
    let mut movable: Vec<(Movable, &Joint)> = Vec::new();
    // Fixed transforms since the last movable joint (or the base link).
    let mut pending = Frame::IDENTITY;
    for &j in path {
        let unsupported =
            |t: &str| format!("a {t} joint is not supported (only revolute, continuous and fixed)");
        match j.joint_type {
            JointType::Fixed => {
                pending = pending.then(&origin_of(ctx, j)?);
                continue;
            }
            JointType::Revolute | JointType::Continuous => {}
            JointType::Prismatic => {
                return Err(ctx.joint_err(
                    UrdfErrorKind::UnsupportedJoint,
                    j,
                    unsupported("prismatic"),
                ))
            }
            JointType::Floating => {
                return Err(ctx.joint_err(
                    UrdfErrorKind::UnsupportedJoint,
                    j,
                    unsupported("floating"),
                ))
            }
            JointType::Planar => {
                return Err(ctx.joint_err(
                    UrdfErrorKind::UnsupportedJoint,
                    j,
                    unsupported("planar"),
                ))
            }
            JointType::Spherical => {
                return Err(ctx.joint_err(
                    UrdfErrorKind::UnsupportedJoint,
                    j,
                    unsupported("spherical"),
                ))
            }
        }
        if let Some(m) = &j.mimic {
            return Err(ctx.joint_err(
                UrdfErrorKind::UnsupportedJoint,
                j,
                format!(
                    "a mimic joint (of '{}') is not supported: every joint of the chain must be actuated on its own",
                    m.joint
                ),
            ));
        }
        let origin = pending.then(&origin_of(ctx, j)?);
        pending = Frame::IDENTITY;
        let axis = finite3(ctx, j, "axis xyz", &j.axis.xyz)?;
        let norm = axis.norm();
        if norm < AXIS_NORM_MIN {
            return Err(ctx.joint_err(
                UrdfErrorKind::ZeroAxis,
                j,
                format!(
                    "<axis xyz> must not be zero (got {} {} {})",
                    axis.x, axis.y, axis.z
                ),
            ));
        }
        let (q_min_rad, q_max_rad, qd_max_rad_s) = limits_of(ctx, j)?;
        movable.push((
            Movable {
                origin,
                axis: axis / norm,
                q_min_rad,
                q_max_rad,
                qd_max_rad_s,
            },
            j,
        ));
    }
    if movable.len() != N_JOINTS {
        let names: Vec<&str> = movable.iter().map(|(_, j)| j.name.as_str()).collect();
        return Err(ctx.err(
            UrdfErrorKind::JointCount,
            "link",
            &chain.tip_link,
            format!(
                "the chain from '{}' to '{}' has {} movable joints ({}); a serial model needs exactly {N_JOINTS}",
                chain.base_link,
                chain.tip_link,
                movable.len(),
                if names.is_empty() { "none".to_owned() } else { names.join(", ") }
            ),
        ));
    }
    let mut jc = JointChain {
        origin_rot: [Matrix3::identity(); N_JOINTS],
        origin_pos_m: [Vector3::zeros(); N_JOINTS],
        axis: [Vector3::z(); N_JOINTS],
        tip_rot: pending.rot,
        tip_pos_m: pending.pos,
    };
    let mut limits = SerialLimits {
        q_min_rad: [0.0; N_JOINTS],
        q_max_rad: [0.0; N_JOINTS],
        qd_max_rad_s: [0.0; N_JOINTS],
        qdd_max_rad_s2: chain.qdd_max_rad_s2,
    };
    for (i, (m, _)) in movable.iter().enumerate() {
        jc.origin_rot[i] = m.origin.rot;
        jc.origin_pos_m[i] = m.origin.pos;
        jc.axis[i] = m.axis;
        limits.q_min_rad[i] = m.q_min_rad;
        limits.q_max_rad[i] = m.q_max_rad;
        limits.qd_max_rad_s[i] = m.qd_max_rad_s;
    }
    Ok(SerialModel {
        convention: DhConvention::Standard,
        a_m: [0.0; N_JOINTS],
        alpha_rad: [0.0; N_JOINTS],
        d_m: [0.0; N_JOINTS],
        theta_offset_rad: [0.0; N_JOINTS],
        base: Isometry3::identity(),
        tool: chain.tool.unwrap_or_else(Isometry3::identity),
        limits,
        chain: Some(jc),
    })
}

/// (q_min, q_max, q̇_max) of a revolute or continuous joint.
fn limits_of(ctx: &Ctx<'_>, j: &Joint) -> Result<(f64, f64, f64), UrdfError> {
    let l = &j.limit;
    let continuous = j.joint_type == JointType::Continuous;
    // urdf-rs gives an absent <limit> as the all-zero default; an explicit all-zero limit is
    // no usable limit either.
    if *l == JointLimit::default() {
        let need = if continuous {
            "a continuous joint needs <limit velocity=\"...\"/> (rad/s)"
        } else {
            "a revolute joint needs <limit lower=\"...\" upper=\"...\" velocity=\"...\"/> (rad, rad/s)"
        };
        return Err(ctx.joint_err(
            UrdfErrorKind::MissingLimit,
            j,
            format!("no <limit>: {need}"),
        ));
    }
    // URDF 1.2 files give omitted attributes as ±∞ (no limit): refused here as well.
    let finite = |v: f64, attr: &str| {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(ctx.joint_err(
                UrdfErrorKind::NonFinite,
                j,
                format!("<limit {attr}> must be finite (got {v}; an omitted attribute of URDF 1.2 counts as infinite)"),
            ))
        }
    };
    let qd = finite(l.velocity, "velocity")?;
    let (lo, hi) = if continuous {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        (finite(l.lower, "lower")?, finite(l.upper, "upper")?)
    };
    if lo >= hi {
        return Err(ctx.joint_err(
            UrdfErrorKind::InvalidLimit,
            j,
            format!("<limit lower> must be < upper (got lower {lo}, upper {hi})"),
        ));
    }
    if qd <= 0.0 {
        return Err(ctx.joint_err(
            UrdfErrorKind::InvalidLimit,
            j,
            format!("<limit velocity> must be > 0 (got {qd})"),
        ));
    }
    Ok((lo, hi, qd))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_of_finds_the_named_tag_only() {
        let t = "<robot>\n<link name=\"a\"/>\n<joint name = 'j' type=\"fixed\">\n<jointx name=\"k\"/>\n<joint type=\"fixed\" filename=\"j\" name=\"k\">\n</robot>";
        assert_eq!(line_of(t, "link", "a"), 2);
        assert_eq!(line_of(t, "joint", "j"), 3);
        assert_eq!(line_of(t, "joint", "k"), 5);
        assert_eq!(line_of(t, "joint", "a"), 0);
        assert_eq!(line_of(t, "link", "missing"), 0);
    }

    #[test]
    fn rpy_is_fixed_axis_roll_pitch_yaw() {
        let (r, p, y) = (0.3, -0.7, 1.9);
        let m = rpy_to_matrix(&[r, p, y]);
        // Fixed axes x, y, z in turn = moving axes z, y', x'': nalgebra's Euler angles.
        let na = nalgebra::Rotation3::from_euler_angles(r, p, y);
        assert!((m - na.matrix()).amax() < 1e-15);
    }

    #[test]
    fn error_codes_are_distinct() {
        use UrdfErrorKind::*;
        let all = [
            Io,
            Xml,
            UnknownLink,
            NotBelowBase,
            NotATree,
            UnsupportedJoint,
            MissingLimit,
            InvalidLimit,
            NonFinite,
            ZeroAxis,
            JointCount,
            InvalidArgument,
        ];
        for (i, a) in all.iter().enumerate() {
            for b in &all[i + 1..] {
                assert_ne!(a.code(), b.code(), "{a:?} vs {b:?}");
            }
        }
    }
}
