//! Robot model files: the shipped files give the reference models of DESIGN.md §3, and every
//! kind of invalid file is refused with the right line, field and message. URDF import in
//! [`urdf`] (one test binary for both).

#[path = "config_robots/pointing.rs"]
mod pointing;
#[path = "config_robots/urdf.rs"]
mod urdf;

use std::path::{Path, PathBuf};

use motiongen_kinematics::config::{
    load_robot, parse_robot, ConfigError, ConfigErrorKind, RobotModel, RobotSpec,
};
use motiongen_kinematics::hexapod::{HexapodLimits, HexapodModel};
use motiongen_kinematics::serial::{DhConvention, SerialModel};
use nalgebra::{Matrix3, Vector3};

const HEX: &str = include_str!("../../../config/robots/hexapod_icinco2021.toml");
const POINTS: &str = include_str!("../../../config/robots/hexapod_icinco2021_points.toml");
const UR5: &str = include_str!("../../../config/robots/ur5.toml");

fn robots_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/robots")
}

fn load(name: &str) -> RobotSpec {
    let path = robots_dir().join(name);
    load_robot(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn hexapod(spec: &RobotSpec) -> HexapodModel {
    *spec.model.as_hexapod().expect("a hexapod")
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    a == b || (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

fn assert_vec_close(a: &Vector3<f64>, b: &Vector3<f64>, what: &str) {
    assert!((a - b).amax() < 1e-12, "{what}: {a:?} vs {b:?}");
}

fn assert_mat_close(a: &Matrix3<f64>, b: &Matrix3<f64>, what: &str) {
    assert!((a - b).amax() < 1e-12, "{what}: {a:?} vs {b:?}");
}

fn assert_limits_close(a: &HexapodLimits, b: &HexapodLimits) {
    let pairs = [
        (a.stroke_min_m, b.stroke_min_m),
        (a.stroke_max_m, b.stroke_max_m),
        (a.stroke_qd_max_m_s, b.stroke_qd_max_m_s),
        (a.stroke_qdd_max_m_s2, b.stroke_qdd_max_m_s2),
        (a.passive_qd_max_rad_s, b.passive_qd_max_rad_s),
        (a.passive_qdd_max_rad_s2, b.passive_qdd_max_rad_s2),
        (a.universal_q_max_rad, b.universal_q_max_rad),
        (a.spherical_q_max_rad, b.spherical_q_max_rad),
    ];
    for (k, (x, y)) in pairs.iter().enumerate() {
        assert!(close(*x, *y, 1e-12), "limit {k}: {x} vs {y}");
    }
}

fn assert_hexapod_close(got: &HexapodModel, want: &HexapodModel) {
    for i in 0..6 {
        assert_vec_close(
            &got.base_points_m[i],
            &want.base_points_m[i],
            &format!("A_{}", i + 1),
        );
        assert_vec_close(
            &got.platform_points_m[i],
            &want.platform_points_m[i],
            &format!("B_{}", i + 1),
        );
        assert_mat_close(
            &got.base_frames[i],
            &want.base_frames[i],
            &format!("base frame {}", i + 1),
        );
        assert_mat_close(
            &got.platform_frames[i],
            &want.platform_frames[i],
            &format!("coupling frame {}", i + 1),
        );
    }
    assert_limits_close(&got.limits, &want.limits);
}

#[test]
fn every_shipped_robot_file_parses_and_is_named_after_its_file() {
    let mut n = 0;
    for entry in std::fs::read_dir(robots_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let spec = load_robot(&path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(spec.name, path.file_stem().unwrap().to_str().unwrap());
            assert!(!spec.description.is_empty(), "{}", path.display());
            n += 1;
        }
    }
    assert!(n >= 4, "expected the shipped robot files, found {n}");
}

#[test]
fn icinco2021_file_is_the_paper_model() {
    let spec = load("hexapod_icinco2021.toml");
    assert!(!spec.mounting.upside_down);
    assert_hexapod_close(&hexapod(&spec), &HexapodModel::icinco2021());
    // Table 1 in the units it is printed in, independent of the fixture.
    let l = hexapod(&spec).limits;
    assert!(close(l.passive_qd_max_rad_s.to_degrees(), 45.0, 1e-12));
    assert!((l.passive_qdd_max_rad_s2.to_degrees() - 1146.0).abs() < 0.1);
    assert!(l.universal_q_max_rad.is_infinite() && l.spherical_q_max_rad.is_infinite());
}

#[test]
fn traj_file_is_the_sec_6_2_variant() {
    let spec = load("hexapod_icinco2021_traj.toml");
    assert!(spec.mounting.upside_down);
    let m = hexapod(&spec);
    let want = HexapodModel::parametric(0.6, 0.15, 0.1, HexapodLimits::ICINCO2021);
    assert_hexapod_close(&m, &want);
    // Independent of the fixture: B_1 = (0.15, -0.05, 0), B_2 = (0.15, 0.05, 0).
    assert_vec_close(
        &m.platform_points_m[0],
        &Vector3::new(0.15, -0.05, 0.0),
        "B_1",
    );
    assert_vec_close(
        &m.platform_points_m[1],
        &Vector3::new(0.15, 0.05, 0.0),
        "B_2",
    );
    assert_vec_close(&m.base_points_m[0], &Vector3::new(0.6, 0.0, 0.0), "A_1");
}

#[test]
fn explicit_points_form_gives_the_same_model() {
    let spec = load("hexapod_icinco2021_points.toml");
    assert_hexapod_close(&hexapod(&spec), &HexapodModel::icinco2021());
}

#[test]
fn omitted_frame_angles_default_to_rz_90_plus_azimuth() {
    let text = POINTS
        .lines()
        .filter(|l| !l.contains("_frame_cardan_deg"))
        .collect::<Vec<_>>()
        .join("\n");
    let m = hexapod(&parse_robot(&text, "t.toml").unwrap());
    let want = HexapodModel::icinco2021();
    for i in 0..6 {
        // The base frames of the parametric model are exactly that.
        assert_mat_close(&m.base_frames[i], &want.base_frames[i], "base frame");
        let b = m.platform_points_m[i];
        let rz = 90f64.to_radians() + b.y.atan2(b.x);
        let (s, c) = rz.sin_cos();
        let r = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        assert_mat_close(&m.platform_frames[i], &r, "coupling frame");
    }
}

#[test]
fn angular_offsets_turn_the_parametric_patterns() {
    let text = HEX.replace(
        "platform_pair_distance_m = 0.1",
        "platform_pair_distance_m = 0.1\nbase_angle_offset_deg = 30\nplatform_angle_offset_rad = 0.5",
    );
    let m = hexapod(&parse_robot(&text, "t.toml").unwrap());
    let a = 30f64.to_radians();
    assert_vec_close(
        &m.base_points_m[0],
        &Vector3::new(0.6 * a.cos(), 0.6 * a.sin(), 0.0),
        "A_1",
    );
    let (s, c) = 0.5f64.sin_cos();
    assert_vec_close(
        &m.platform_points_m[0],
        &Vector3::new(0.2 * c + 0.05 * s, 0.2 * s - 0.05 * c, 0.0),
        "B_1",
    );
}

#[test]
fn ur5_file_matches_the_fixture() {
    let spec = load("ur5.toml");
    let RobotModel::Serial(m) = spec.model else {
        panic!("not a serial arm")
    };
    let want = SerialModel::ur5();
    assert_eq!(m.convention, DhConvention::Standard);
    for j in 0..6 {
        assert!(close(m.a_m[j], want.a_m[j], 1e-15), "a[{j}]");
        assert!(close(m.d_m[j], want.d_m[j], 1e-15), "d[{j}]");
        assert!(
            close(m.alpha_rad[j], want.alpha_rad[j], 1e-12),
            "alpha[{j}]"
        );
        assert!(
            close(m.theta_offset_rad[j], want.theta_offset_rad[j], 1e-12),
            "offset[{j}]"
        );
        let (l, w) = (&m.limits, &want.limits);
        assert!(close(l.q_min_rad[j], w.q_min_rad[j], 1e-12), "q_min[{j}]");
        assert!(close(l.q_max_rad[j], w.q_max_rad[j], 1e-12), "q_max[{j}]");
        assert!(
            close(l.qd_max_rad_s[j], w.qd_max_rad_s[j], 1e-12),
            "qd_max[{j}]"
        );
        assert!(
            close(l.qdd_max_rad_s2[j], w.qdd_max_rad_s2[j], 1e-12),
            "qdd_max[{j}]"
        );
    }
    assert_eq!(m.base, want.base);
    assert_eq!(m.tool, want.tool);
    // The manufacturer's figures in their printed units.
    assert!((m.limits.qd_max_rad_s[0].to_degrees() - 180.0).abs() < 0.1);
    assert!((m.limits.qdd_max_rad_s2[0].to_degrees() - 860.0).abs() < 1.0);
}

#[test]
fn base_and_tool_frames_are_read() {
    let text = UR5.replace(
        "# Base and tool frames",
        "[base]\nposition_m = [0.1, 0.2, 0.3]\ncardan_deg = [0, 0, 90]\n[tool]\nposition_m = [0, 0, 0.05]\n# Base and tool frames",
    );
    let RobotModel::Serial(m) = parse_robot(&text, "t.toml").unwrap().model else {
        panic!("not a serial arm")
    };
    let p = m.base * nalgebra::Point3::new(1.0, 0.0, 0.0);
    assert!(
        (p.coords - Vector3::new(0.1, 1.2, 0.3)).amax() < 1e-12,
        "{p:?}"
    );
    assert!((m.tool.translation.vector - Vector3::new(0.0, 0.0, 0.05)).amax() < 1e-15);
}

// ----------------------------------------------------------------------------------------------
// Refusals
// ----------------------------------------------------------------------------------------------

/// Replaces the first line of `base` that starts with `old` by `new` (which may span lines);
/// returns the text and the 1-based number of that line.
fn edit(base: &str, old: &str, new: &str) -> (String, usize) {
    let mut out = Vec::new();
    let mut at = None;
    for (i, l) in base.lines().enumerate() {
        if at.is_none() && l.starts_with(old) {
            at = Some(i + 1);
            out.push(new);
        } else {
            out.push(l);
        }
    }
    (
        out.join("\n"),
        at.unwrap_or_else(|| panic!("no line starts with {old:?}")),
    )
}

fn line_of(text: &str, start: &str) -> usize {
    1 + text
        .lines()
        .position(|l| l.starts_with(start))
        .unwrap_or_else(|| panic!("no line starts with {start:?}"))
}

fn refuse(text: &str) -> ConfigError {
    match parse_robot(text, "t.toml") {
        Ok(spec) => panic!("accepted: {spec:?}"),
        Err(e) => e,
    }
}

#[track_caller]
fn check(e: &ConfigError, kind: ConfigErrorKind, line: usize, field: &str, msg: &str) {
    let shown = e.to_string();
    assert_eq!(e.kind, kind, "{shown}");
    assert_eq!(e.line, line, "{shown}");
    assert_eq!(e.field, field, "{shown}");
    assert!(
        e.message.contains(msg),
        "{shown}\n  does not contain {msg:?}"
    );
    assert!(shown.starts_with(&format!("t.toml:{line}:")), "{shown}");
    if !field.is_empty() {
        assert!(shown.contains(&format!(" field '{field}': ")), "{shown}");
    }
}

use ConfigErrorKind::{Invalid, Schema, Syntax};

#[test]
fn display_format_names_file_line_column_and_field() {
    let (text, line) = edit(HEX, "stroke_min_m", "stroke_min_m = -0.1");
    let e = parse_robot(&text, "config/robots/x.toml").unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "config/robots/x.toml:{line}:16: field 'limits.stroke_min_m': must be > 0 (got -0.1)"
        )
    );
    assert_eq!((e.kind, e.column), (Invalid, 16));
}

#[test]
fn syntax_errors() {
    let (t, l) = edit(HEX, "stroke_max_m", "stroke_max_m = 1.2 m");
    check(&refuse(&t), Syntax, l, "", "TOML syntax error");
    let (t, l) = edit(
        HEX,
        "stroke_max_m",
        "stroke_max_m = 1.2\nstroke_max_m = 1.3",
    );
    check(&refuse(&t), Syntax, l + 1, "", "duplicate key");
}

#[test]
fn unknown_keys_are_refused() {
    let (t, l) = edit(HEX, "stroke_max_m", "stroke_max_m = 1.2\nfoo = 1");
    check(&refuse(&t), Schema, l + 1, "limits.foo", "unknown field");
    let t = format!("{HEX}\n[controller]\ngain = 1\n");
    check(
        &refuse(&t),
        Schema,
        line_of(&t, "[controller]"),
        "controller",
        "unknown field",
    );
    let (t, l) = edit(
        POINTS,
        "base_point_m = [0.6, 0.0, 0.0]",
        "base_point_mm = [600, 0, 0]",
    );
    check(
        &refuse(&t),
        Schema,
        l,
        "geometry.legs[0].base_point_mm",
        "unknown field",
    );
    // Tables of the other robot kind are unknown too.
    let t = format!("{UR5}\n[geometry]\nbase_radius_m = 0.6\n");
    check(
        &refuse(&t),
        Schema,
        line_of(&t, "[geometry]"),
        "geometry",
        "unknown field",
    );
}

#[test]
fn wrong_units_are_unknown_fields_with_a_hint() {
    let (t, l) = edit(HEX, "stroke_min_m", "stroke_min_mm = 600");
    let e = refuse(&t);
    check(
        &e,
        Schema,
        l,
        "limits.stroke_min_mm",
        "wrong unit? this field is spelled `stroke_min_m`",
    );
    let (t, l) = edit(HEX, "base_radius_m", "base_radius_deg = 0.6");
    check(
        &refuse(&t),
        Schema,
        l,
        "geometry.base_radius_deg",
        "`base_radius_m`",
    );
    let (t, l) = edit(HEX, "passive_qd_max_deg_s", "passive_qd_max_deg = 45");
    check(
        &refuse(&t),
        Schema,
        l,
        "limits.passive_qd_max_deg",
        "`passive_qd_max_deg_s` or `passive_qd_max_rad_s`",
    );
}

#[test]
fn missing_tables_and_fields_are_refused() {
    let t = HEX.split("[limits]").next().unwrap();
    check(&refuse(t), Schema, 1, "limits", "required field is missing");
    let (t, _) = edit(HEX, "stroke_max_m", "");
    check(
        &refuse(&t),
        Schema,
        line_of(&t, "[limits]"),
        "limits.stroke_max_m",
        "missing",
    );
    let (t, _) = edit(HEX, "passive_qd_max_deg_s", "");
    check(
        &refuse(&t),
        Schema,
        line_of(&t, "[limits]"),
        "limits.passive_qd_max_deg_s",
        "give `passive_qd_max_deg_s` or `passive_qd_max_rad_s`",
    );
    let (t, _) = edit(HEX, "platform_radius_m", "");
    check(
        &refuse(&t),
        Schema,
        line_of(&t, "[geometry]"),
        "geometry.platform_radius_m",
        "missing",
    );
    let (t, _) = edit(HEX, "name = ", "");
    check(
        &refuse(&t),
        Schema,
        line_of(&t, "[robot]"),
        "robot.name",
        "missing",
    );
    let (t, _) = edit(UR5, "alpha_deg", "");
    check(
        &refuse(&t),
        Schema,
        line_of(&t, "[dh]"),
        "dh.alpha_deg",
        "missing",
    );
    let (t, _) = edit(HEX, "kind = ", "");
    check(
        &refuse(&t),
        Schema,
        line_of(&t, "[robot]"),
        "robot.kind",
        "missing",
    );
    let (t, _) = edit(HEX, "[robot]", "[robot_]");
    check(&refuse(&t), Schema, 1, "robot", "required table is missing");
}

#[test]
fn a_unit_given_twice_is_refused() {
    let (t, l) = edit(
        HEX,
        "passive_qd_max_deg_s",
        "passive_qd_max_deg_s = 45.0\npassive_qd_max_rad_s = 0.785",
    );
    check(
        &refuse(&t),
        Schema,
        l + 1,
        "limits.passive_qd_max_rad_s",
        "give only one of",
    );
}

#[test]
fn zero_negative_and_non_finite_values_are_refused() {
    let cases: &[(&str, &str, &str, &str)] = &[
        (
            "stroke_qd_max_m_s",
            "stroke_qd_max_m_s = 0",
            "limits.stroke_qd_max_m_s",
            "must be > 0 (got 0)",
        ),
        (
            "stroke_qdd_max_m_s2",
            "stroke_qdd_max_m_s2 = inf",
            "limits.stroke_qdd_max_m_s2",
            "must be finite (got inf)",
        ),
        (
            "passive_qdd_max_rad_s2",
            "passive_qdd_max_rad_s2 = -20",
            "limits.passive_qdd_max_rad_s2",
            "must be > 0 (got -20)",
        ),
        (
            "passive_qd_max_deg_s",
            "passive_qd_max_deg_s = nan",
            "limits.passive_qd_max_deg_s",
            "must be finite (got NaN)",
        ),
        (
            "base_radius_m",
            "base_radius_m = nan",
            "geometry.base_radius_m",
            "must be finite (got NaN)",
        ),
        (
            "platform_radius_m",
            "platform_radius_m = 0.0",
            "geometry.platform_radius_m",
            "must be > 0 (got 0)",
        ),
        (
            "platform_pair_distance_m",
            "platform_pair_distance_m = 0",
            "geometry.platform_pair_distance_m",
            "must be > 0 (got 0)",
        ),
    ];
    for (old, new, field, msg) in cases {
        let (t, l) = edit(HEX, old, new);
        check(&refuse(&t), Invalid, l, field, msg);
    }
    let (t, l) = edit(
        POINTS,
        "base_point_m = [0.6, 0.0, 0.0]",
        "base_point_m = [0.6, nan, 0.0]",
    );
    check(
        &refuse(&t),
        Invalid,
        l,
        "geometry.legs[0].base_point_m[1]",
        "must be finite",
    );
    let (t, l) = edit(
        UR5,
        "qd_max_rad_s",
        "qd_max_rad_s = [3.14, 3.14, 3.14, 3.14, 3.14, 0]",
    );
    let e = refuse(&t);
    check(
        &e,
        Invalid,
        l,
        "limits.qd_max_rad_s[5]",
        "must be > 0 (got 0)",
    );
    assert_eq!(e.column, 47);
}

#[test]
fn min_not_below_max_is_refused() {
    let (t, l) = edit(HEX, "stroke_min_m", "stroke_min_m = 1.2");
    check(
        &refuse(&t),
        Invalid,
        l,
        "limits.stroke_min_m",
        "must be < limits.stroke_max_m = 1.2 (got 1.2)",
    );
    let (t, l) = edit(
        UR5,
        "q_min_deg",
        "q_min_deg = [-360, -360, 400, -360, -360, -360]",
    );
    let e = refuse(&t);
    check(
        &e,
        Invalid,
        l,
        "limits.q_min_deg[2]",
        "must be < limits.q_max_deg[2] = 360 (got 400)",
    );
    assert_eq!(e.column, 26);
}

#[test]
fn coincident_joint_points_are_refused() {
    // Leg 4's base point onto leg 2's.
    let (t, l) = edit(
        POINTS,
        "base_point_m = [-0.6, 0.0, 0.0]",
        "base_point_m = [0.3, 0.5196152422706632, 0.0]",
    );
    check(
        &refuse(&t),
        Invalid,
        l,
        "geometry.legs[3].base_point_m",
        "base point of leg 4 coincides with that of leg 2",
    );
    let (t, l) = edit(
        POINTS,
        "platform_point_m = [0.2, 0.05, 0.0]",
        "platform_point_m = [0.2, -0.05, 0.0]",
    );
    check(
        &refuse(&t),
        Invalid,
        l,
        "geometry.legs[1].platform_point_m",
        "platform point of leg 2 coincides with that of leg 1",
    );
    // Parametric: neighbouring pairs meet at a pair distance of 2·√3·r_p.
    let d = 2.0 * 3f64.sqrt() * 0.2;
    let (t, l) = edit(
        HEX,
        "platform_pair_distance_m",
        &format!("platform_pair_distance_m = {d}"),
    );
    check(
        &refuse(&t),
        Invalid,
        l,
        "geometry.platform_pair_distance_m",
        "coincides",
    );
}

#[test]
fn explicit_geometry_needs_six_legs_and_no_parametric_fields() {
    let sixth = POINTS.match_indices("[[geometry.legs]]").nth(5).unwrap().0;
    let chain = POINTS.find("[leg_chain]").unwrap();
    let t = format!("{}{}", &POINTS[..sixth], &POINTS[chain..]);
    check(
        &refuse(&t),
        Invalid,
        line_of(&t, "[[geometry.legs]]"),
        "geometry.legs",
        "exactly 6 legs (got 5)",
    );
    let first = POINTS.find("[[geometry.legs]]").unwrap();
    let t = format!(
        "{}[geometry]\nbase_radius_m = 0.6\n\n{}",
        &POINTS[..first],
        &POINTS[first..]
    );
    check(
        &refuse(&t),
        Schema,
        line_of(&t, "base_radius_m"),
        "geometry.base_radius_m",
        "not allowed together with [[geometry.legs]]",
    );
    let t = HEX.replace(
        "base_radius_m = 0.6\nplatform_radius_m = 0.2\nplatform_pair_distance_m = 0.1\n",
        "",
    );
    check(
        &refuse(&t),
        Schema,
        line_of(&t, "[geometry]"),
        "geometry.base_radius_m",
        "missing",
    );
}

#[test]
fn only_the_supported_leg_chain_is_accepted() {
    let (t, l) = edit(
        HEX,
        "mdh_alpha_deg",
        "mdh_alpha_deg = [0, 90, 0, 0, 90, 90]",
    );
    check(
        &refuse(&t),
        Invalid,
        l,
        "leg_chain.mdh_alpha_deg",
        "unsupported leg chain: a 6-UPS leg (universal, prismatic along z3, spherical) has modified-DH alpha = (0, 90, 90, 0, 90, 90) deg, got (0, 90, 0, 0, 90, 90) deg",
    );
    let (t, l) = edit(HEX, "mdh_alpha_deg", "mdh_alpha_deg = [0, 90, 90]");
    check(
        &refuse(&t),
        Schema,
        l,
        "leg_chain.mdh_alpha_deg",
        "invalid length 3",
    );
    // The same chain in radians is accepted.
    let (t, _) = edit(
        HEX,
        "mdh_alpha_deg",
        "mdh_alpha_rad = [0, 1.5707963267948966, 1.5707963267948966, 0, 1.5707963267948966, 1.5707963267948966]",
    );
    parse_robot(&t, "t.toml").unwrap();
}

#[test]
fn wrong_types_lengths_and_enum_values_are_refused() {
    let (t, l) = edit(HEX, "stroke_min_m", "stroke_min_m = \"0.6\"");
    check(
        &refuse(&t),
        Schema,
        l,
        "limits.stroke_min_m",
        "invalid type",
    );
    let (t, l) = edit(UR5, "a_m", "a_m = [0.0, -0.425, -0.39225, 0.0, 0.0]");
    check(&refuse(&t), Schema, l, "dh.a_m", "invalid length 5");
    let (t, l) = edit(UR5, "convention", "convention = \"craig\"");
    check(
        &refuse(&t),
        Schema,
        l,
        "dh.convention",
        "unknown variant `craig`",
    );
    let (t, l) = edit(HEX, "kind", "kind = \"delta\"");
    check(
        &refuse(&t),
        Schema,
        l,
        "robot.kind",
        "unknown robot kind `delta`",
    );
}

#[test]
fn unreadable_file_is_an_io_error_without_position() {
    let path = robots_dir().join("no_such_robot.toml");
    let e = load_robot(&path).unwrap_err();
    assert_eq!((e.kind, e.line, e.column), (ConfigErrorKind::Io, 0, 0));
    assert!(e
        .to_string()
        .starts_with(&format!("{}: cannot read robot file", path.display())));
}

#[test]
fn toml_field_at_names_table_and_key_of_the_error_line() {
    use motiongen_kinematics::config::toml_field_at;
    let text = "name = \"x\"\n[loop]\nperiod_ns = 1\n# c\nsetpoint_timeout_ms = \"50 ms\"\n[a.b]\n\"k\" = 2\n";
    let at = |needle: &str| text.find(needle).unwrap();
    assert_eq!(
        toml_field_at(text, at("\"50 ms\"")).as_deref(),
        Some("loop.setpoint_timeout_ms")
    );
    assert_eq!(
        toml_field_at(text, at("period_ns")).as_deref(),
        Some("loop.period_ns")
    );
    assert_eq!(toml_field_at(text, at("\"x\"")).as_deref(), Some("name"));
    assert_eq!(toml_field_at(text, at("\"k\"")).as_deref(), Some("a.b.k"));
    assert_eq!(toml_field_at(text, at("[loop]")), None);
    assert_eq!(toml_field_at(text, at("# c")), None);
}

/// `kind = "urdf"`: `config/robots/ur5_urdf.toml` (the URDF beside it, acceleration limits from
/// the robot file) is `SerialModel::ur5()` — limits, FK and Jacobian over seeded q to 1e-12.
#[test]
fn ur5_urdf_robot_file_is_the_dh_ur5() {
    let spec = load("ur5_urdf.toml");
    assert_eq!(spec.name, "ur5_urdf");
    let m = *spec.model.as_serial().expect("a serial arm");
    let want = SerialModel::ur5();
    assert_eq!(m.limits, want.limits);
    let (dp, dr, dj) = urdf::max_model_diff(&m, &want, 500, 7);
    assert!(
        dp < 1e-12 && dr < 1e-12 && dj < 1e-12,
        "position {dp:e}, rotation {dr:e}, Jacobian {dj:e}"
    );
}

/// A URDF robot file names its URDF; errors point at the robot file's field (and carry the
/// URDF's own position and element in the message).
#[test]
fn bad_urdf_robot_files_name_the_field() {
    let dir = std::env::temp_dir().join(format!("motiongen-urdf-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(robots_dir().join("ur5.urdf"), dir.join("ur5.urdf")).unwrap();
    let good = std::fs::read_to_string(robots_dir().join("ur5_urdf.toml")).unwrap();
    let case = |name: &str, text: String| -> ConfigError {
        let p = dir.join(format!("{name}.toml"));
        std::fs::write(&p, text).unwrap();
        load_robot(&p).expect_err(name)
    };
    let e = case("no_file", good.replace("\"ur5.urdf\"", "\"missing.urdf\""));
    assert_eq!(
        (e.kind, e.field.as_str()),
        (ConfigErrorKind::Invalid, "urdf.file"),
        "{e}"
    );
    assert!(e.message.contains("missing.urdf"), "{e}");
    let e = case("tip", good.replace("\"tool0\"", "\"tool9\""));
    assert_eq!(e.field, "urdf.tip_link", "{e}");
    assert!(e.message.contains("tool9"), "{e}");
    assert!(e.line > 0, "{e}");
    let e = case("base", good.replace("\"base_link\"", "\"base9\""));
    assert_eq!(e.field, "urdf.base_link", "{e}");
    let e = case("qdd", good.replace("[15.0, 15.0,", "[15.0, -1.0,"));
    assert_eq!(e.field, "limits.qdd_max_rad_s2[1]", "{e}");
    let e = case("no_qdd", good.replace("qdd_max_rad_s2", "# qdd_max_rad_s2"));
    assert_eq!(e.kind, ConfigErrorKind::Schema, "{e}");
    let e = case(
        "unknown",
        good.replace("[urdf]", "[urdf]\nconvention = \"standard\""),
    );
    assert_eq!(e.kind, ConfigErrorKind::Schema, "{e}");
    // parse_robot reads no files: refused by name.
    let e = parse_robot(&good, "ur5_urdf.toml").expect_err("needs the URDF");
    assert_eq!(e.field, "urdf.file", "{e}");
    assert!(e.message.contains("load_robot"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn spherical_joints_are_ball_joints_unless_the_file_says_gimbal() {
    use motiongen_kinematics::hexapod::SphericalJoint;
    use motiongen_kinematics::pointing::PointingModel;
    let of = |text: &str| match parse_robot(text, "t.toml").unwrap().model {
        RobotModel::Hexapod(m) => m,
        _ => panic!("not a hexapod"),
    };
    // Absent: ball joints, the spherical angles 6i+3..6i+5 checked on their rotation.
    let m = of(HEX);
    assert_eq!(m.limits.spherical_joint, SphericalJoint::Ball);
    assert_eq!(
        PointingModel::<36>::ball_joints(&m),
        &[3, 9, 15, 21, 27, 33]
    );
    assert!(
        PointingModel::<36>::in_ball_joint(&m, 17) && !PointingModel::<36>::in_ball_joint(&m, 14)
    );
    let (w, a) = PointingModel::<36>::ball_limits(&m);
    let v = 45f64.to_radians();
    assert!(
        (w - 5f64.sqrt() * v).abs() < 1e-12
            && (a - (5f64.sqrt() * 20.0 + 3.0 * v * v)).abs() < 1e-12
    );
    // "gimbal": per angle, no ball joints.
    let (t, _) = edit(
        HEX,
        "stroke_min_m",
        "stroke_min_m = 0.6\nspherical_joint = \"gimbal\"",
    );
    let g = of(&t);
    assert_eq!(g.limits.spherical_joint, SphericalJoint::Gimbal);
    assert!(PointingModel::<36>::ball_joints(&g).is_empty());
    // Anything else is refused with its line and field.
    let (t, l) = edit(
        HEX,
        "stroke_min_m",
        "stroke_min_m = 0.6\nspherical_joint = \"pins\"",
    );
    check(
        &refuse(&t),
        Invalid,
        l + 1,
        "limits.spherical_joint",
        "must be \"ball\" or \"gimbal\"",
    );
}
