//! motiongen-kinematics (placeholder, filled in by its issue).
