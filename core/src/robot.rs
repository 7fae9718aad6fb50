//! placeholder: the robot model (issue 4) is in progress.
