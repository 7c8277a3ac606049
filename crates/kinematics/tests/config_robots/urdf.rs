//! URDF import: the shipped `config/robots/ur5.urdf` is `SerialModel::ur5()` (FK and Jacobian
//! to 1e-12), the imported model's Jacobian agrees with finite differences of its own FK, fixed
//! joints are folded wherever they stand, and every kind of bad URDF is refused with its kind
//! and the element's name.

use std::f64::consts::{PI, TAU};
use std::path::{Path, PathBuf};

use motiongen_kinematics::serial::{SerialModel, N_JOINTS};
use motiongen_kinematics::urdf::{UrdfChain, UrdfError, UrdfErrorKind};
use nalgebra::{
    Isometry3, Matrix3, Matrix6, SMatrix, SVector, Translation3, UnitQuaternion, Vector3, Vector6,
};

const UR5_URDF: &str = include_str!("../../../../config/robots/ur5.urdf");
const SRC: &str = "ur5.urdf";

/// SplitMix64: deterministic, so every failure is reproducible.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    fn vec<const N: usize>(&mut self, lo: f64, hi: f64) -> SVector<f64, N> {
        SVector::<f64, N>::from_fn(|_, _| self.uniform(lo, hi))
    }
}

fn chain(base: &str, tip: &str) -> UrdfChain {
    UrdfChain {
        base_link: base.to_owned(),
        tip_link: tip.to_owned(),
        tool: None,
        qdd_max_rad_s2: [15.0; N_JOINTS],
    }
}

fn ur5_chain() -> UrdfChain {
    chain("base_link", "tool0")
}

fn import(text: &str, c: &UrdfChain) -> SerialModel {
    SerialModel::from_urdf_str(text, SRC, c).unwrap_or_else(|e| panic!("{e}"))
}

fn refused(text: &str, c: &UrdfChain) -> UrdfError {
    match SerialModel::from_urdf_str(text, SRC, c) {
        Ok(_) => panic!("accepted a bad URDF"),
        Err(e) => e,
    }
}

/// Asserts the kind, that the error's element and its message name `name`, and prints it.
fn assert_refused(e: &UrdfError, kind: UrdfErrorKind, name: &str) {
    let shown = e.to_string();
    println!("{shown}");
    assert_eq!(e.kind, kind, "{shown}");
    assert!(e.element.contains(name), "element of `{shown}`");
    assert!(
        shown.contains(&format!("'{name}'")),
        "`{shown}` names {name}"
    );
    assert!(shown.starts_with(SRC), "`{shown}` names the source");
}

/// `text` with `old` replaced by `new` once inside `<joint name="joint">…</joint>`.
fn edit_joint(text: &str, joint: &str, old: &str, new: &str) -> String {
    let open = format!("<joint name=\"{joint}\"");
    let start = text.find(&open).expect("joint in the text");
    let end = start + text[start..].find("</joint>").expect("joint closed");
    let body = &text[start..end];
    assert_eq!(body.matches(old).count(), 1, "`{old}` once in {joint}");
    format!(
        "{}{}{}",
        &text[..start],
        body.replacen(old, new, 1),
        &text[end..]
    )
}

/// `text` with `extra` inserted before `</robot>`.
fn with(text: &str, extra: &str) -> String {
    text.replacen("</robot>", &format!("{extra}\n</robot>"), 1)
}

/// 1-based line of the first line containing `needle`.
fn line_with(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .expect("needle in the text")
        + 1
}

fn max_abs_diff<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
) -> f64 {
    (a - b).abs().max()
}

/// The pose of a URDF `<origin xyz rpy>`, built with nalgebra's roll-pitch-yaw (independent of
/// the loader's own rpy code).
fn iso(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// Max |FK| and |J_geo| differences of two models over `n` random q ∈ [−2π, 2π]⁶.
pub(super) fn max_model_diff(
    a: &SerialModel,
    b: &SerialModel,
    n: usize,
    seed: u64,
) -> (f64, f64, f64) {
    let mut rng = Rng(seed);
    let (mut dp, mut dr, mut dj) = (0.0_f64, 0.0_f64, 0.0_f64);
    for _ in 0..n {
        let q = rng.vec::<6>(-TAU, TAU);
        let (ra, pa) = a.fk_rot_pos(&q);
        let (rb, pb) = b.fk_rot_pos(&q);
        dp = dp.max(max_abs_diff(&pa, &pb));
        dr = dr.max(max_abs_diff(&ra, &rb));
        dj = dj.max(max_abs_diff(&a.jacobian_geo(&q), &b.jacobian_geo(&q)));
    }
    (dp, dr, dj)
}

// ------------------------------------------------------------------------------------------
// The shipped UR5
// ------------------------------------------------------------------------------------------

#[test]
fn shipped_ur5_urdf_is_the_dh_ur5() {
    let urdf = import(UR5_URDF, &ur5_chain());
    let dh = SerialModel::ur5();
    let (dp, dr, dj) = max_model_diff(&urdf, &dh, 2000, 1);
    println!("UR5 URDF vs DH over 2000 q: |dp| {dp:e} m, |dR| {dr:e}, |dJ| {dj:e}");
    assert!(dp < 1e-12, "position: {dp:e}");
    assert!(dr < 1e-12, "rotation: {dr:e}");
    assert!(dj < 1e-12, "Jacobian: {dj:e}");
    // The q = 0 pose in closed form (DESIGN.md §3 parameters), independent of the DH code.
    let (r0, p0) = urdf.fk_rot_pos(&Vector6::zeros());
    let p_want = Vector3::new(-0.425 - 0.39225, -(0.10915 + 0.0823), 0.089159 - 0.09465);
    assert!(max_abs_diff(&p0, &p_want) < 1e-15, "{p0}");
    let r_want = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
    assert!(max_abs_diff(&r0, &r_want) < 1e-15, "{r0}");
    // Limits: those of the DH fixture (and ur5.toml), accelerations from the caller.
    assert_eq!(urdf.limits, dh.limits);
    assert_eq!(urdf.base, Isometry3::identity());
    assert_eq!(urdf.tool, Isometry3::identity());
    assert!(urdf.chain.is_some() && dh.chain.is_none());
}

#[test]
fn file_variant_reads_the_shipped_file_and_names_it() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/robots/ur5.urdf");
    let from_file =
        SerialModel::from_urdf_file(&path, &ur5_chain()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(from_file, import(UR5_URDF, &ur5_chain()));
    let missing = PathBuf::from("/nonexistent/robot.urdf");
    let e = SerialModel::from_urdf_file(&missing, &ur5_chain()).expect_err("no such file");
    println!("{e}");
    assert_eq!(e.kind, UrdfErrorKind::Io);
    assert!(e
        .to_string()
        .starts_with("/nonexistent/robot.urdf: cannot read URDF file"));
}

#[test]
fn caller_tool_and_accelerations_are_taken() {
    let tool = iso([0.01, -0.02, 0.15], [0.2, -0.4, 1.0]);
    let c = UrdfChain {
        tool: Some(tool),
        qdd_max_rad_s2: [10.0, 11.0, 12.0, 13.0, 14.0, 15.0],
        ..ur5_chain()
    };
    let urdf = import(UR5_URDF, &c);
    let mut dh = SerialModel::ur5();
    dh.tool = tool;
    let (dp, dr, dj) = max_model_diff(&urdf, &dh, 1000, 2);
    assert!(
        dp < 1e-12 && dr < 1e-12 && dj < 1e-12,
        "{dp:e} {dr:e} {dj:e}"
    );
    assert_eq!(urdf.limits.qdd_max_rad_s2, c.qdd_max_rad_s2);
}

#[test]
fn jacobian_of_the_urdf_model_matches_finite_differences_of_its_fk() {
    let c = UrdfChain {
        tool: Some(iso([0.0, 0.03, 0.12], [0.0, 0.5, 0.0])),
        ..ur5_chain()
    };
    let m = import(UR5_URDF, &c);
    let mut rng = Rng(3);
    let h = 1e-6;
    let mut worst = 0.0_f64;
    for _ in 0..500 {
        let q = rng.vec::<6>(-PI, PI);
        let (r0, _) = m.fk_rot_pos(&q);
        let mut j_fd = Matrix6::zeros();
        for i in 0..N_JOINTS {
            let e = Vector6::ith(i, h);
            let (rp, pp) = m.fk_rot_pos(&(q + e));
            let (rm, pm) = m.fk_rot_pos(&(q - e));
            let v = (pp - pm) / (2.0 * h);
            // Base-frame angular velocity from Ṙ·Rᵀ.
            let w = (rp - rm) / (2.0 * h) * r0.transpose();
            j_fd.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            j_fd.fixed_view_mut::<3, 1>(3, i).copy_from(&Vector3::new(
                w[(2, 1)],
                w[(0, 2)],
                w[(1, 0)],
            ));
        }
        worst = worst.max(max_abs_diff(&m.jacobian_geo(&q), &j_fd));
        // And the time derivative of the Jacobian against differences of the Jacobian.
        let qd = rng.vec::<6>(-3.0, 3.0);
        let jd_fd = (m.jacobian_geo(&(q + qd * h)) - m.jacobian_geo(&(q - qd * h))) / (2.0 * h);
        let djd = max_abs_diff(&m.jacobian_geo_dot(&q, &qd), &jd_fd);
        assert!(djd < 1e-7, "J_geo dot vs FD: {djd:e}");
    }
    println!("UR5 URDF J_geo vs central differences over 500 q: {worst:e}");
    assert!(worst < 1e-8, "J_geo vs FD: {worst:e}");
}

// ------------------------------------------------------------------------------------------
// Fixed joints, axes, continuous joints
// ------------------------------------------------------------------------------------------

#[test]
fn fixed_joints_before_between_and_after_are_folded() {
    let (b_xyz, b_rpy) = ([0.3, -0.1, 0.8], [PI, 0.1, -0.7]);
    let (t_xyz, t_rpy) = ([0.0, 0.02, 0.1], [0.0, 0.5, 0.25]);
    // world → base_link (fixed) before the chain; wrist_2_joint's origin split into a fixed
    // translation to an extra link and a pure rotation; tool0 → tcp (fixed) after the chain.
    let mut t = edit_joint(
        UR5_URDF,
        "wrist_2_joint",
        "<parent link=\"wrist_1_link\"/>",
        "<parent link=\"wrist_1_mid\"/>",
    );
    t = edit_joint(
        &t,
        "wrist_2_joint",
        "<origin xyz=\"0 0 0.10915\" rpy=\"1.5707963267948966 0 0\"/>",
        "<origin rpy=\"1.5707963267948966 0 0\"/>",
    );
    let fmt3 = |v: [f64; 3]| format!("{:.17} {:.17} {:.17}", v[0], v[1], v[2]);
    t = with(
        &t,
        &format!(
            r#"
  <link name="world"/>
  <link name="wrist_1_mid"/>
  <link name="tcp"/>
  <joint name="world_joint" type="fixed">
    <parent link="world"/> <child link="base_link"/>
    <origin xyz="{}" rpy="{}"/>
  </joint>
  <joint name="wrist_1_mid_joint" type="fixed">
    <parent link="wrist_1_link"/> <child link="wrist_1_mid"/>
    <origin xyz="0 0 0.10915"/>
  </joint>
  <joint name="tcp_joint" type="fixed">
    <parent link="tool0"/> <child link="tcp"/>
    <origin xyz="{}" rpy="{}"/>
  </joint>"#,
            fmt3(b_xyz),
            fmt3(b_rpy),
            fmt3(t_xyz),
            fmt3(t_rpy)
        ),
    );
    let placed = iso(b_xyz, b_rpy);
    let tcp = iso(t_xyz, t_rpy);

    // world → tcp: every fixed joint folded; the model's base stays the identity (world).
    let m = import(&t, &chain("world", "tcp"));
    let mut want = SerialModel::ur5();
    want.base = placed;
    want.tool = tcp;
    let (dp, dr, dj) = max_model_diff(&m, &want, 1000, 4);
    println!("world -> tcp vs placed DH: {dp:e} {dr:e} {dj:e}");
    assert!(
        dp < 1e-12 && dr < 1e-12 && dj < 1e-12,
        "{dp:e} {dr:e} {dj:e}"
    );
    assert_eq!(m.base, Isometry3::identity());
    assert_eq!(m.tool, Isometry3::identity());

    // base_link → tool0 through the split link is still the bare UR5.
    let bare = import(&t, &ur5_chain());
    let (dp, dr, dj) = max_model_diff(&bare, &SerialModel::ur5(), 1000, 5);
    assert!(
        dp < 1e-12 && dr < 1e-12 && dj < 1e-12,
        "{dp:e} {dr:e} {dj:e}"
    );

    // A caller's tool composes after the folded tcp joint.
    let tool = iso([0.0, 0.0, 0.05], [0.3, 0.0, 0.0]);
    let with_tool = import(
        &t,
        &UrdfChain {
            tool: Some(tool),
            ..chain("world", "tcp")
        },
    );
    want.tool = tcp * tool;
    let (dp, dr, dj) = max_model_diff(&with_tool, &want, 500, 6);
    assert!(
        dp < 1e-12 && dr < 1e-12 && dj < 1e-12,
        "{dp:e} {dr:e} {dj:e}"
    );
}

#[test]
fn axis_is_normalised_and_its_sign_turns_the_joint_the_other_way() {
    let t = edit_joint(
        UR5_URDF,
        "elbow_joint",
        "<axis xyz=\"0 0 1\"/>",
        "<axis xyz=\"0 0 -2.5\"/>",
    );
    let m = import(&t, &ur5_chain());
    let dh = SerialModel::ur5();
    let mut rng = Rng(7);
    for _ in 0..200 {
        let q = rng.vec::<6>(-PI, PI);
        let mut q_dh = q;
        q_dh[2] = -q[2];
        let (ra, pa) = m.fk_rot_pos(&q);
        let (rb, pb) = dh.fk_rot_pos(&q_dh);
        assert!(max_abs_diff(&pa, &pb) < 1e-12 && max_abs_diff(&ra, &rb) < 1e-12);
    }
    let chain = m.chain.expect("a general chain");
    assert!((chain.axis[2] - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-15);
}

#[test]
fn continuous_joint_is_unlimited_in_position_and_keeps_its_velocity_limit() {
    let t = edit_joint(
        UR5_URDF,
        "wrist_3_joint",
        "type=\"revolute\"",
        "type=\"continuous\"",
    );
    let t = edit_joint(
        &t,
        "wrist_3_joint",
        "lower=\"-6.2831853071795862\" upper=\"6.2831853071795862\" ",
        "",
    );
    let m = import(&t, &ur5_chain());
    assert_eq!(m.limits.q_min_rad[5], f64::NEG_INFINITY);
    assert_eq!(m.limits.q_max_rad[5], f64::INFINITY);
    assert_eq!(
        m.limits.qd_max_rad_s[5],
        SerialModel::ur5().limits.qd_max_rad_s[5]
    );
    assert_eq!(m.limits.q_min_rad[4], -TAU);
    let (dp, dr, dj) = max_model_diff(&m, &SerialModel::ur5(), 200, 8);
    assert!(dp < 1e-12 && dr < 1e-12 && dj < 1e-12);
}

// ------------------------------------------------------------------------------------------
// Bad URDFs
// ------------------------------------------------------------------------------------------

#[test]
fn unknown_base_link_is_refused() {
    let e = refused(UR5_URDF, &chain("base", "tool0"));
    assert_refused(&e, UrdfErrorKind::UnknownLink, "base");
    assert!(e.message.contains("base link"), "{e}");
}

#[test]
fn unknown_tip_link_is_refused() {
    let e = refused(UR5_URDF, &chain("base_link", "flange"));
    assert_refused(&e, UrdfErrorKind::UnknownLink, "flange");
    assert!(e.message.contains("tip link"), "{e}");
}

#[test]
fn tip_above_base_is_refused() {
    let e = refused(UR5_URDF, &chain("tool0", "base_link"));
    assert_refused(&e, UrdfErrorKind::NotBelowBase, "base_link");
    assert!(e.message.contains("'tool0'"), "{e}");
    assert_eq!(e.line, line_with(UR5_URDF, "<link name=\"base_link\""));
}

#[test]
fn tip_on_another_branch_is_refused() {
    // A camera on the shoulder: a branch beside the arm.
    let t = with(
        UR5_URDF,
        r#"  <link name="camera_link"/>
  <joint name="camera_joint" type="fixed">
    <parent link="shoulder_link"/> <child link="camera_link"/>
    <origin xyz="0.1 0 0.2"/>
  </joint>"#,
    );
    import(&t, &ur5_chain()); // the arm itself is still fine
    let e = refused(&t, &chain("camera_link", "tool0"));
    assert_refused(&e, UrdfErrorKind::NotBelowBase, "tool0");
    assert!(e.message.contains("'camera_link'"), "{e}");
}

#[test]
fn link_with_two_parents_is_refused() {
    let t = with(
        UR5_URDF,
        r#"  <joint name="second_parent" type="fixed">
    <parent link="base_link"/> <child link="forearm_link"/>
  </joint>"#,
    );
    let e = refused(&t, &ur5_chain());
    assert_refused(&e, UrdfErrorKind::NotATree, "forearm_link");
    assert!(e.message.contains("second_parent") && e.message.contains("elbow_joint"));
}

#[test]
fn cycle_above_the_tip_is_refused() {
    // shoulder_link's parent chain loops back to itself instead of reaching base_link.
    let t = edit_joint(
        UR5_URDF,
        "shoulder_pan_joint",
        "<parent link=\"base_link\"/>",
        "<parent link=\"wrist_3_link\"/>",
    );
    let e = refused(&t, &ur5_chain());
    assert_refused(&e, UrdfErrorKind::NotATree, "tool0");
}

#[test]
fn missing_limit_on_a_revolute_joint_is_refused() {
    let t = edit_joint(
        UR5_URDF,
        "elbow_joint",
        "<limit lower=\"-6.2831853071795862\" upper=\"6.2831853071795862\" effort=\"150\" velocity=\"3.14\"/>",
        "",
    );
    let e = refused(&t, &ur5_chain());
    assert_refused(&e, UrdfErrorKind::MissingLimit, "elbow_joint");
    assert_eq!(e.line, line_with(&t, "<joint name=\"elbow_joint\""));
    assert!(e
        .to_string()
        .starts_with(&format!("{SRC}:{}: joint 'elbow_joint':", e.line)));
}

#[test]
fn missing_limit_on_a_continuous_joint_is_refused() {
    let t = edit_joint(
        UR5_URDF,
        "wrist_1_joint",
        "type=\"revolute\"",
        "type=\"continuous\"",
    );
    let t = edit_joint(
        &t,
        "wrist_1_joint",
        "<limit lower=\"-6.2831853071795862\" upper=\"6.2831853071795862\" effort=\"28\" velocity=\"3.14\"/>",
        "",
    );
    let e = refused(&t, &ur5_chain());
    assert_refused(&e, UrdfErrorKind::MissingLimit, "wrist_1_joint");
    assert!(e.message.contains("velocity"), "{e}");
}

#[test]
fn empty_position_range_and_zero_velocity_limit_are_refused() {
    let t = edit_joint(
        UR5_URDF,
        "elbow_joint",
        "lower=\"-6.2831853071795862\"",
        "lower=\"7\"",
    );
    let e = refused(&t, &ur5_chain());
    assert_refused(&e, UrdfErrorKind::InvalidLimit, "elbow_joint");
    let t = edit_joint(
        UR5_URDF,
        "wrist_2_joint",
        "velocity=\"3.14\"",
        "velocity=\"0\"",
    );
    let e = refused(&t, &ur5_chain());
    assert_refused(&e, UrdfErrorKind::InvalidLimit, "wrist_2_joint");
}

#[test]
fn prismatic_joint_in_the_chain_is_refused() {
    let t = edit_joint(
        UR5_URDF,
        "elbow_joint",
        "type=\"revolute\"",
        "type=\"prismatic\"",
    );
    let e = refused(&t, &ur5_chain());
    assert_refused(&e, UrdfErrorKind::UnsupportedJoint, "elbow_joint");
    assert!(e.message.contains("prismatic"), "{e}");
    // Off the chain it does not matter.
    let t = with(
        UR5_URDF,
        r#"  <link name="slider"/>
  <joint name="slider_joint" type="prismatic">
    <parent link="base_link"/> <child link="slider"/>
    <axis xyz="1 0 0"/> <limit lower="0" upper="1" velocity="1"/>
  </joint>"#,
    );
    import(&t, &ur5_chain());
}

#[test]
fn floating_and_planar_joints_in_the_chain_are_refused() {
    for kind in ["floating", "planar"] {
        let t = edit_joint(
            UR5_URDF,
            "wrist_1_joint",
            "type=\"revolute\"",
            &format!("type=\"{kind}\""),
        );
        let e = refused(&t, &ur5_chain());
        assert_refused(&e, UrdfErrorKind::UnsupportedJoint, "wrist_1_joint");
        assert!(e.message.contains(kind), "{e}");
    }
}

#[test]
fn mimic_joint_in_the_chain_is_refused() {
    let t = edit_joint(
        UR5_URDF,
        "wrist_3_joint",
        "<axis xyz=\"0 0 1\"/>",
        "<axis xyz=\"0 0 1\"/> <mimic joint=\"wrist_2_joint\"/>",
    );
    let e = refused(&t, &ur5_chain());
    assert_refused(&e, UrdfErrorKind::UnsupportedJoint, "wrist_3_joint");
}

#[test]
fn urdf_rs_parses_nan_so_the_loader_refuses_it() {
    let t = edit_joint(
        UR5_URDF,
        "elbow_joint",
        "xyz=\"-0.425 0 0\"",
        "xyz=\"nan 0 0\"",
    );
    // What the parser does by itself: it reads "nan" as NaN, without an error.
    let robot = urdf_rs::read_from_string(&t).expect("urdf-rs accepts nan");
    let elbow = robot
        .joints
        .iter()
        .find(|j| j.name == "elbow_joint")
        .expect("elbow");
    assert!(elbow.origin.xyz[0].is_nan());
    let e = refused(&t, &ur5_chain());
    assert_refused(&e, UrdfErrorKind::NonFinite, "elbow_joint");
    assert!(e.message.contains("origin xyz"), "{e}");
}

#[test]
fn non_finite_rpy_axis_and_limits_are_refused() {
    let cases = [
        (
            "shoulder_lift_joint",
            "rpy=\"1.5707963267948966 0 0\"",
            "rpy=\"1.5707963267948966 inf 0\"",
            "origin rpy",
        ),
        (
            "wrist_1_joint",
            "<axis xyz=\"0 0 1\"/>",
            "<axis xyz=\"0 NaN 1\"/>",
            "axis xyz",
        ),
        (
            "wrist_2_joint",
            "velocity=\"3.14\"",
            "velocity=\"nan\"",
            "limit velocity",
        ),
        (
            "elbow_joint",
            "upper=\"6.2831853071795862\"",
            "upper=\"inf\"",
            "limit upper",
        ),
    ];
    for (joint, old, new, what) in cases {
        let t = edit_joint(UR5_URDF, joint, old, new);
        let e = refused(&t, &ur5_chain());
        assert_refused(&e, UrdfErrorKind::NonFinite, joint);
        assert!(e.message.contains(what), "{e}");
    }
    // A non-finite number in a fixed joint is refused too.
    let t = edit_joint(
        UR5_URDF,
        "wrist_3_link-tool0_fixed_joint",
        "xyz=\"0 0 0.0823\"",
        "xyz=\"0 0 -inf\"",
    );
    let e = refused(&t, &ur5_chain());
    assert_refused(
        &e,
        UrdfErrorKind::NonFinite,
        "wrist_3_link-tool0_fixed_joint",
    );
}

#[test]
fn zero_axis_is_refused() {
    let t = edit_joint(
        UR5_URDF,
        "wrist_2_joint",
        "<axis xyz=\"0 0 1\"/>",
        "<axis xyz=\"0 0 0\"/>",
    );
    let e = refused(&t, &ur5_chain());
    assert_refused(&e, UrdfErrorKind::ZeroAxis, "wrist_2_joint");
}

#[test]
fn too_many_movable_joints_are_refused() {
    let t = edit_joint(
        UR5_URDF,
        "wrist_3_link-tool0_fixed_joint",
        "type=\"fixed\">",
        "type=\"revolute\"> <limit lower=\"-1\" upper=\"1\" velocity=\"1\"/>",
    );
    let e = refused(&t, &ur5_chain());
    assert_refused(&e, UrdfErrorKind::JointCount, "tool0");
    assert!(e.message.contains("has 7 movable joints"), "{e}");
}

#[test]
fn too_few_movable_joints_are_refused() {
    let e = refused(UR5_URDF, &chain("base_link", "wrist_2_link"));
    assert_refused(&e, UrdfErrorKind::JointCount, "wrist_2_link");
    assert!(e.message.contains("has 5 movable joints"), "{e}");
    let e = refused(UR5_URDF, &chain("wrist_3_link", "tool0"));
    assert_refused(&e, UrdfErrorKind::JointCount, "tool0");
    assert!(e.message.contains("has 0 movable joints (none)"), "{e}");
    let e = refused(UR5_URDF, &chain("tool0", "tool0"));
    assert_refused(&e, UrdfErrorKind::NotBelowBase, "tool0");
}

#[test]
fn malformed_xml_is_refused() {
    let cut = &UR5_URDF[..UR5_URDF.find("<joint name=\"elbow_joint\"").expect("elbow") + 30];
    for text in [
        cut,
        "<robot name=\"x\"><link name=\"a\"></robot>",
        "not xml at all",
        "",
    ] {
        let e = refused(text, &ur5_chain());
        println!("{e}");
        assert_eq!(e.kind, UrdfErrorKind::Xml, "{e}");
        assert!(
            e.to_string().starts_with("ur5.urdf: not a readable URDF"),
            "{e}"
        );
    }
    // Well-formed XML, but a joint without its required <parent>.
    let t = edit_joint(
        UR5_URDF,
        "elbow_joint",
        "<parent link=\"upper_arm_link\"/>",
        "",
    );
    let e = refused(&t, &ur5_chain());
    println!("{e}");
    assert_eq!(e.kind, UrdfErrorKind::Xml, "{e}");
}

#[test]
fn bad_caller_arguments_are_refused() {
    let mut c = ur5_chain();
    c.qdd_max_rad_s2[3] = 0.0;
    let e = refused(UR5_URDF, &c);
    println!("{e}");
    assert_eq!(e.kind, UrdfErrorKind::InvalidArgument);
    assert_eq!(e.element, "UrdfChain.qdd_max_rad_s2[3]");
    c.qdd_max_rad_s2[3] = f64::NAN;
    assert_eq!(refused(UR5_URDF, &c).kind, UrdfErrorKind::InvalidArgument);
    let mut c = ur5_chain();
    c.tool = Some(Isometry3::translation(f64::NAN, 0.0, 0.0));
    let e = refused(UR5_URDF, &c);
    assert_eq!(
        (e.kind, e.element.as_str()),
        (UrdfErrorKind::InvalidArgument, "UrdfChain.tool")
    );
}
