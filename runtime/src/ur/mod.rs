//! Universal Robots client: dashboard, RTDE, the URScript control program.
