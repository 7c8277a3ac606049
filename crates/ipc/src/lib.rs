//! motiongen-ipc (placeholder, filled in by its issue).
